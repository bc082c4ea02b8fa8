"""A model role's identity: everything about it that changes an output, in one record.

    record = role_identity(backend, max_tokens=64)   # {"name", "weights_sha256" | "served_model",
                                                     #  "system_fingerprint", "dtype", ..., "max_tokens"}
    identity_key(record)                             # "3f9a0c1d2e4b" (how the cache lists it)
    identity_differences(old, new)                   # ["llm.served_model 'a' -> 'b'", ...]
    last_identity(meta)                              # ({role: record}, exact) a file was written with

The same record goes into every cache key of the role (captions, detections) and into each
session of the run metadata (``sessions[i]["identity"]``), so a resume can be compared with it.
A backend says what changes its answers through ``identity()`` (weights sha256, revision, dtype,
chat template sha256, thresholds; for an OpenAI-compatible server the served model id and
``system_fingerprint`` of its first reply, the image encoding, ``json_mode``, ``extra_body``);
a backend without one is known by its name. Speed-only settings (base URL, concurrency, batch
size, device) are never in it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

from llmrg_data.errors import InputError

DETECTOR_SETTINGS = ("box_threshold", "text_threshold")
_MISSING = "<absent>"


class MixedModelsError(InputError):
    """A run that would mix model identities in one predictions file (a resume with another model,
    Ray workers with different models): refused before a row is written."""


def role_identity(backend: Any, **settings: Any) -> dict[str, Any]:
    """The backend's ``identity()`` (or its name), its detector thresholds, and the call ``settings``
    (the role's ``max_tokens``): the record a role's cache keys and the run metadata hold."""
    describe = getattr(backend, "identity", None)
    record = dict(describe()) if callable(describe) else {"name": str(getattr(backend, "name", type(backend).__name__))}
    for key in DETECTOR_SETTINGS:
        if key not in record and isinstance(getattr(backend, key, None), (int, float)):
            record[key] = float(getattr(backend, key))
    return {**record, **settings}


def identity_key(record: Mapping[str, Any]) -> str:
    """A short, stable name for one identity record (the first 12 hex digits of its sha256)."""
    return hashlib.sha256(json.dumps(record, sort_keys=True, default=str).encode()).hexdigest()[:12]


def last_identity(meta: Mapping[str, Any]) -> tuple[dict[str, dict[str, Any]], bool]:
    """``({role: record}, True)`` of the last session that recorded one; for metadata written before
    sessions held identities, ``(its backends records, False)``: they hold the identity keys among others,
    so only the keys both sides have can be compared."""
    sessions = meta.get("sessions")
    for session in reversed(sessions if isinstance(sessions, list) else []):
        identity = session.get("identity") if isinstance(session, Mapping) else None
        if isinstance(identity, Mapping) and identity:
            return {role: dict(record) for role, record in identity.items() if isinstance(record, Mapping)}, True
    backends = meta.get("backends")
    if not isinstance(backends, Mapping):
        return {}, False
    return {role: dict(record) for role, record in backends.items() if isinstance(record, Mapping)}, False


def identity_differences(
    old: Mapping[str, Mapping[str, Any]], new: Mapping[str, Mapping[str, Any]], *, exact: bool = True
) -> list[str]:
    """Each ``role.key`` whose value differs, as ``role.key 'old' -> 'new'`` (``<absent>`` where one
    lacks it). With ``exact=False`` (old metadata without sessions) only keys both records hold count."""
    lines = []
    for role in sorted(set(old) | set(new)):
        before, after = dict(old.get(role) or {}), dict(new.get(role) or {})
        if role not in old or role not in new:
            if exact:
                lines.append(f"{role} {_shown(before or _MISSING)} -> {_shown(after or _MISSING)}")
            continue
        keys = set(before) | set(after) if exact else set(before) & set(after)
        for key in sorted(keys):
            a, b = before.get(key, _MISSING), after.get(key, _MISSING)
            if a != b:
                lines.append(f"{role}.{key} {_shown(a)} -> {_shown(b)}")
    return lines


def _shown(value: Any) -> str:
    if value == _MISSING:
        return _MISSING
    if isinstance(value, Mapping):
        return json.dumps(value, sort_keys=True, default=str)
    return repr(value)
