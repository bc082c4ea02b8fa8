"""``llm-wrapper``: the zero-shot LLM-Wrapper scheme (Cardiel et al., ICLR 2025), no image read.

    llmrg-data run llm-wrapper --data val.parquet --out runs/wrapper.jsonl --config paper/llm-wrapper

``prompt = "official"`` (default) follows the official inference script (valeoai/LLM_wrapper,
prompt version 32): the boxes the detector found for the expression (``candidates =
"detector"``: Grounding DINO gets the whole expression; a box's phrase is the expression's words
it matched) or the data's candidates (their category), one line each with its detected phrase,
xyxy pixel coordinates and score::

    * In box 0: 'the white car' with xyxy coordinates '[412.0, 520.5, 611.0, 702.0]' with score 0.52,

then "Which box is best matching '<expression>' ? Answer with just the index of the best box.
No explanation." and ``Answer:``. No JSON schema is sent, since the prompt asks for a bare index.

``reader`` says how the reply is read, after the echo check against the rendered prompt (the
official prompt is zero-shot, so an echo is its opening line repeated):

- ``official_first_int`` (the paper config's): the authors' own reader
  (``extract_int_result_from_LLM_gen`` in valeoai/LLM_wrapper), the first run of digits of the
  generated text: "The best box is 2.", "2. The pedestrian...", "In box 2" are all 2. The row's
  ``parse`` is ``official_first_int``.
- ``strict`` (default): the project's reader (:func:`methods.parsing.parse_id`): a JSON answer,
  explicit answers, and, since the official prompt asks for the bare index, a last line that is
  only the index (`` 1.`` is ``bare_number``); a number in free text is no answer.

``prompt = "labels"`` is the class-label variant: ``Box i: <label>, [x1, y1, x2, y2]`` per
candidate and the JSON answer with reasoning on the last line (a bare number is no answer there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from llmrg_data.categories import display_name
from methods.base import Method, Option
from methods.common import CANDIDATE_OPTIONS, select_candidates
from methods.parsing import READERS
from methods.records import Prediction
from methods.stages.select import ask_ids


def box_lines(candidates: Sequence[Mapping[str, Any]]) -> str:
    """``Box i: label, [x1, y1, x2, y2]`` per candidate (integer pixels): the class-label variant."""
    lines = []
    for index, candidate in enumerate(candidates):
        x, y, w, h = (float(v) for v in candidate["box"])
        lines.append(
            f"Box {index}: {display_name(candidate.get('category'))}, [{x:.0f}, {y:.0f}, {x + w:.0f}, {y + h:.0f}]"
        )
    return "\n".join(lines)


def official_box_lines(candidates: Sequence[Mapping[str, Any]]) -> str:
    """The official listing: ``* In box i: 'phrase' with xyxy coordinates '[x1, y1, x2, y2]' with score s,``."""
    lines = []
    for index, candidate in enumerate(candidates):
        x, y, w, h = (float(v) for v in candidate["box"])
        corners = [round(x, 1), round(y, 1), round(x + w, 1), round(y + h, 1)]
        phrase = candidate.get("phrase") or display_name(candidate.get("category"))
        score = "" if candidate.get("score") is None else f" with score {round(float(candidate['score']), 2)}"
        lines.append(f"* In box {index}: '{phrase}' with xyxy coordinates '{corners}'{score},")
    return ("\n".join(lines)).rstrip(",") + "."


class LLMWrapper(Method):
    """Candidates as text lines with xyxy coordinates; the LLM answers an index."""

    name = "llm-wrapper"
    version = "2"
    thread_safe = True
    description = (
        "Zero-shot LLM-Wrapper: the LLM reads the detector's boxes (phrase, xyxy, score) and answers an index."
    )
    options = {
        "prompt": Option(
            "official", "official LLM-Wrapper listing, or the class-label variant", str, ("official", "labels")
        ),
        "candidates": Option(
            "data", "the data's candidates, or the detector's boxes for the whole expression", str, ("data", "detector")
        ),
        **CANDIDATE_OPTIONS,
        "reader": Option(
            "strict", "how the index is read: the project's strict reader, or the authors' first integer", str, READERS
        ),
        "max_tokens": Option(256, "token limit of the answer", int),
    }

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("llm", "detector") if options.get("candidates") == "detector" else ("llm",)

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        return options.get("candidates") == "detector"

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("llm_wrapper_official",) if options.get("prompt", "official") == "official" else ("llm_wrapper",)

    def _candidates(self, rows: Sequence[dict[str, Any]]) -> list[list[dict[str, Any]]]:
        opts = self.opts
        if opts["candidates"] == "detector":
            from methods.stages.detect import detect_candidates

            return detect_candidates(self.context, rows, [[r["expression"]] for r in rows])
        return [select_candidates(r.get("candidates"), opts["max_candidates"], opts["min_score"]) for r in rows]

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        official = self.opts["prompt"] == "official"
        prompt = self.context.prompts.get("llm_wrapper_official" if official else "llm_wrapper")
        chosen = self._candidates(rows)
        asked = [i for i, candidates in enumerate(chosen) if candidates]
        conversations = []
        for i in asked:
            row = rows[i]
            if official:
                text = prompt.render(
                    n=len(chosen[i]), objects=official_box_lines(chosen[i]), expression=row["expression"]
                )
            else:
                text = prompt.render(
                    width=row["image_width"],
                    height=row["image_height"],
                    objects=box_lines(chosen[i]),
                    expression=row["expression"],
                )
            conversations.append([{"role": "user", "content": text}])
        # Neither prompt is sent with a JSON schema (the official one asks for a bare index, the label
        # variant for reasoning before its JSON answer); only the official one asks for a bare number.
        return ask_ids(
            self, "llm", rows, chosen, asked, conversations, reader=self.opts["reader"], bare_number=official
        )
