"""Stages (A) and (B) of LLM-RG, shared with the VLM baselines: extract the named objects, detect them.

    extracted = extract_objects(ctx, rows)                 # per row: Extraction(objects, raw, error, parse, ...)
    labels = detector_labels(extracted[0].objects, use_attributes=True)   # ["white car", "tree"]
    candidates = detect_candidates(ctx, rows, label_lists) # per row: [{"id": "d0", "category": ...}, ...]

(A) The LLM lists the objects the command names with their types and attributes (the paper's
Fig. 2), reasoning first and the JSON answer on the last line::

    {"objects": [{"type": "car", "attributes": ["white"]}, {"type": "tree", "attributes": []}]}

The reply is read by :func:`methods.parsing.parse_extraction` (``<think>`` blocks left out, the
JSON answer anywhere in the reply, then an explicit ``answer: car, tree`` line, nothing else; a
copied prompt or an example's answer repeated is ``echo``, two different answers or a hedge
``car or truck`` is ``ambiguous``). (B) Grounding DINO gets one phrase per object, its attributes
before its type ("white car . tree ."), for all the rows' images in one batched call; a
detection keeps the type as ``category`` and, as ``phrase``, the words of its phrase the
detector matched (Grounding DINO's tokens above its text threshold; the whole phrase where the
detector does not say).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from methods.backends.base import BackendError, reply_evidence
from methods.base import Option, call_error
from methods.common import select_candidates
from methods.context import MethodContext
from methods.parsing import EXTRACTION_SCHEMA, parse_extraction
from methods.records import BACKEND_ERROR, NO_REPLY, Prediction, StageFailure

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
    """What (A) read from one reply: ``[(type, [attributes])]``, the raw reply, an error type or None,
    how the answer was read (``parse``), the sha256 of the prompt and how the reply ended (``evidence``)."""

    objects: list[tuple[str, list[str]]] = field(default_factory=list)
    raw: str | None = None
    error: str | None = None
    parse: str | None = None
    prompt_sha256: str | None = None
    evidence: dict[str, Any] = field(default_factory=dict)

    @property
    def categories(self) -> list[str]:
        """The object types, in order."""
        return [name for name, _ in self.objects]

    def failure(self) -> StageFailure:
        """The row's record when the extraction failed."""
        return StageFailure(self.error or BACKEND_ERROR, self.raw, self.parse, self.prompt_sha256, self.evidence)

    def to_record(self) -> dict[str, Any]:
        """(A) as a row keeps it under ``extraction``: the raw reply, how it was read, the objects
        with their attributes, the error (if any), how the reply ended and the prompt's hash."""
        record: dict[str, Any] = {
            "raw": self.raw,
            "parse": self.parse,
            "objects": [{"type": name, "attributes": list(attributes)} for name, attributes in self.objects],
        }
        if self.error:
            record["error"] = self.error
        record.update(self.evidence)
        record["prompt_sha256"] = self.prompt_sha256
        return record

    def record(self, prediction: Prediction, detected_nothing: bool) -> None:
        """Write (A) on a row's prediction: the whole extraction (``extraction``, every row), the
        categories extracted and, where the detector found nothing (so the extraction is the row's
        last answer), how it was read, how the reply ended and its prompt's hash. A failed
        extraction's row record is :meth:`failure`'s."""
        prediction.extraction = self.to_record()
        if self.error:
            return
        if detected_nothing:
            prediction.parse, prediction.prompt_sha256 = self.parse, self.prompt_sha256
            prediction.add_evidence(self.evidence)
        prediction.categories = list(dict.fromkeys(self.categories)) or None


def extract_objects(ctx: MethodContext, rows: Sequence[Mapping[str, Any]]) -> list[Extraction]:
    """(A) for each row: the objects the command names, read from the ``llm`` role's reply."""
    prompt = ctx.prompts.get("llm_rg_extract")
    texts = [prompt.render(expression=r["expression"]) for r in rows]
    conversations = [[{"role": "user", "content": text}] for text in texts]
    replies = ctx.chat(
        "llm", conversations, json_schema=EXTRACTION_SCHEMA, max_tokens=int(ctx.options["extract_max_tokens"])
    )
    results = []
    for text, reply in zip(texts, replies):
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
        if isinstance(reply, BackendError):
            results.append(Extraction(raw=str(reply), error=call_error(reply), parse=NO_REPLY, prompt_sha256=digest))
            continue
        parsed = parse_extraction(reply, int(ctx.options["max_categories"]), prompt=text)
        results.append(Extraction(parsed.objects, str(reply), parsed.error, parsed.how, digest, reply_evidence(reply)))
    return results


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
