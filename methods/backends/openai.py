"""An OpenAI-compatible chat backend over HTTP (vLLM, Ollama, llama.cpp's server, Gemini, OpenAI).

    llm = OpenAIChatBackend("http://127.0.0.1:8000/v1", "qwen2.5-7b-instruct",
                            api_key_env="OPENAI_API_KEY", concurrency=16)
    reply = llm.chat([{"role": "user", "content": "Which id?"}])
    replies = llm.chat_many(conversations)                  # up to `concurrency` requests at once

Requests go to ``{base_url}/chat/completions`` with ``temperature: 0``. Image parts
(``{"type": "image", "image": PIL.Image}``) become base64 ``data:`` URLs; text-only messages are
sent as plain strings, which every server accepts. Timeouts, connection resets, 429 and 5xx are
retried with exponential backoff (``Retry-After`` honoured); 401/403/404 and a refused
connection stop the run (:class:`~methods.backends.base.BackendFatalError`).

Structured output: with ``json_mode="auto"`` (the default) a call given a JSON schema asks for
``response_format={"type": "json_schema", ...}``; when the server refuses it (HTTP 400/422 naming
the field, or any 400 on such a request), the backend says so once, drops ``response_format``
for the rest of the run and asks again in plain text (the prompts ask for JSON anyway).
"""

from __future__ import annotations

import base64
import io
import json
import os
import random
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx

from methods.backends.base import BackendError, BackendFatalError, Message

RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504})
JSON_MODES = ("auto", "json_schema", "json_object", "off")


def image_data_url(image: Any, image_format: str = "jpeg") -> str:
    """A PIL image as a ``data:image/...;base64,`` URL (JPEG quality 95, or PNG)."""
    buffer = io.BytesIO()
    fmt = image_format.lower()
    if fmt in ("jpg", "jpeg"):
        rgb = image if image.mode == "RGB" else image.convert("RGB")
        rgb.save(buffer, format="JPEG", quality=95)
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


def _proxy_configured() -> bool:
    """Whether the environment names an HTTP proxy (then the full httpx Client handles requests)."""
    names = ("http_proxy", "https_proxy", "all_proxy")
    return any(os.environ.get(name) or os.environ.get(name.upper()) for name in names)


def _server_message(response: httpx.Response) -> str:
    """The server's error text, short and on one line."""
    try:
        payload = response.json()
        error = payload.get("error", payload) if isinstance(payload, dict) else payload
        text = error.get("message", str(error)) if isinstance(error, dict) else str(error)
    except ValueError:
        text = response.text
    text = " ".join(str(text).split())
    return text[:300] if text else response.reason_phrase


class OpenAIChatBackend:
    """Chat completions against an OpenAI-compatible server, with retries and bounded concurrency."""

    def __init__(
        self,
        base_url: str,
        model: str,
        *,
        api_key_env: str | None = None,
        concurrency: int = 8,
        timeout: float = 120.0,
        max_retries: int = 5,
        backoff: float = 0.5,
        max_backoff: float = 30.0,
        json_mode: str = "auto",
        image_format: str = "jpeg",
        extra_body: dict[str, Any] | None = None,
        on_warning: Any = None,
    ) -> None:
        if not base_url.startswith(("http://", "https://")):
            raise ValueError(f"base_url must start with http:// or https://, got {base_url!r}")
        if json_mode not in JSON_MODES:
            raise ValueError(f"json_mode must be one of {', '.join(JSON_MODES)}, got {json_mode!r}")
        if concurrency < 1:
            raise ValueError(f"concurrency must be at least 1, got {concurrency}")
        self.thread_safe = True  # chat/chat_many may be called from several threads at once
        self.base_url = base_url.rstrip("/")
        self.model = model
        self.name = model
        self.concurrency = int(concurrency)
        self.max_retries = int(max_retries)
        self.backoff = float(backoff)
        self.max_backoff = float(max_backoff)
        self.json_mode = json_mode
        self.image_format = image_format
        self.extra_body = dict(extra_body or {})
        self._on_warning = on_warning
        headers = {"Content-Type": "application/json"}
        key = self._api_key(api_key_env)
        if key:
            headers["Authorization"] = f"Bearer {key}"
        limits = httpx.Limits(max_connections=self.concurrency, max_keepalive_connections=self.concurrency)
        self._headers = headers
        self._timeout = httpx.Timeout(timeout, connect=min(timeout, 10.0))
        # Without proxy settings, requests go straight to a pooled transport: the same connections,
        # timeouts and httpx exceptions, at about 2/3 of the Client's per-request CPU (which is what
        # limits throughput at high concurrency). With HTTP(S)_PROXY/ALL_PROXY set, the full Client
        # is used, so proxies and NO_PROXY are honoured as usual. A plain http:// server never
        # uses TLS, so no CA bundle is loaded for it (that costs ~45 ms per SSL context).
        self._client: httpx.Client | None = None
        self._transport: httpx.HTTPTransport | None = None
        if _proxy_configured():
            self._client = httpx.Client(headers=headers, timeout=self._timeout, limits=limits)
        else:
            uses_tls = self.base_url.startswith("https://")
            self._transport = httpx.HTTPTransport(limits=limits, verify=True if uses_tls else False)
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()
        self._json_refused = json_mode == "off"
        self.stats = {"requests": 0, "retries": 0, "failures": 0, "prompt_tokens": 0, "completion_tokens": 0}

    @staticmethod
    def _api_key(api_key_env: str | None) -> str | None:
        if api_key_env:
            key = os.environ.get(api_key_env)
            if not key:
                raise BackendFatalError(f"environment variable {api_key_env} (the API key) is not set")
            return key
        return os.environ.get("OPENAI_API_KEY") or None

    # -- one request -------------------------------------------------------------------------
    def _response_format(self, json_schema: dict[str, Any] | None) -> dict[str, Any] | None:
        if json_schema is None or self._json_refused:
            return None
        if self.json_mode == "json_object":
            return {"type": "json_object"}
        return {"type": "json_schema", "json_schema": {"name": "answer", "schema": json_schema, "strict": True}}

    def _warn(self, message: str) -> None:
        if self._on_warning is not None:
            self._on_warning(message)

    def _send(self, url: str, body: dict[str, Any]) -> httpx.Response:
        if self._transport is None:  # proxies configured: the full Client
            return self._client.post(url, json=body)  # type: ignore[union-attr]
        request = httpx.Request(
            "POST",
            url,
            content=json.dumps(body).encode(),
            headers=self._headers,
            extensions={"timeout": self._timeout.as_dict()},
        )
        response = self._transport.handle_request(request)
        try:
            response.read()
        finally:
            response.close()
        return response

    def _post(self, body: dict[str, Any]) -> httpx.Response:
        url = f"{self.base_url}/chat/completions"
        attempt = 0
        while True:
            delay: float | None = None
            try:
                with self._lock:
                    self.stats["requests"] += 1
                response = self._send(url, body)
            except httpx.ConnectError as error:
                if attempt == 0:
                    # One quick retry (a server still starting), then give up: nothing listens there.
                    delay = self.backoff
                else:
                    raise BackendFatalError(f"cannot connect to {url} ({error})") from None
            except (httpx.TimeoutException, httpx.RemoteProtocolError, httpx.ReadError, httpx.WriteError) as error:
                if attempt >= self.max_retries:
                    raise BackendError(f"{type(error).__name__} after {attempt + 1} attempts: {url}") from None
            else:
                if response.status_code < 400:
                    return response
                if response.status_code not in RETRY_STATUS:
                    return response
                if attempt >= self.max_retries:
                    raise BackendError(
                        f"HTTP {response.status_code} after {attempt + 1} attempts: {_server_message(response)}"
                    )
                retry_after = response.headers.get("retry-after")
                if retry_after:
                    try:
                        delay = min(float(retry_after), self.max_backoff)
                    except ValueError:
                        delay = None
            if delay is None:
                delay = min(self.max_backoff, self.backoff * (2**attempt)) * (0.5 + random.random() / 2)
            attempt += 1
            with self._lock:
                self.stats["retries"] += 1
            time.sleep(delay)

    def chat(
        self, messages: Sequence[Message], *, max_tokens: int = 512, json_schema: dict[str, Any] | None = None
    ) -> str:
        """The model's reply to one conversation (temperature 0)."""
        body: dict[str, Any] = {
            "model": self.model,
            "messages": to_openai_messages(messages, self.image_format),
            "temperature": 0,
            "max_tokens": int(max_tokens),
            **self.extra_body,
        }
        response_format = self._response_format(json_schema)
        if response_format is not None:
            body["response_format"] = response_format
        response = self._post(body)
        if response.status_code in (400, 422) and response_format is not None and self.json_mode == "auto":
            with self._lock:
                first = not self._json_refused
                self._json_refused = True
            if first:
                self._warn(
                    f"{self.base_url} refused response_format ({_server_message(response)}): "
                    "asking in plain text for the rest of the run"
                )
            body.pop("response_format")
            response = self._post(body)
        if response.status_code in (401, 403):
            raise BackendFatalError(
                f"{self.base_url}: HTTP {response.status_code} (check the API key): {_server_message(response)}"
            )
        if response.status_code == 404:
            raise BackendFatalError(
                f"{self.base_url}: HTTP 404 (wrong base URL or unknown model {self.model!r}): {_server_message(response)}"
            )
        if response.status_code >= 400:
            raise BackendError(f"HTTP {response.status_code}: {_server_message(response)}")
        return self._content(response)

    def _content(self, response: httpx.Response) -> str:
        try:
            payload = response.json()
            choice = payload["choices"][0]
            content = choice["message"].get("content")
        except (ValueError, KeyError, IndexError, TypeError, AttributeError):
            raise BackendError(f"malformed chat completion from {self.base_url}: {response.text[:200]!r}") from None
        usage = payload.get("usage") or {}
        with self._lock:
            self.stats["prompt_tokens"] += int(usage.get("prompt_tokens") or 0)
            self.stats["completion_tokens"] += int(usage.get("completion_tokens") or 0)
        if isinstance(content, list):  # some servers answer with content parts
            content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
        return content or ""

    # -- many requests -----------------------------------------------------------------------
    def _executor(self) -> ThreadPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=self.concurrency, thread_name_prefix="llmrg-http")
            return self._pool

    def chat_many_results(
        self,
        conversations: Sequence[Sequence[Message]],
        *,
        max_tokens: int = 512,
        json_schema: dict[str, Any] | None = None,
    ) -> list[str | BackendError]:
        """Replies in order, a :class:`BackendError` for each failed call; fatal errors propagate."""

        def one(conversation: Sequence[Message]) -> str | BackendError:
            try:
                return self.chat(conversation, max_tokens=max_tokens, json_schema=json_schema)
            except BackendFatalError:
                raise
            except BackendError as error:
                with self._lock:
                    self.stats["failures"] += 1
                return error

        if len(conversations) == 1:
            return [one(conversations[0])]
        futures = [self._executor().submit(one, c) for c in conversations]
        return [future.result() for future in futures]

    def chat_many(
        self,
        conversations: Sequence[Sequence[Message]],
        *,
        max_tokens: int = 512,
        json_schema: dict[str, Any] | None = None,
    ) -> list[str]:
        """Replies to several conversations, in order, ``concurrency`` at a time; raises on any failure."""
        results = self.chat_many_results(conversations, max_tokens=max_tokens, json_schema=json_schema)
        for result in results:
            if isinstance(result, BackendError):
                raise result
        return [str(r) for r in results]

    def close(self) -> None:
        """Close the connection pool and the worker threads."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._client is not None:
            self._client.close()
        if self._transport is not None:
            self._transport.close()
