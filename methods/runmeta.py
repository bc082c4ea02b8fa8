"""What a run records in ``OUT.meta.json``, and the checks that compare it with a new run.

    meta = base_meta(name, method_cls, resolved, prompts, data, data_sha, previous)   # at the start
    meta["backends"] = backend_records(built)     # per role: model, weights sha256, template, tokens ...
    meta["sent"] = sent_records(meta["backends"], new_rows)   # per role: what was actually sent
    meta["environment"] = environment()           # toolkit version and git commit, Python, torch, ...
    write_meta(meta_path, meta)                   # atomically (temporary file, then rename)
    config_differences(old_config, new_config)    # ["options.max_tokens: 48 -> 96", ...]

The metadata is a plain JSON object; another engine (Ray) writes the same keys through these
functions, so a predictions file reads the same whichever engine wrote it.
"""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from llmrg_data import __version__
from llmrg_data.fileio import write_json_atomic

_MISSING = "<absent>"


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def toolkit_commit() -> str | None:
    """The git commit of the toolkit when it runs from a checkout (``+dirty`` with local changes), else None."""
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{commit}+dirty" if dirty else commit or None


def environment() -> dict[str, Any]:
    """Versions that can change a run's answers: toolkit (and its commit), Python, and the model
    libraries already imported by the backends (none is imported here)."""
    record: dict[str, Any] = {
        "toolkit_version": __version__,
        "toolkit_commit": toolkit_commit(),
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
    }
    for module in ("torch", "transformers", "httpx"):
        loaded = sys.modules.get(module)
        if loaded is not None:
            record[module] = getattr(loaded, "__version__", None)
    return record


def backend_records(backends: Mapping[str, Any]) -> dict[str, Any]:
    """Per role, what the backend says about itself (``describe()``), or its name."""
    records: dict[str, Any] = {}
    for role, backend in backends.items():
        describe = getattr(backend, "describe", None)
        records[role] = dict(describe()) if callable(describe) else {"model": str(getattr(backend, "name", role))}
    return records


def token_totals(records: Mapping[str, Any]) -> dict[str, dict[str, int]]:
    """``{role: {"prompt": n, "completion": m}}`` from :func:`backend_records` (roles that count tokens)."""
    totals = {}
    for role, record in records.items():
        tokens = record.get("tokens") if isinstance(record, Mapping) else None
        if isinstance(tokens, Mapping):
            totals[role] = {"prompt": int(tokens.get("prompt") or 0), "completion": int(tokens.get("completion") or 0)}
    return totals


def sent_records(records: Mapping[str, Any], new_rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per role, what this session actually sent (the backend's ``sent``: ``structured_output`` is
    ``json_schema``, ``json_object``, ``none`` when no request carried a schema, or ``downgraded``;
    request counts), and for a downgrade, the first row whose call was refused (``downgraded_at``:
    its sample id and step, from the rows' ``downgraded`` flags, and the request count then).
    Roles whose backend does not say (detectors, in-process test doubles) are left out."""
    first = next(
        (
            (str(row["sample_id"]), step)
            for row in new_rows
            for step, flagged in (
                ("extraction", (row.get("extraction") or {}).get("downgraded")),
                ("answer", row.get("downgraded")),
            )
            if flagged
        ),
        None,
    )
    sent: dict[str, dict[str, Any]] = {}
    for role, record in records.items():
        if not isinstance(record, Mapping) or not isinstance(record.get("sent"), Mapping):
            continue
        entry = dict(record["sent"])
        downgrade = record.get("downgrade")
        if isinstance(downgrade, Mapping):
            entry["downgraded_at"] = {
                "sample_id": first[0] if first else None,
                "step": first[1] if first else None,
                "after_requests": downgrade.get("after_requests"),
            }
        sent[role] = entry
    return sent


def _flatten(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def config_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """The dotted keys whose values differ, as ``key: old -> new`` (``<absent>`` where one lacks it)."""
    before, after = _flatten(old), _flatten(new)
    lines = []
    for key in sorted(set(before) | set(after)):
        a, b = before.get(key, _MISSING), after.get(key, _MISSING)
        if a != b:
            lines.append(f"{key}: {a if a is _MISSING else repr(a)} -> {b if b is _MISSING else repr(b)}")
    return lines


def write_meta(path: str | Path, meta: Mapping[str, Any]) -> None:
    """Write the run metadata atomically."""
    write_json_atomic(Path(path), dict(meta))
