"""The records a method returns and the constants they carry: a leaf module that imports no other part of
``methods`` (the rest of the package imports it).

    Prediction(sample_id, box, error=PARSE_FAILURE, parse="none").to_dict()   # one predictions-file row
    check_batch("llm-rg", rows, predictions)                                  # the contract, or RuntimeError

``Prediction`` is one row of a predictions file, ``StageFailure`` a row's failed answer in an earlier
stage; the error kinds are the values of a row's ``error`` key (the scorer counts them), ``FALLBACKS`` the
fallbacks a run may declare and ``ROLES`` the model roles a run config may name.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from llmrg_data.schema import box_problem

ROLES = ("llm", "vlm", "captioner", "detector")

# Error types written on prediction rows (the scorer counts them).
PARSE_FAILURE = "parse_failure"
ID_OUT_OF_RANGE = "id_out_of_range"
NO_CANDIDATES = "no_candidates"
BACKEND_ERROR = "backend_error"
NO_TARGET = "no_target"
NO_CATEGORY_MATCH = "no_category_match"
INVALID_BOX = "invalid_box"
ECHO = "echo"  # the reply repeats the prompt or a few-shot example instead of answering (methods.parsing)
AMBIGUOUS = "ambiguous"  # the reply hedges between ids or gives two different answers (methods.parsing)
CONTEXT_LENGTH = "context_length"  # the prompt is longer than the model's context (the server said so)
# ``parse`` of rows with no reply to read: the model call failed, or no model was asked (no candidates).
NO_REPLY = "no_reply"
NOT_ASKED = "not_asked"

FALLBACKS = ("none", "highest_score", "largest")
# The optional keys a prediction row may carry, in the order they are written.
RECORD_KEYS = (
    "score",
    "object_id",
    "raw_output",
    "reasoning",
    "error",
    "fallback",
    "parse",
    "finish_reason",
    "truncated",
    "content_null",
    "downgraded",
    "prompt_sha256",
    "categories",
    "extraction",
    "shown",
    "captions",
    "caption_keys",
)


@dataclass(frozen=True)
class StageFailure:
    """A row's failed model answer in an earlier stage (llm-rg's extraction): its error type, the raw
    reply, how it was read (``parse``) and the sha256 of the prompt the model answered."""

    error: str
    raw: str | None = None
    parse: str | None = None
    prompt_sha256: str | None = None
    evidence: Mapping[str, Any] = field(default_factory=dict)  # how the reply ended (reply_evidence)


@dataclass
class Prediction:
    """One prediction row of a predictions file (JSON Lines)."""

    sample_id: str
    box: list[float] | None
    score: float | None = None
    object_id: str | None = None
    raw_output: str | None = None
    reasoning: str | None = None
    error: str | None = None
    fallback: str | None = None
    # How the row came about (the scorer ignores these keys; they are for audits and re-parsing):
    # how the answer was read: methods.parsing.PARSE_HOWS ("box_text" for boxes); "no_reply" where the
    # call failed, "not_asked" where no model was asked (no candidates)
    parse: str | None = None
    prompt_sha256: str | None = None  # of the text of the conversation the model answered
    # How the reply the row was read from ended (methods.backends.base.reply_evidence): the server's
    # finish_reason, True flags only when so: cut by the token limit, content null (not ""), and the
    # call whose structured-output refusal turned the schema off for the run.
    finish_reason: str | None = None
    truncated: bool | None = None
    content_null: bool | None = None
    downgraded: bool | None = None
    categories: list[str] | None = None  # llm-rg: the categories the LLM extracted
    extraction: dict[str, Any] | None = None  # the extraction step (A): raw reply, parse, objects, evidence
    shown: list[dict[str, Any]] | None = None  # the candidates the model saw, in order: {"id", "box"}
    captions: list[str] | None = None  # the caption of each candidate shown, in the same order
    caption_keys: list[str] | None = None  # the cache keys of their captions, in the same order

    def add_evidence(self, evidence: Mapping[str, Any]) -> None:
        """Set the reply's evidence keys (``finish_reason``, ``truncated``, ``content_null``, ``downgraded``)."""
        for key in ("finish_reason", "truncated", "content_null", "downgraded"):
            if key in evidence:
                setattr(self, key, evidence[key])

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: ``sample_id`` and ``box`` always, the other keys when set."""
        record: dict[str, Any] = {"sample_id": self.sample_id, "box": self.box}
        for key in RECORD_KEYS:
            value = getattr(self, key)
            if value is not None:
                record[key] = value
        return record


def _check_prediction(method: str, row: Mapping[str, Any], prediction: Prediction) -> None:
    """A method's prediction must be for its row and follow the contract (a bug otherwise)."""
    if prediction.sample_id != row["sample_id"]:
        raise RuntimeError(f"method {method} returned sample_id {prediction.sample_id!r} for {row['sample_id']!r}")
    if prediction.box is None:
        if not prediction.error:
            raise RuntimeError(f"method {method} returned a null box without an error for {row['sample_id']!r}")
        return
    problem = box_problem(prediction.box)
    if problem:
        raise RuntimeError(f"method {method} returned a box that {problem} for {row['sample_id']!r}")


def check_batch(method: str, rows: list[dict[str, Any]], predictions: list[Prediction]) -> None:
    """One prediction per row, each for its row and following the contract (RuntimeError otherwise: a bug)."""
    if len(predictions) != len(rows):
        raise RuntimeError(f"method {method} returned {len(predictions)} predictions for {len(rows)} rows")
    for row, prediction in zip(rows, predictions):
        _check_prediction(method, row, prediction)
