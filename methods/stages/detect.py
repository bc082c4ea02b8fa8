"""Stage (B) of LLM-RG, shared with the VLM baselines: Grounding DINO finds the extracted objects.

    labels = detector_labels(extracted[0].objects, use_attributes=True)   # ["white car", "tree"]
    candidates = detect_candidates(ctx, rows, label_lists) # per row: [{"id": "d0", "category": ...}, ...]
    chosen, failed, extractions = row_candidates(ctx, rows)   # (A) + (B), or the data's candidates

Grounding DINO gets one phrase per object, its attributes before its type ("white car . tree ."),
for all the rows' images in one batched call; a detection keeps the type as ``category`` and, as
``phrase``, the words of its phrase the detector matched (Grounding DINO's tokens above its text
threshold; the whole phrase where the detector does not say).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from methods.base import Option
from methods.common import select_candidates
from methods.context import MethodContext
from methods.records import StageFailure
from methods.stages.extract import Extraction, extract_objects

PROPOSAL_OPTIONS: dict[str, Option] = {
    "candidates": Option(
        "data", "where candidates come from: the data's candidates or the detector", str, ("data", "detector")
    ),
    "detector_attributes": Option(True, "detector phrases carry the extracted attributes ('white car')", bool),
    "max_categories": Option(6, "at most this many extracted objects are detected", int),
    "extract_max_tokens": Option(160, "token limit of the extraction answer", int),
}


def detection_inputs(
    extractions: Sequence[Extraction], use_attributes: bool
) -> tuple[list[list[str]], list[dict[str, str]], dict[int, StageFailure]]:
    """What (B) needs from (A), per row: the detector phrases (none where the extraction failed),
    each phrase's category, and the rows whose extraction failed (row index -> its failure)."""
    labels: list[list[str]] = []
    categories: list[dict[str, str]] = []
    failed: dict[int, StageFailure] = {}
    for i, extraction in enumerate(extractions):
        if extraction.error:
            failed[i] = extraction.failure()
        phrases = detector_labels(extraction.objects, use_attributes)
        labels.append([] if extraction.error else phrases)
        categories.append(dict(zip(phrases, extraction.categories)))
    return labels, categories, failed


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
) -> tuple[list[list[dict[str, Any]]], dict[int, StageFailure], list[Extraction]]:
    """(A) + (B) for a method with the ``candidates`` option: each row's candidates, the rows whose
    extraction failed (row index -> its failure) and every row's extraction (none with
    ``candidates = "data"``: the data's own candidates)."""
    options = ctx.options
    if options.get("candidates", "data") == "data":
        chosen = [
            select_candidates(r.get("candidates"), options.get("max_candidates"), options.get("min_score"))
            for r in rows
        ]
        return chosen, {}, []
    extractions = extract_objects(ctx, rows)
    labels, categories, failed = detection_inputs(extractions, bool(options.get("detector_attributes", True)))
    return detect_candidates(ctx, rows, labels, categories), failed, extractions


def proposal_roles(options: Mapping[str, Any]) -> tuple[str, ...]:
    """The roles (A) and (B) add: the LLM that extracts and the detector, with ``candidates = "detector"``."""
    return ("llm", "detector") if options.get("candidates", "data") == "detector" else ()
