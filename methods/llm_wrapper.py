"""``llm-wrapper``: the zero-shot LLM-Wrapper scheme (Cardiel et al., 2024).

The LLM gets one line per candidate, ``Box i: <label>, [x1, y1, x2, y2]`` in pixels, with the
command, and answers the index of the best box; the index is mapped back to the candidate. No
image is read. A missing or out-of-range index gets its error type and the declared fallback.

    llmrg-data run llm-wrapper --data val.parquet --out runs/wrapper.jsonl \\
        --llm-url http://127.0.0.1:8080/v1 --llm-model gemma-3-270m
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from methods.base import Method, Option, Prediction
from methods.categories import display_name
from methods.common import CANDIDATE_OPTIONS, select_candidates


def box_lines(candidates: Sequence[Mapping[str, Any]]) -> str:
    """``Box i: label, [x1, y1, x2, y2]`` per candidate (integer pixels)."""
    lines = []
    for index, candidate in enumerate(candidates):
        x, y, w, h = (float(v) for v in candidate["box"])
        lines.append(
            f"Box {index}: {display_name(candidate.get('category'))}, [{x:.0f}, {y:.0f}, {x + w:.0f}, {y + h:.0f}]"
        )
    return "\n".join(lines)


class LLMWrapper(Method):
    """Candidates as text lines with xyxy coordinates; the LLM answers an index."""

    name = "llm-wrapper"
    version = "1"
    thread_safe = True
    description = "Zero-shot LLM-Wrapper: the LLM reads one line per candidate box (xyxy) and answers its index."
    options = {
        **CANDIDATE_OPTIONS,
        "max_tokens": Option(256, "token limit of the answer", int),
    }

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("llm",)

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        return False

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        return ("llm_wrapper",)

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        prompt = self.context.prompts.get("llm_wrapper")
        chosen = [
            select_candidates(r.get("candidates"), self.opts["max_candidates"], self.opts["min_score"]) for r in rows
        ]
        asked = [i for i, candidates in enumerate(chosen) if candidates]
        conversations = []
        for i in asked:
            row = rows[i]
            text = prompt.render(
                width=row["image_width"],
                height=row["image_height"],
                objects=box_lines(chosen[i]),
                expression=row["expression"],
            )
            conversations.append([{"role": "user", "content": text}])
        return self.ask_ids("llm", rows, chosen, asked, conversations)
