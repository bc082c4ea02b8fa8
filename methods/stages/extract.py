"""Stage (A) of LLM-RG, shared with the VLM baselines: the LLM lists the objects the command names.

    extracted = extract_objects(ctx, rows)     # per row: Extraction(objects, raw, error, parse, ...)

The LLM lists the objects with their types and attributes (the paper's Fig. 2), reasoning first and
the JSON answer on the last line::

    {"objects": [{"type": "car", "attributes": ["white"]}, {"type": "tree", "attributes": []}]}

The reply is read by :func:`methods.parsing.parse_extraction` (``<think>`` blocks left out, the
JSON answer anywhere in the reply, then an explicit ``answer: car, tree`` line, nothing else; a
copied prompt or an example's answer repeated is ``echo``, two different answers or a hedge
``car or truck`` is ``ambiguous``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from methods.backends.base import BackendError, reply_evidence
from methods.base import call_error
from methods.context import MethodContext
from methods.parsing import EXTRACTION_SCHEMA, parse_extraction
from methods.records import BACKEND_ERROR, NO_REPLY, Prediction, StageFailure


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
