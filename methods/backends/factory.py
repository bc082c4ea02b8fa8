"""Build model backends from the run config's ``[llm]``, ``[vlm]`` and ``[detector]`` tables.

    [llm]                                   # an OpenAI-compatible server
    backend = "openai"
    base_url = "http://127.0.0.1:8000/v1"
    model = "qwen2.5-7b-instruct"
    api_key_env = "OPENAI_API_KEY"          # the variable's name, never the key
    concurrency = 32                        # requests in flight (default; suits vLLM)

    [vlm]                                   # a local Hugging Face folder (the [hf] extra)
    backend = "hf"
    path = "/models/Qwen2-VL-2B-Instruct"
    device = "cuda"

    backend = make_chat_backend("llm", config["llm"])
    detector = make_detector(config["detector"])

Models are never downloaded: ``hf`` loads with ``local_files_only``; ``openai`` talks to a
server the user runs. Unknown keys and missing required keys are one-line errors.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

from llmrg_data.errors import InputError


class NeedsBackends(Protocol):
    """What :func:`build_backends` reads of a method class (:class:`methods.base.Method` has it): the model
    roles its options need. A protocol, so that the backends package does not import ``methods.base``."""

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]: ...


OPENAI_KEYS: dict[str, Any] = {
    "backend": "openai",
    "base_url": None,
    "model": None,
    "api_key_env": None,
    "concurrency": 32,
    "timeout": 120.0,
    "max_retries": 5,
    "json_mode": "auto",
    "image_format": "jpeg",
    "extra_body": None,
    "max_tokens": None,
}
HF_CHAT_KEYS: dict[str, Any] = {
    "backend": "hf",
    "path": None,
    "model": None,
    "kind": None,
    "device": "cpu",
    "dtype": "auto",
    "gguf_file": None,
    "chat_template": None,
    "batch_size": 8,
    "max_tokens": None,
}
HF_DETECTOR_KEYS: dict[str, Any] = {
    "backend": "hf",
    "path": None,
    "model": None,
    "device": "cpu",
    "box_threshold": 0.35,
    "text_threshold": 0.25,
}
# Keys that change where and how fast, not the answers (the model name stays compared): ignored when a resumed run is compared with the first one.
OPERATIONAL_KEYS = frozenset(
    {"base_url", "api_key_env", "concurrency", "timeout", "max_retries", "batch_size", "device"}
)


def backend_defaults(role: str, section: Mapping[str, Any]) -> dict[str, Any]:
    """The keys (with defaults) a backend section may have."""
    backend = section.get("backend", "openai" if "base_url" in section else "hf")
    if backend == "openai":
        if role == "detector":
            raise InputError(None, "[detector] backend 'openai' is not supported: detectors run with backend = 'hf'")
        return dict(OPENAI_KEYS)
    if backend == "hf":
        return dict(HF_DETECTOR_KEYS if role == "detector" else HF_CHAT_KEYS)
    raise InputError(None, f"[{role}] backend must be 'openai' or 'hf', got {backend!r}")


def resolve_section(role: str, section: Mapping[str, Any], source: str = "config") -> dict[str, Any]:
    """A backend section with defaults filled in; InputError for unknown or missing keys."""
    try:
        defaults = backend_defaults(role, section)
    except InputError as error:
        raise InputError(source, error.message) from None
    unknown = sorted(set(section) - set(defaults))
    if unknown:
        raise InputError(
            source, f"[{role}] unknown keys {unknown} for backend {defaults['backend']!r} (known: {sorted(defaults)})"
        )
    resolved = {**defaults, **dict(section)}
    if resolved["backend"] == "openai":
        for key in ("base_url", "model"):
            if not resolved.get(key):
                raise InputError(source, f"[{role}] backend 'openai' needs {key}")
    elif not resolved.get("path"):
        raise InputError(source, f"[{role}] backend 'hf' needs path (a local model folder)")
    if role != "detector" and resolved["backend"] == "hf" and resolved.get("kind") is None:
        resolved["kind"] = role
    return resolved


def _hf_module(role: str) -> Any:
    """``methods.backends.hf``, or one line naming the missing [models] extra."""
    try:
        from methods.backends import hf
    except ImportError as error:
        raise InputError(
            None, f"[{role}] backend 'hf' needs the [models] extra (torch, transformers): {error}"
        ) from None
    return hf


def make_chat_backend(role: str, section: Mapping[str, Any], warn: Callable[[str], None] | None = None) -> Any:
    """A :class:`~methods.backends.base.ChatBackend` for a resolved section."""
    if section["backend"] == "openai":
        from methods.backends.base import BackendFatalError
        from methods.backends.openai import OpenAIChatBackend

        try:
            return OpenAIChatBackend(
                section["base_url"],
                section["model"],
                api_key_env=section.get("api_key_env"),
                concurrency=int(section["concurrency"]),
                timeout=float(section["timeout"]),
                max_retries=int(section["max_retries"]),
                json_mode=section["json_mode"],
                image_format=section["image_format"],
                extra_body=section.get("extra_body"),
                on_warning=warn,
            )
        except (ValueError, BackendFatalError) as error:
            raise InputError(None, f"[{role}] {error}") from None
    backend = _hf_module(role).load_chat_model(
        section["path"],
        kind=section["kind"],
        device=section["device"],
        dtype=section["dtype"],
        gguf_file=section.get("gguf_file"),
        chat_template=section.get("chat_template"),
        batch_size=int(section["batch_size"]),
    )
    if section.get("model"):
        backend.name = section["model"]
    return backend


def make_detector(section: Mapping[str, Any]) -> Any:
    """A :class:`~methods.backends.base.DetectorBackend` for a resolved ``[detector]`` section."""
    detector = _hf_module("detector").load_detector(
        section["path"],
        device=section["device"],
        box_threshold=float(section["box_threshold"]),
        text_threshold=float(section["text_threshold"]),
    )
    if section.get("model"):
        detector.name = section["model"]
    return detector


def close_backends(built: Mapping[str, Any], given: Mapping[str, Any] | None) -> None:
    """Close the backends this run built (not those handed in)."""
    for backend in built.values():
        close = getattr(backend, "close", None)
        if callable(close) and not (given and backend in given.values()):
            close()


def build_backends(
    method: type[NeedsBackends],
    resolved: Mapping[str, Any],
    given: Mapping[str, Any] | None,
    warn: Callable[[str], None],
) -> dict[str, Any]:
    """The backends ``method`` needs with the resolved config: those ``given`` by role, the others built
    from their config tables (what the local runner and each Ray worker hand the method's context)."""
    backends: dict[str, Any] = {}
    for role in method.roles(resolved["options"]):
        if given and role in given:
            backends[role] = given[role]
        elif role == "detector":
            backends[role] = make_detector(resolved[role])
        else:
            backends[role] = make_chat_backend(role, resolved[role], warn)
    return backends
