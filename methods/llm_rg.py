"""``llm-rg``: the LLM-RG pipeline (extract, detect, caption, reason).

(A) an LLM extracts the object categories the command names ("Park near the car under the tree"
-> ["car", "tree"]); (B) Grounding DINO detects those categories (``candidates = "detector"``),
or the candidates already in the data are used (``candidates = "data"``: proposals or ground-truth
objects); (C) a VLM captions each candidate crop with fine-grained attributes (colour, type,
orientation, state; ``captions = "none"`` skips it); (D) one prompt lists the objects as
``[id, 'name', 'caption', [x, y]]`` (box centre in pixels; with ``use_3d`` also
``[right, ahead, distance]`` in metres from ``center_3d`` / ``lidar_centroid`` / ``distance``)
after two worked examples, asks for step-by-step reasoning and a final id as JSON, and the id
is mapped back to its box.

    llmrg-data run llm-rg --data val.parquet --out runs/llm-rg.jsonl --config llm-rg.toml [--3d]

Detections borrow the 3D position of the data candidate they overlap most (IoU >= 0.5).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from llmrg_data.boxes import iou_matrix_xywh
from methods.backends.base import BackendError
from methods.base import BACKEND_ERROR, NO_CANDIDATES, Method, Option, Prediction
from methods.categories import display_name
from methods.common import (
    CANDIDATE_OPTIONS,
    CAPTION_OPTIONS,
    captions_by_row,
    number,
    position_3d,
    quote,
    select_candidates,
)
from methods.parsing import CATEGORIES_SCHEMA, parse_categories


def object_line(index: int, candidate: Mapping[str, Any], caption: str, use_3d: bool) -> str:
    """``[id, 'name', 'caption', [x, y]]`` (and ``[right, ahead, distance]`` with 3D)."""
    x, y, w, h = (float(v) for v in candidate["box"])
    parts = [
        str(index),
        quote(display_name(candidate.get("category"))),
        quote(caption),
        f"[{x + w / 2:.0f}, {y + h / 2:.0f}]",
    ]
    if use_3d:
        parts.append("[" + ", ".join(number(v) for v in position_3d(candidate)) + "]")
    return "[" + ", ".join(parts) + "]"


def _borrow_3d(detections: list[dict[str, Any]], data_candidates: Sequence[Mapping[str, Any]]) -> None:
    with_3d = [c for c in data_candidates or [] if c.get("center_3d") or c.get("lidar_centroid") or c.get("distance")]
    if not detections or not with_3d:
        return
    ious = iou_matrix_xywh([d["box"] for d in detections], [c["box"] for c in with_3d])
    for i, detection in enumerate(detections):
        j = int(ious[i].argmax())
        if ious[i, j] >= 0.5:
            for key in ("center_3d", "lidar_centroid", "distance"):
                detection[key] = with_3d[j].get(key)


class LLMRG(Method):
    """The four-stage LLM-RG pipeline."""

    name = "llm-rg"
    version = "1"
    thread_safe = True
    description = "LLM-RG: LLM extracts categories, detector/data candidates, VLM captions, LLM reasons to an id."
    options = {
        "candidates": Option(
            "data", "where candidates come from: the data's candidates or the detector", str, ("data", "detector")
        ),
        "use_3d": Option(False, "add each object's 3D position/distance from the data (--3d)", bool),
        **CANDIDATE_OPTIONS,
        **CAPTION_OPTIONS,
        "max_categories": Option(6, "at most this many extracted categories are detected", int),
        "extract_max_tokens": Option(96, "token limit of the extraction answer", int),
        "max_tokens": Option(512, "token limit of the reasoning answer", int),
    }

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        roles = ["llm"]
        if options.get("captions", "vlm") == "vlm":
            roles.append("vlm")
        if options.get("candidates") == "detector":
            roles.append("detector")
        return tuple(roles)

    @classmethod
    def needs_candidates(cls, options: Mapping[str, Any]) -> bool:
        return options.get("candidates", "data") == "data"

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        return options.get("captions", "vlm") == "vlm" or options.get("candidates") == "detector"

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        names = ["llm_rg_select_3d" if options.get("use_3d") else "llm_rg_select"]
        if options.get("captions", "vlm") == "vlm":
            names.append("llm_rg_caption")
        if options.get("candidates") == "detector":
            names.append("llm_rg_extract")
        return tuple(names)

    # -- stages -------------------------------------------------------------------------------
    def _extract(self, rows: Sequence[dict[str, Any]]) -> list[tuple[list[str], str | None, str | None]]:
        """(A): per row (categories, raw reply, error)."""
        prompt = self.context.prompts.get("llm_rg_extract")
        texts = [prompt.render(expression=r["expression"]) for r in rows]
        conversations = [[{"role": "user", "content": text}] for text in texts]
        replies = self.context.chat(
            "llm", conversations, json_schema=CATEGORIES_SCHEMA, max_tokens=self.opts["extract_max_tokens"]
        )
        results = []
        for reply, text in zip(replies, texts):
            if isinstance(reply, BackendError):
                results.append(([], str(reply), BACKEND_ERROR))
                continue
            parsed = parse_categories(reply, self.opts["max_categories"], prompt=text)
            results.append((parsed.categories, reply, parsed.error))
        return results

    def _detect(self, row: Mapping[str, Any], categories: list[str]) -> list[dict[str, Any]]:
        """(B): detections as candidates ``d0, d1, ...``."""
        found = self.context.detect(row, categories)
        detections = [
            {
                "id": f"d{i}",
                "category": d.label,
                "box": [float(v) for v in d.box],
                "score": float(d.score),
                "source": "detection",
            }
            for i, d in enumerate(found)
            if d.box[2] > 0 and d.box[3] > 0
        ]
        if self.opts["use_3d"]:
            _borrow_3d(detections, row.get("candidates") or [])
        return select_candidates(detections, self.opts["max_candidates"], self.opts["min_score"])

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        opts = self.opts
        failed: dict[int, tuple[str, str | None]] = {}
        if opts["candidates"] == "detector":
            extracted = self._extract(rows)
            candidate_sets = []
            for i, (row, (categories, raw, error)) in enumerate(zip(rows, extracted)):
                if error:
                    failed[i] = (error, raw)
                    candidate_sets.append([])
                else:
                    candidate_sets.append(self._detect(row, categories))
        else:
            candidate_sets = [
                select_candidates(r.get("candidates"), opts["max_candidates"], opts["min_score"]) for r in rows
            ]

        caption_keys: dict[int, list[str]] = {}
        by_row = captions_by_row(self.context, rows, candidate_sets, skip=failed, keys_out=caption_keys)

        prompt = self.context.prompts.get("llm_rg_select_3d" if opts["use_3d"] else "llm_rg_select")
        asked = [i for i, cs in enumerate(candidate_sets) if cs and i not in failed]
        conversations = []
        for i in asked:
            row = rows[i]
            lines = "\n".join(
                object_line(k, c, caption, opts["use_3d"])
                for k, (c, caption) in enumerate(zip(candidate_sets[i], by_row[i]))
            )
            text = prompt.render(
                width=row["image_width"], height=row["image_height"], objects=lines, expression=row["expression"]
            )
            conversations.append([{"role": "user", "content": text}])
        # The select prompt asks for reasoning first: no JSON schema, the answer is read from the last line.
        replies = dict(zip(asked, self.context.chat("llm", conversations, max_tokens=opts["max_tokens"])))
        asked_conversations = dict(zip(asked, conversations))

        predictions = []
        for i, row in enumerate(rows):
            fallback_pool = candidate_sets[i] or select_candidates(
                row.get("candidates"), opts["max_candidates"], opts["min_score"]
            )
            if i in failed:
                error, raw = failed[i]
                predictions.append(self.choose(row, fallback_pool, None, error=error, raw_output=raw))
                continue
            candidates = candidate_sets[i]
            if not candidates:
                predictions.append(self.choose(row, fallback_pool, None, error=NO_CANDIDATES))
                continue
            prediction = self.choose_from_reply(row, candidates, replies[i], asked_conversations[i])
            if opts["candidates"] == "detector":
                prediction.categories = extracted[i][0]
            prediction.caption_keys = caption_keys.get(i)
            predictions.append(prediction)
        return predictions
