"""VLM baselines: ``naive-vlm``, ``crops-vlm`` and ``boxes-captions-vlm``.

- ``naive-vlm``: the image and the command; the VLM answers a box directly, read in the declared
  ``box_format`` (``qwen2-vl``, ``qwen2.5-vl``, ``gemini``, ``xyxy-pixels``, ``xyxy-normalized``;
  see :mod:`methods.parsing`). ``max_side`` downscales the image before sending; boxes are mapped
  back to the original pixels. An unreadable box gets its error type and the declared fallback
  over the row's candidates; each row records how its box was read (``parse``: ``json``,
  ``box_text`` or ``none``, see :mod:`methods.box_answers`) and the prompt's sha256.
- ``crops-vlm``: one message with each candidate crop after ``Object i:``; the VLM answers an id.
- ``boxes-captions-vlm``: the whole image with numbered boxes drawn on it (Pillow) plus one line
  per box (name and, with ``captions = "vlm"``, a caption of its crop by the separate
  ``captioner`` role: Qwen2-VL captions, Gemini chooses, as in the paper); the VLM answers the
  number. Captions share LLM-RG's cache: the same captioner model on the same crops (same
  boxes, margin, caption prompt and token limit) is never asked twice.

``crops-vlm`` and ``boxes-captions-vlm`` take ``candidates = "detector"`` too: LLM-RG's stages
(A) and (B) (:mod:`methods.stages.extract`, :mod:`methods.stages.detect`; an ``llm`` role extracts,
the ``detector`` finds), so a baseline sees exactly LLM-RG's candidates.

    llmrg-data run naive-vlm --data val.parquet --out runs/qwen.jsonl \\
        --vlm-url http://127.0.0.1:8000/v1 --vlm-model Qwen2.5-VL-7B-Instruct --box-format qwen2.5-vl
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

from llmrg_data.categories import display_name
from methods.backends.base import BackendError, reply_evidence
from methods.base import Method, Option, call_error, conversation_text
from methods.box_answers import QWEN_FACTOR, QWEN_MAX_PIXELS, QWEN_MIN_PIXELS
from methods.common import CANDIDATE_OPTIONS, crop_box, draw_numbered_boxes, select_candidates
from methods.parsing import ANSWER_BOX_FORMATS, parse_box_answer
from methods.records import NO_REPLY, Prediction
from methods.stages.caption import CAPTION_OPTIONS, captions_by_row
from methods.stages.detect import PROPOSAL_OPTIONS, proposal_roles, row_candidates
from methods.stages.select import ask_ids

NAIVE_PROMPTS = {
    "qwen2-vl": "naive_vlm_qwen2vl",
    "qwen2.5-vl": "naive_vlm_qwen25vl",
    "gemini": "naive_vlm_gemini",
    "xyxy-pixels": "naive_vlm_xyxy",
    "xyxy-normalized": "naive_vlm_xyxy",
}


def _downscale(image: Any, max_side: int | None) -> Any:
    if not max_side or max(image.size) <= max_side:
        return image
    scale = max_side / max(image.size)
    return image.resize((max(1, round(image.width * scale)), max(1, round(image.height * scale))))


class _VLMMethod(Method):
    version = "1"
    thread_safe = True

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("vlm",)

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        return True


class NaiveVLM(_VLMMethod):
    """Image + command -> a box in the model family's declared convention."""

    name = "naive-vlm"
    description = "The VLM gets the image and the command and answers a box (declared box_format)."
    options = {
        "box_format": Option(None, "how the model writes boxes", str, ANSWER_BOX_FORMATS, required=True),
        "max_side": Option(None, "downscale the image so its longer side is at most this (pixels)", int),
        "min_pixels": Option(QWEN_MIN_PIXELS, "qwen2.5-vl: the processor's min_pixels (smart_resize)", int),
        "max_pixels": Option(QWEN_MAX_PIXELS, "qwen2.5-vl: the processor's max_pixels (smart_resize)", int),
        "patch_factor": Option(QWEN_FACTOR, "qwen2.5-vl: patch size x merge size (smart_resize factor)", int),
        "max_tokens": Option(128, "token limit of the answer", int),
        **CANDIDATE_OPTIONS,
    }

    @classmethod
    def needs_candidates(cls, options: Mapping[str, Any]) -> bool:
        return False  # the VLM answers a box; candidates only serve the fallback

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return (NAIVE_PROMPTS.get(options.get("box_format") or "", "naive_vlm_xyxy"),)

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        opts = self.opts
        fmt = opts["box_format"]
        prompt = self.context.prompts.get(NAIVE_PROMPTS[fmt])
        conversations = []
        sent_sizes = []
        for row in rows:
            loaded = self.context.images.load(row)  # type: ignore[union-attr]  # needs_images
            image = _downscale(loaded, opts["max_side"])
            sent_sizes.append(image.size)
            units = (
                f"pixels of this {image.width} x {image.height} image"
                if fmt == "xyxy-pixels"
                else "fractions of the image width and height (0 to 1)"
            )
            text = prompt.render(expression=row["expression"], units=units)
            conversations.append(
                [{"role": "user", "content": [{"type": "image", "image": image}, {"type": "text", "text": text}]}]
            )
        replies = self.context.chat("vlm", conversations, max_tokens=opts["max_tokens"])
        predictions = []
        for row, reply, sent, conversation in zip(rows, replies, sent_sizes, conversations):
            candidates = select_candidates(row.get("candidates"), opts["max_candidates"], opts["min_score"])
            prompt_sha256 = hashlib.sha256(conversation_text(conversation).encode("utf-8")).hexdigest()
            if isinstance(reply, BackendError):
                prediction = self.choose(row, candidates, None, error=call_error(reply), raw_output=str(reply))
                prediction.parse, prediction.prompt_sha256 = NO_REPLY, prompt_sha256
                predictions.append(prediction)
                continue
            parsed = parse_box_answer(
                reply,
                fmt,
                (row["image_width"], row["image_height"]),
                sent_size=sent,
                min_pixels=opts["min_pixels"],
                max_pixels=opts["max_pixels"],
                factor=opts["patch_factor"],
            )
            if parsed.box is None:
                prediction = self.choose(row, candidates, None, error=parsed.error, raw_output=str(reply))
            else:
                prediction = Prediction(row["sample_id"], parsed.box, raw_output=str(reply))
            prediction.parse, prediction.prompt_sha256 = parsed.how, prompt_sha256
            prediction.add_evidence(reply_evidence(reply))
            predictions.append(prediction)
        return predictions


class CropsVLM(_VLMMethod):
    """Each candidate crop, labelled with its id, in one message; the VLM answers the id."""

    name = "crops-vlm"
    version = "2"
    description = "Each candidate crop with its id goes to the VLM, which answers the best id."
    options = {
        **PROPOSAL_OPTIONS,
        **CANDIDATE_OPTIONS,
        "crop_pad": Option(0.1, "crop margin as a fraction of the box size, each side", float),
        "max_tokens": Option(256, "token limit of the answer", int),
    }

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("vlm", *proposal_roles(options))

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("crops_vlm", *(("llm_rg_extract",) if proposal_roles(options) else ()))

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        opts = self.opts
        prompt = self.context.prompts.get("crops_vlm")
        chosen, failed, extractions = row_candidates(self.context, rows)
        asked = [i for i, cs in enumerate(chosen) if cs and i not in failed]
        conversations = []
        for i in asked:
            row = rows[i]
            image = self.context.images.load(row)  # type: ignore[union-attr]  # needs_images
            parts: list[dict[str, Any]] = []
            for k, candidate in enumerate(chosen[i]):
                parts.append({"type": "text", "text": f"Object {k}:"})
                parts.append({"type": "image", "image": crop_box(image, candidate["box"], opts["crop_pad"])})
            parts.append({"type": "text", "text": prompt.render(n=len(chosen[i]), expression=row["expression"])})
            conversations.append([{"role": "user", "content": parts}])
        return ask_ids(self, "vlm", rows, chosen, asked, conversations, failed, extractions=extractions)


class BoxesCaptionsVLM(_VLMMethod):
    """The image with numbered boxes drawn on it, plus a caption per box; the VLM answers the number."""

    name = "boxes-captions-vlm"
    version = "2"
    description = "The image with numbered candidate boxes drawn on it, plus their captioner captions; the VLM answers the number."
    options = {
        **PROPOSAL_OPTIONS,
        **CANDIDATE_OPTIONS,
        **CAPTION_OPTIONS,
        "max_tokens": Option(256, "token limit of the answer", int),
    }

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        captioner = ("captioner",) if options.get("captions", "vlm") == "vlm" else ()
        return ("vlm", *captioner, *proposal_roles(options))

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        names = ["boxes_captions_vlm"]
        if options.get("captions", "vlm") == "vlm":
            names.append("llm_rg_caption")
        if proposal_roles(options):
            names.append("llm_rg_extract")
        return tuple(names)

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        prompt = self.context.prompts.get("boxes_captions_vlm")
        chosen, failed, extractions = row_candidates(self.context, rows)
        caption_keys: dict[int, list[str]] = {}
        by_row = captions_by_row(self.context, rows, chosen, skip=failed, role="captioner", keys_out=caption_keys)
        asked = [i for i, cs in enumerate(chosen) if cs and i not in failed]
        conversations = []
        for i in asked:
            row = rows[i]
            image = self.context.images.load(row)  # type: ignore[union-attr]  # needs_images
            drawn = draw_numbered_boxes(image, [c["box"] for c in chosen[i]])
            lines = "\n".join(
                f"{k}: {display_name(c.get('category'))}" + (f" - {caption}" if caption else "")
                for k, (c, caption) in enumerate(zip(chosen[i], by_row[i]))
            )
            text = prompt.render(n=len(chosen[i]), objects=lines, expression=row["expression"])
            conversations.append(
                [{"role": "user", "content": [{"type": "image", "image": drawn}, {"type": "text", "text": text}]}]
            )
        predictions = ask_ids(self, "vlm", rows, chosen, asked, conversations, failed, extractions=extractions)
        for i, prediction in enumerate(predictions):
            if self.opts["captions"] == "vlm":
                prediction.captions = by_row.get(i)
            prediction.caption_keys = caption_keys.get(i)
        return predictions
