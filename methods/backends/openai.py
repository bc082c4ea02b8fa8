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
``response_format={"type": "json_schema", ...}``. Any refusal of it -- a 4xx other than
401/403/404/408/429 on such a request, or a 5xx whose body names ``response_format``,
``json_schema`` or ``grammar`` (llama.cpp's server answers 500 for a schema it cannot turn into
a grammar), which is then not retried -- downgrades the backend once, for the rest of the run,
to plain text: the backend warns, asks the same call again without ``response_format`` and
records the downgrade (:meth:`OpenAIChatBackend.describe`, written to the run's ``meta.json``).
With ``json_mode = "json_schema"`` or ``"json_object"`` a refusal stops the run instead (the
mode was asked for explicitly). A 4xx that says the prompt exceeds the model's context (vLLM's and
OpenAI's "maximum context length", llama.cpp's "exceeds the available context size") is never
taken for a refusal: that call fails as :class:`~methods.backends.base.ContextLengthError` (the
row's error is ``context_length``) and the schema stays on. What was actually sent is counted
(``sent`` in :meth:`OpenAIChatBackend.describe`: ``structured_output`` ``json_schema``,
``json_object``, ``none`` when no request carried a schema, or ``downgraded``). Methods send a schema only with prompts that ask for the answer
alone; a prompt that asks for reasoning first is sent without one (the reasoning stays outside
the JSON, the answer is read from the last line).

Each reply is a :class:`~methods.backends.base.Reply` carrying the choice's ``finish_reason``
(``"length"``: cut by ``max_tokens``) and whether ``content`` was null. The server's token usage
(``usage`` of each completion) is summed in ``stats``.
"""

from __future__ import annotations

import json
import os
import random
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx

from methods.backends.base import BackendError, BackendFatalError, ContextLengthError, Message, Reply
from methods.backends.wire import (  # noqa: F401 - image_data_url re-exported
    image_data_url,
    proxy_configured,
    server_message,
    to_openai_messages,
)

RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504})
JSON_MODES = ("auto", "json_schema", "json_object", "off")
DEFAULT_CONCURRENCY = 32  # requests in flight: what a vLLM server batches well
# 4xx answers that are not about the request's options (auth, route/model, timeouts, rate limits).
_NOT_A_REFUSAL = frozenset({401, 403, 404, 408, 409, 425, 429})
_STRUCTURED_WORDS = ("response_format", "json_schema", "grammar")
# How servers say a prompt is too long: OpenAI and vLLM ("This model's maximum context length is 4096
# tokens", code context_length_exceeded; "... longer than the maximum model length of 4096"), llama.cpp
# ("the request exceeds the available context size", type exceed_context_size_error).
_CONTEXT_WORDS = (
    "context length",
    "context_length",
    "context size",
    "context_size",
    "context window",
    "maximum model length",
)


def exceeds_context(response: httpx.Response) -> bool:
    """Whether ``response`` is a 4xx saying the prompt is longer than the model's context."""
    if not 400 <= response.status_code < 500 or response.status_code in _NOT_A_REFUSAL:
        return False
    text = response.text.lower()
    return any(words in text for words in _CONTEXT_WORDS)


def refuses_structured_output(response: httpx.Response) -> bool:
    """Whether ``response`` (to a request with ``response_format``) refuses structured output
    (a context-length error is not a refusal: :func:`exceeds_context`)."""
    status = response.status_code
    if exceeds_context(response):
        return False
    if 400 <= status < 500:
        return status not in _NOT_A_REFUSAL
    if status >= 500:
        text = response.text.lower()
        return any(word in text for word in _STRUCTURED_WORDS)
    return False


class OpenAIChatBackend:
    """Chat completions against an OpenAI-compatible server, with retries and bounded concurrency."""

    def __init__(
        self,
        base_url: str,
        model: str,
        *,
        api_key_env: str | None = None,
        concurrency: int = DEFAULT_CONCURRENCY,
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
        if proxy_configured():
            self._client = httpx.Client(headers=headers, timeout=self._timeout, limits=limits)
        else:
            uses_tls = self.base_url.startswith("https://")
            self._transport = httpx.HTTPTransport(limits=limits, verify=True if uses_tls else False)
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()
        self._json_refused = json_mode == "off"
        self.downgrade: dict[str, Any] | None = None  # the refusal that switched to plain text
        self.served_model: str | None = None  # the ``model`` the server names in its first completion
        self.system_fingerprint: str | None = None
        self._identified = False  # identify() has asked once
        self.stats = {"requests": 0, "retries": 0, "failures": 0, "prompt_tokens": 0, "completion_tokens": 0}
        # what was sent: completions asked with a response_format, and without one
        self.sent = {"schema_requests": 0, "plain_requests": 0}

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
            return self._client.post(url, json=body)  # type: ignore[union-attr]  # built when no transport is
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
        structured = "response_format" in body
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
                if structured and refuses_structured_output(response):
                    return response  # a refusal of response_format: no retry helps
                if attempt >= self.max_retries:
                    raise BackendError(
                        f"HTTP {response.status_code} after {attempt + 1} attempts: {server_message(response)}"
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
        with self._lock:
            self.sent["plain_requests" if response_format is None else "schema_requests"] += 1
        response = self._post(body)
        downgraded = False
        if response_format is not None and refuses_structured_output(response):
            response, downgraded = self._downgrade(body, response)
        if response.status_code in (401, 403):
            raise BackendFatalError(
                f"{self.base_url}: HTTP {response.status_code} (check the API key): {server_message(response)}"
            )
        if response.status_code == 404:
            raise BackendFatalError(
                f"{self.base_url}: HTTP 404 (wrong base URL or unknown model {self.model!r}): {server_message(response)}"
            )
        if exceeds_context(response):
            raise ContextLengthError(f"HTTP {response.status_code}: {server_message(response)}")
        if response.status_code >= 400:
            raise BackendError(f"HTTP {response.status_code}: {server_message(response)}")
        return self._content(response, downgraded)

    def _downgrade(self, body: dict[str, Any], refusal: httpx.Response) -> tuple[httpx.Response, bool]:
        """After a refusal of ``response_format``: plain text from now on (``auto``), or stop the run."""
        message = f"HTTP {refusal.status_code}: {server_message(refusal)}"
        if self.json_mode != "auto":
            raise BackendFatalError(
                f"{self.base_url} refused response_format ({message}) although json_mode = {self.json_mode!r} "
                "asks for it: set json_mode = 'auto' (downgrade to plain text) or 'off'"
            )
        with self._lock:
            first = not self._json_refused
            self._json_refused = True
            if first:
                self.downgrade = {
                    "from": "json_schema",
                    "to": "off",
                    "status": refusal.status_code,
                    "message": server_message(refusal),
                    "after_requests": self.stats["requests"],
                }
        if first:
            self._warn(
                f"{self.base_url} refused response_format ({message}): asking in plain text for the rest of the run"
            )
        body.pop("response_format", None)
        with self._lock:
            self.sent["plain_requests"] += 1
        return self._post(body), first

    def structured_output(self) -> str:
        """The structured-output mode now in use: ``json_schema``, ``json_object`` or ``off``."""
        if self._json_refused:
            return "off"
        return "json_object" if self.json_mode == "json_object" else "json_schema"

    def identify(self) -> None:
        """Read the served model id and ``system_fingerprint`` from a first reply, if none came yet:
        one request of one token (counted in ``requests`` and ``tokens``). A server that fails it
        leaves both unknown (a warning says so); a fatal error (nothing listens, 401, 404) stops the run."""
        with self._lock:
            if self.served_model is not None or self._identified:
                return
            self._identified = True
        try:
            self.chat([{"role": "user", "content": "Reply with OK."}], max_tokens=1)
        except BackendFatalError:
            raise
        except BackendError as error:
            self._warn(f"{self.base_url}: could not read the served model from a first reply ({error})")

    def sent_record(self) -> dict[str, Any]:
        """What was actually sent: ``structured_output`` (``downgraded`` after a refusal, ``none`` when
        no completion carried a schema, else the mode) and the request counts with and without one."""
        with self._lock:
            sent = dict(self.sent)
        if self.downgrade is not None:
            mode = "downgraded"
        elif not sent["schema_requests"]:
            mode = "none"
        else:
            mode = self.structured_output()
        return {"structured_output": mode, **sent}

    def identity(self) -> dict[str, Any]:
        """What changes this model's answers, as far as a client can tell: part of every cache key and
        of each session in the run metadata. The served model id and ``system_fingerprint`` come from the
        first reply (:meth:`identify` asks for one), ``root`` from ``/models`` (vLLM: the checkpoint path)."""
        self.identify()
        info = self.server_info() or {}
        return {
            "name": self.model,
            "served_model": self.served_model,
            "system_fingerprint": self.system_fingerprint,
            "root": info.get("root") if isinstance(info, dict) else None,
            "image_format": self.image_format,
            "json_mode": self.json_mode,
            "extra_body": dict(sorted(self.extra_body.items())) or None,
        }

    def describe(self) -> dict[str, Any]:
        """What the run metadata records about this backend (server, structured output, tokens)."""
        with self._lock:
            stats = dict(self.stats)
        return {
            "backend": "openai",
            "base_url": self.base_url,
            "model": self.model,
            "served_model": self.served_model,
            "system_fingerprint": self.system_fingerprint,
            "server": self.server_info(),
            "chat_template": "the server's own (applied server-side, not visible to the client)",
            "json_mode": self.json_mode,
            "structured_output": self.structured_output(),
            "downgrade": self.downgrade,
            "sent": self.sent_record(),
            "concurrency": self.concurrency,
            "tokens": {"prompt": stats["prompt_tokens"], "completion": stats["completion_tokens"]},
            "requests": stats["requests"],
            "retries": stats["retries"],
            "failures": stats["failures"],
        }

    _server_info: dict[str, Any] | None  # set by server_info's first call

    def server_info(self) -> dict[str, Any] | None:
        """The server's ``/models`` entry for this model (``None`` if it does not say), asked once."""
        if hasattr(self, "_server_info"):
            return self._server_info
        info: dict[str, Any] | None = None
        try:
            response = httpx.get(f"{self.base_url}/models", headers=self._headers, timeout=5.0)
            if response.status_code == 200:
                entries = response.json().get("data") or []
                match = [e for e in entries if isinstance(e, dict) and e.get("id") == self.model]
                info = (match or entries or [None])[0]
        except (httpx.HTTPError, ValueError, AttributeError):
            info = None
        self._server_info = info
        return info

    def _content(self, response: httpx.Response, downgraded: bool = False) -> Reply:
        try:
            payload = response.json()
            choice = payload["choices"][0]
            content = choice["message"].get("content")
        except (ValueError, KeyError, IndexError, TypeError, AttributeError):
            raise BackendError(f"malformed chat completion from {self.base_url}: {response.text[:200]!r}") from None
        usage = payload.get("usage") or {}
        with self._lock:
            if self.served_model is None and isinstance(payload, dict):
                self.served_model = payload.get("model")
                self.system_fingerprint = payload.get("system_fingerprint")
            self.stats["prompt_tokens"] += int(usage.get("prompt_tokens") or 0)
            self.stats["completion_tokens"] += int(usage.get("completion_tokens") or 0)
        if isinstance(content, list):  # some servers answer with content parts
            content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
        finish = choice.get("finish_reason") if isinstance(choice, dict) else None
        return Reply(
            str(content or ""),
            finish_reason=None if finish is None else str(finish),
            content_null=content is None,
            downgraded=downgraded,
        )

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
