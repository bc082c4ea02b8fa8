"""What a method needs from a model, as small protocols every backend implements.

Chat backends (LLMs and VLMs alike) take OpenAI-style messages. A message's ``content`` is a
string or a list of parts: ``{"type": "text", "text": ...}`` and
``{"type": "image", "image": PIL.Image.Image}``; each backend converts images to what its
model wants (a base64 data URL for HTTP, pixel tensors for transformers).

    reply = llm.chat([{"role": "user", "content": "Which id? ..."}])
    replies = llm.chat_many([messages_a, messages_b])      # batched / concurrent
    found = detector.detect(image, ["car", "tree"])       # list[Detection], xywh pixels
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

Message = dict[str, Any]


@dataclass(frozen=True)
class Detection:
    """One detector output: an xywh pixel box, its label and score."""

    box: tuple[float, float, float, float]
    label: str
    score: float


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
