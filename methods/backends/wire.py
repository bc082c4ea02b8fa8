"""Toolkit chat messages in the OpenAI wire format (image parts become base64 ``data:`` URLs).

    to_openai_messages([{"role": "user", "content": [{"type": "image", "image": pil}, {"type": "text", "text": "?"}]}])
    image_data_url(pil, "png")      # "data:image/png;base64,..."

The image encoding (``jpeg`` at quality 95, or ``png``) changes what a model sees, so it is part
of the backend's identity in cache keys and run metadata.
"""

from __future__ import annotations

import base64
import io
import os
from collections.abc import Sequence
from typing import Any

import httpx

from methods.backends.base import Message

JPEG_QUALITY = 95


def image_data_url(image: Any, image_format: str = "jpeg") -> str:
    """A PIL image as a ``data:image/...;base64,`` URL (JPEG quality 95, or PNG)."""
    buffer = io.BytesIO()
    fmt = image_format.lower()
    if fmt in ("jpg", "jpeg"):
        rgb = image if image.mode == "RGB" else image.convert("RGB")
        rgb.save(buffer, format="JPEG", quality=JPEG_QUALITY)
        mime = "image/jpeg"
    elif fmt == "png":
        image.save(buffer, format="PNG")
        mime = "image/png"
    else:
        raise ValueError(f"image_format must be jpeg or png, got {image_format!r}")
    return f"data:{mime};base64,{base64.b64encode(buffer.getvalue()).decode('ascii')}"


def to_openai_messages(messages: Sequence[Message], image_format: str = "jpeg") -> list[dict[str, Any]]:
    """Convert toolkit messages to the OpenAI wire format (image parts -> ``image_url`` data URLs)."""
    converted = []
    for message in messages:
        content = message.get("content")
        if isinstance(content, str) or content is None:
            converted.append({"role": message["role"], "content": content or ""})
            continue
        parts = []
        for part in content:
            kind = part.get("type")
            if kind == "text":
                parts.append({"type": "text", "text": part["text"]})
            elif kind == "image":
                parts.append({"type": "image_url", "image_url": {"url": image_data_url(part["image"], image_format)}})
            elif kind == "image_url":
                parts.append(part)
            else:
                raise ValueError(f"unknown message part type {kind!r}")
        if all(p["type"] == "text" for p in parts):
            converted.append({"role": message["role"], "content": "\n".join(p["text"] for p in parts)})
        else:
            converted.append({"role": message["role"], "content": parts})
    return converted


def proxy_configured() -> bool:
    """Whether the environment names an HTTP proxy (then the full httpx Client handles requests)."""
    names = ("http_proxy", "https_proxy", "all_proxy")
    return any(os.environ.get(name) or os.environ.get(name.upper()) for name in names)


def server_message(response: httpx.Response) -> str:
    """The server's error text, short and on one line."""
    try:
        payload = response.json()
        error = payload.get("error", payload) if isinstance(payload, dict) else payload
        text = error.get("message", str(error)) if isinstance(error, dict) else str(error)
    except ValueError:
        text = response.text
    text = " ".join(str(text).split())
    return text[:300] if text else response.reason_phrase
