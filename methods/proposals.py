"""Stages (A) and (B) of LLM-RG, shared with the VLM baselines: extract the named objects, detect them.

    extracted = extract_objects(ctx, rows)                 # per row: Extraction(objects, raw, error)
    labels = detector_labels(extracted[0].objects, use_attributes=True)   # ["white car", "tree"]
    candidates = detect_candidates(ctx, rows, label_lists) # per row: [{"id": "d0", "category": ...}, ...]

(A) The LLM lists the objects the command names with their types and attributes (the paper's
Fig. 2), reasoning first and the JSON answer on the last line::

    {"objects": [{"type": "car", "attributes": ["white"]}, {"type": "tree", "attributes": []}]}

The answer is read from the whole reply when it is that JSON (structured output), else from the
last non-empty line; nothing else is read, so an echoed few-shot block or free text is a
``parse_failure``. (B) Grounding DINO gets one phrase per object, its attributes before its type
("white car . tree ."), for all the rows' images in one batched call; a detection keeps the
type as ``category`` and, as ``phrase``, the words of its phrase the detector matched (Grounding
DINO's tokens above its text threshold; the whole phrase where the detector does not say).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from methods.backends.base import BackendError
from methods.base import BACKEND_ERROR, ECHO, PARSE_FAILURE, Option
from methods.common import select_candidates
from methods.context import MethodContext

EXTRACTION_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "reasoning": {"type": "string"},
        "objects": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "type": {"type": "string"},
                    "attributes": {"type": "array", "items": {"type": "string"}},
                },
                "required": ["type", "attributes"],
            },
        },
    },
    "required": ["objects"],
}
PROPOSAL_OPTIONS: dict[str, Option] = {
    "candidates": Option(
        "data", "where candidates come from: the data's candidates or the detector", str, ("data", "detector")
    ),
    "detector_attributes": Option(True, "detector phrases carry the extracted attributes ('white car')", bool),
    "max_categories": Option(6, "at most this many extracted objects are detected", int),
    "extract_max_tokens": Option(160, "token limit of the extraction answer", int),
}


@dataclass
class Extraction:
    """What (A) read from one reply: ``[(type, [attributes])]``, the raw reply and an error type or None."""

    objects: list[tuple[str, list[str]]] = field(default_factory=list)
    raw: str | None = None
    error: str | None = None

    @property
    def categories(self) -> list[str]:
        """The object types, in order."""
        return [name for name, _ in self.objects]


def _words(value: Any) -> str:
    return " ".join(str(value).lower().split()) if isinstance(value, str) else ""


def parse_extraction(reply: str, limit: int) -> list[tuple[str, list[str]]]:
    """``[(type, attributes)]`` from the reply's JSON answer (the whole reply, else its last non-empty line)."""
    lines = [line.strip() for line in reply.strip().splitlines() if line.strip()]
    candidates = [reply.strip()] + ([lines[-1]] if lines else [])
    for text in candidates:
        if text.lower().startswith("answer:"):
            text = text.split(":", 1)[1].strip()
        try:
            value = json.loads(text)
        except ValueError:
            continue
        if not isinstance(value, dict) or not isinstance(value.get("objects"), list):
            continue
        found: list[tuple[str, list[str]]] = []
        for item in value["objects"]:
            if not isinstance(item, Mapping) or not _words(item.get("type")):
                continue
            attributes = item.get("attributes") if isinstance(item.get("attributes"), list) else []
            name = _words(item["type"])
            if name not in [n for n, _ in found]:
                found.append((name, [a for a in (_words(v) for v in attributes) if a]))
        return found[:limit]
    return []


def extract_objects(ctx: MethodContext, rows: Sequence[Mapping[str, Any]]) -> list[Extraction]:
    """(A) for each row: the objects the command names, read from the ``llm`` role's reply."""
    from methods.parsing import is_echo

    prompt = ctx.prompts.get("llm_rg_extract")
    texts = [prompt.render(expression=r["expression"]) for r in rows]
    conversations = [[{"role": "user", "content": text}] for text in texts]
    replies = ctx.chat(
        "llm", conversations, json_schema=EXTRACTION_SCHEMA, max_tokens=int(ctx.options["extract_max_tokens"])
    )
    results = []
    for row, text, reply in zip(rows, texts, replies):
        if isinstance(reply, BackendError):
            results.append(Extraction(raw=str(reply), error=BACKEND_ERROR))
            continue
        if is_echo(reply, text):
            results.append(Extraction(raw=reply, error=ECHO))
            continue
        objects = parse_extraction(reply, int(ctx.options["max_categories"]))
        if objects and _echoes_an_example(objects, text, str(row["expression"])):
            results.append(Extraction(raw=reply, error=ECHO))
            continue
        results.append(Extraction(objects, reply, None if objects else PARSE_FAILURE))
    return results


def _echoes_an_example(objects: Sequence[tuple[str, Sequence[str]]], prompt: str, expression: str) -> bool:
    """True when the answer's object types are those of one of the prompt's example answers and the
    row's own command names none of them (the first example's answer, repeated, is no extraction)."""
    names = [name for name, _ in objects]
    own = expression.lower()
    if any(re.search(rf"\b{re.escape(name)}", own) for name in names):
        return False
    for line in prompt.splitlines():
        if line.strip().lower().startswith("answer:") and [n for n, _ in parse_extraction(line, 100)] == names:
            return True
    return False


def detector_labels(objects: Sequence[tuple[str, Sequence[str]]], use_attributes: bool = True) -> list[str]:
    """One detector phrase per object: ``"white car"`` (attributes first) or just ``"car"``."""
    return [" ".join([*attributes, name]) if use_attributes else name for name, attributes in objects]


def detect_candidates(
    ctx: MethodContext,
    rows: Sequence[Mapping[str, Any]],
    label_lists: Sequence[Sequence[str]],
    categories: Sequence[Mapping[str, str]] | None = None,
) -> list[list[dict[str, Any]]]:
    """(B) per row: its detections as candidates ``d0, d1, ...`` (one batched detector call for all rows).

    ``categories`` maps each row's phrases to the category a detection gets (default: the phrase).
    """
    found = ctx.detect_many(rows, label_lists)
    results = []
    for index, detections in enumerate(found):
        names = categories[index] if categories is not None else {}
        candidates = [
            {
                "id": f"d{k}",
                "category": names.get(d.label, d.label),
                "phrase": d.phrase or d.label,
                "box": [float(v) for v in d.box],
                "score": float(d.score),
                "source": "detection",
            }
            for k, d in enumerate(detections)
            if d.box[2] > 0 and d.box[3] > 0
        ]
        results.append(select_candidates(candidates, ctx.options.get("max_candidates"), ctx.options.get("min_score")))
    return results


def row_candidates(
    ctx: MethodContext, rows: Sequence[Mapping[str, Any]]
) -> tuple[list[list[dict[str, Any]]], dict[int, tuple[str, str | None]]]:
    """(A) + (B) for a method with the ``candidates`` option: each row's candidates, and the rows whose
    extraction failed (row index -> (error type, raw reply)). ``candidates = "data"``: the data's own."""
    options = ctx.options
    if options.get("candidates", "data") == "data":
        chosen = [
            select_candidates(r.get("candidates"), options.get("max_candidates"), options.get("min_score"))
            for r in rows
        ]
        return chosen, {}
    failed: dict[int, tuple[str, str | None]] = {}
    labels, categories = [], []
    for i, extraction in enumerate(extract_objects(ctx, rows)):
        if extraction.error:
            failed[i] = (extraction.error, extraction.raw)
        phrases = detector_labels(extraction.objects, bool(options.get("detector_attributes", True)))
        labels.append([] if extraction.error else phrases)
        categories.append(dict(zip(phrases, extraction.categories)))
    return detect_candidates(ctx, rows, labels, categories), failed


def proposal_roles(options: Mapping[str, Any]) -> tuple[str, ...]:
    """The roles (A) and (B) add: the LLM that extracts and the detector, with ``candidates = "detector"``."""
    return ("llm", "detector") if options.get("candidates", "data") == "detector" else ()
