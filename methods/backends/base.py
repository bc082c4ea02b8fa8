"""What a method needs from a model, as small protocols every backend implements.

Chat backends (LLMs and VLMs alike) take OpenAI-style messages. A message's ``content`` is a
string or a list of parts: ``{"type": "text", "text": ...}`` and
``{"type": "image", "image": PIL.Image.Image}``; each backend converts images to what its
model wants (a base64 data URL for HTTP, pixel tensors for transformers).

    reply = llm.chat([{"role": "user", "content": "Which id? ..."}])
    replies = llm.chat_many([messages_a, messages_b])      # batched / concurrent
    found = detector.detect(image, ["car", "tree"])       # list[Detection], xywh pixels

A reply is a :class:`Reply`: the text (a ``str``) that also says how it ended, for the row's
evidence: ``reply.finish_reason`` (``"stop"``, ``"length"`` where the token limit cut it, or what
the server said; None where a backend cannot tell), ``reply.truncated`` and ``reply.content_null``
(the server sent ``content: null``, not an empty string). Backends that return a plain ``str``
still work; their rows just carry no such evidence.

Failures: a backend raises :class:`BackendError` for a call that failed after its retries (the
row gets ``error="backend_error"``), :class:`ContextLengthError` for a prompt longer than the
model's context (``error="context_length"``) and :class:`BackendFatalError` for a problem no retry
can fix (wrong URL, bad API key, unknown model): the run stops with one line and can be resumed.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

Message = dict[str, Any]


@dataclass(frozen=True)
class Detection:
    """One detector output: an xywh pixel box, the label it was found for, its score and, where the
    detector reports it, the phrase of the label it matched (Grounding DINO's tokens above its text threshold)."""

    box: tuple[float, float, float, float]
    label: str
    score: float
    phrase: str | None = None


class Reply(str):
    """A model's reply text, with how it ended (see the module docstring)."""

    finish_reason: str | None
    content_null: bool
    downgraded: bool

    def __new__(
        cls, text: str, finish_reason: str | None = None, content_null: bool = False, downgraded: bool = False
    ) -> Reply:
        reply = super().__new__(cls, text)
        reply.finish_reason = finish_reason
        reply.content_null = content_null
        reply.downgraded = downgraded  # this call's refusal of structured output turned it off for the run
        return reply

    def __reduce__(self) -> tuple[Any, ...]:  # pickled by the Ray engine with its attributes
        return (Reply, (str(self), self.finish_reason, self.content_null, self.downgraded))

    @property
    def truncated(self) -> bool:
        """The token limit cut the reply (``finish_reason == "length"``)."""
        return self.finish_reason == "length"


def reply_evidence(reply: object) -> dict[str, Any]:
    """What a row records about how a reply ended: ``finish_reason`` (where the backend said),
    ``truncated: True`` and ``content_null: True`` (only when so) and ``downgraded: True`` (the call
    whose structured-output refusal turned the schema off). Nothing for a plain ``str``."""
    if not isinstance(reply, Reply):
        return {}
    evidence: dict[str, Any] = {}
    if reply.finish_reason is not None:
        evidence["finish_reason"] = reply.finish_reason
    for key in ("truncated", "content_null", "downgraded"):
        if getattr(reply, key):
            evidence[key] = True
    return evidence


class BackendError(Exception):
    """One model call failed (after the backend's own retries); the run goes on."""


class ContextLengthError(BackendError):
    """The prompt does not fit the model's context (an HTTP 400 saying so): the row gets ``context_length``."""


class BackendFatalError(BackendError):
    """A backend problem no retry fixes (connection refused, 401, unknown model): the run stops."""


@runtime_checkable
class ChatBackend(Protocol):
    """An LLM or VLM that answers chat messages with text (temperature 0)."""

    name: str  # the model identifier recorded in run metadata

    def chat(
        self, messages: Sequence[Message], *, max_tokens: int = 512, json_schema: dict[str, Any] | None = None
    ) -> str:
        """The model's reply to one conversation."""
        ...

    def chat_many(
        self,
        conversations: Sequence[Sequence[Message]],
        *,
        max_tokens: int = 512,
        json_schema: dict[str, Any] | None = None,
    ) -> list[str]:
        """Replies to several conversations, in order (batched or concurrent)."""
        ...


@runtime_checkable
class DetectorBackend(Protocol):
    """An open-vocabulary detector (Grounding DINO)."""

    name: str

    def detect(self, image: Any, labels: Sequence[str]) -> list[Detection]:
        """Boxes for ``labels`` in ``image`` (a PIL image), best first."""
        ...


def chat_many_results(
    backend: ChatBackend,
    conversations: Sequence[Sequence[Message]],
    *,
    max_tokens: int = 512,
    json_schema: dict[str, Any] | None = None,
) -> list[str | BackendError]:
    """Replies in order, with a :class:`BackendError` in place of each failed conversation.

    Uses the backend's own ``chat_many_results`` when it has one (the HTTP backend does), else
    ``chat_many``; when that fails as a whole, each conversation is retried alone with ``chat`` so
    one bad call costs one row. :class:`BackendFatalError` always propagates.
    """
    if not conversations:
        return []
    own = getattr(backend, "chat_many_results", None)
    if callable(own):
        return list(own(conversations, max_tokens=max_tokens, json_schema=json_schema))
    try:
        return list(backend.chat_many(conversations, max_tokens=max_tokens, json_schema=json_schema))
    except BackendFatalError:
        raise
    except Exception:  # noqa: BLE001 - any failure of the batch: try one by one
        pass
    results: list[str | BackendError] = []
    for conversation in conversations:
        try:
            results.append(backend.chat(conversation, max_tokens=max_tokens, json_schema=json_schema))
        except BackendFatalError:
            raise
        except Exception as error:  # noqa: BLE001 - recorded on the row
            results.append(
                error if isinstance(error, BackendError) else BackendError(f"{type(error).__name__}: {error}")
            )
    return results


class CallCounter:
    """Thread-safe counts of model calls per role, for the run summary."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.calls: dict[str, int] = {}
        self.failures: dict[str, int] = {}

    def add(self, role: str, calls: int, failures: int = 0) -> None:
        """Count ``calls`` calls (``failures`` of them failed) for ``role``."""
        with self._lock:
            self.calls[role] = self.calls.get(role, 0) + calls
            if failures:
                self.failures[role] = self.failures.get(role, 0) + failures
