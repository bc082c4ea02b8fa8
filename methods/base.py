"""The method plugin interface: what a method declares, what it gets, what it returns.

A method is a subclass of :class:`Method` registered under the entry-point group
``llmrg_data.methods`` (see :mod:`methods.registry`). The runner builds it once per run with a
:class:`MethodContext` (its resolved options, model backends by role, images, the disk cache,
prompt templates) and feeds it batches of shared-schema rows (plain dicts)::

    class MyMethod(Method):
        name = "my-method"
        version = "1"
        description = "Picks the leftmost candidate."

        def predict_batch(self, rows):
            return [self.choose(row, row["candidates"], min(row["candidates"], key=lambda c: c["box"][0]))
                    for row in rows]

Every prediction carries a box (xywh pixels) or, only together with an error type, ``None``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from methods.backends.base import BackendError, ContextLengthError
from methods.records import BACKEND_ERROR, CONTEXT_LENGTH, Prediction, StageFailure

if TYPE_CHECKING:
    from methods.context import MethodContext


@dataclass(frozen=True)
class Option:
    """A method option: its default, its type, the values allowed and one line of help."""

    default: Any
    help: str
    type: type | tuple[type, ...] = object
    choices: tuple[Any, ...] | None = None
    required: bool = False

    def check(self, name: str, value: Any) -> str | None:
        """Why ``value`` is not allowed for option ``name``, or None."""
        if value is None and not self.required:
            return None
        if self.type is not object:
            types = self.type if isinstance(self.type, tuple) else (self.type,)
            if float in types and isinstance(value, int) and not isinstance(value, bool):
                pass
            elif isinstance(value, bool) and bool not in types:
                return f"{name} must be {'/'.join(t.__name__ for t in types)}, got {value!r}"
            elif not isinstance(value, types):
                return f"{name} must be {'/'.join(t.__name__ for t in types)}, got {value!r}"
        if self.choices is not None and value not in self.choices:
            return f"{name} must be one of {', '.join(map(str, self.choices))}, got {value!r}"
        return None


@dataclass
class MethodInfo:
    """What ``llmrg-data methods`` lists about a registered method."""

    name: str
    version: str
    description: str
    roles: tuple[str, ...]
    entry_point: str
    options: dict[str, Option] = field(default_factory=dict)


class Method:
    """Base class of a grounding method; subclasses set the class attributes and ``predict_batch``."""

    name: ClassVar[str] = ""
    version: ClassVar[str] = "1"
    description: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    # True when predict_batch may run on two batches at once (no per-call state): the runner then
    # keeps two batches in flight when every backend is thread-safe too (the HTTP backend is).
    thread_safe: ClassVar[bool] = False

    def __init__(self, context: MethodContext) -> None:
        self.context = context
        self.opts: dict[str, Any] = context.options

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        """The model roles (``llm``, ``vlm``, ``detector``) this method needs with these options."""
        return ()

    @classmethod
    def needs_candidates(cls, options: Mapping[str, Any]) -> bool:
        """Whether the method chooses among the data's candidates with these options (the runner
        refuses data without any before starting); override with False for methods that find boxes."""
        return True

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        """Whether the method reads image pixels with these options."""
        return bool(cls.roles(options))

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        """The prompt templates the method uses with these options (their hashes go in the metadata)."""
        return ()

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        """One prediction per row, in order."""
        raise NotImplementedError

    # -- helpers every method shares ----------------------------------------------------------
    def choose(
        self,
        row: Mapping[str, Any],
        candidates: Sequence[Mapping[str, Any]],
        chosen: Mapping[str, Any] | None,
        *,
        error: str | None = None,
        raw_output: str | None = None,
        reasoning: str | None = None,
    ) -> Prediction:
        """The prediction for ``chosen`` (a candidate), or the declared fallback when it is None."""
        if chosen is not None:
            return Prediction(
                sample_id=row["sample_id"],
                box=[float(v) for v in chosen["box"]],
                score=_float_or_none(chosen.get("score")),
                object_id=None if chosen.get("id") is None else str(chosen["id"]),
                raw_output=raw_output,
                reasoning=reasoning,
            )
        prediction = Prediction(
            sample_id=row["sample_id"], box=None, raw_output=raw_output, reasoning=reasoning, error=error
        )
        return self.context.apply_fallback(prediction, candidates)

    def choose_failed(
        self, row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]], failure: StageFailure
    ) -> Prediction:
        """The prediction of a row whose earlier stage failed: its error, raw reply, parse and prompt hash."""
        prediction = self.choose(row, candidates, None, error=failure.error, raw_output=failure.raw)
        prediction.parse, prediction.prompt_sha256 = failure.parse, failure.prompt_sha256
        prediction.add_evidence(failure.evidence)
        return prediction


def call_error(error: BackendError) -> str:
    """The row's error type for a failed model call: ``context_length`` or ``backend_error``."""
    return CONTEXT_LENGTH if isinstance(error, ContextLengthError) else BACKEND_ERROR


def conversation_text(conversation: Sequence[Mapping[str, Any]]) -> str:
    """The text of a conversation's messages (image parts left out), one message per paragraph."""
    texts = []
    for message in conversation:
        content = message.get("content")
        if isinstance(content, str):
            texts.append(content)
        elif isinstance(content, list):
            texts.append("\n".join(str(p.get("text", "")) for p in content if p.get("type") == "text"))
    return "\n\n".join(texts)


def _float_or_none(value: Any) -> float | None:
    return None if value is None else float(value)
