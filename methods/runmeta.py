"""What a run records in ``OUT.meta.json``, and the checks that compare it with a new run.

    meta = base_meta(name, method_cls, resolved, prompts, data, data_sha, previous)   # at the start
    meta["backends"] = backend_records(built)     # per role: model, weights sha256, template, tokens ...
    meta["sent"] = sent_records(meta["backends"], new_rows)   # per role: what was actually sent
    meta["environment"] = environment()           # toolkit version and git commit, Python, torch, ...
    write_meta(meta_path, meta)                   # atomically (temporary file, then rename)
    config_differences(old_config, new_config)    # ["options.max_tokens: 48 -> 96", ...]
    resume_differences(previous, identity, hashes)  # ["llm.served_model 'a' -> 'b'", ...]: a resume refused
    sessions = earlier_sessions(previous, rows_in_file) + [open_session()]   # meta["sessions"]
    close_session(sessions[-1], rows_written, backend_records(built))               # at the end

``sessions`` keeps one object per invocation that wrote rows, oldest first: ``started``,
``ended`` (null when it was killed), ``identity`` ({role: record}, :mod:`methods.identity`),
``rows_written``, ``tokens`` (``{"prompt", "completion"}`` of that session, null when it was
killed before it could count) and ``backends`` (that session's backend records, each with its ``role``).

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


def resume_differences(
    previous: Mapping[str, Any], identity: Mapping[str, Mapping[str, Any]], prompt_hashes: Mapping[str, str]
) -> list[str]:
    """What differs between the model identities (and prompt template hashes) a file was written with and
    this run's: ``role.key 'old' -> 'new'`` each. Metadata written before sessions were kept is compared
    on the identity keys its ``backends`` records hold."""
    from methods.identity import identity_differences, last_identity

    old, exact = last_identity(previous)
    lines = identity_differences(old, identity, exact=exact) if old or exact else []
    before = previous.get("prompt_hashes")
    if isinstance(before, Mapping):
        for name in sorted(set(before) | set(prompt_hashes)):
            a, b = before.get(name), prompt_hashes.get(name)
            if a != b:
                lines.append(f"prompts.{name} {_short(a)} -> {_short(b)}")
    return lines


def _short(digest: str | None) -> str:
    return _MISSING if digest is None else repr(str(digest)[:12])


def earlier_sessions(previous: Mapping[str, Any], rows_in_file: int) -> list[dict[str, Any]]:
    """The sessions of a file being resumed, oldest first. A session killed before it ended (``ended``
    null) is given the rows it left in the file and ``tokens: null``; one that wrote nothing is dropped.
    Metadata of an older version (``sessions`` a count) becomes one session from its top-level fields,
    with ``merged_sessions`` (the count) and ``tokens: null`` (they covered only its last session)."""
    kept = previous.get("sessions")
    if isinstance(kept, list):
        sessions = [dict(session) for session in kept if isinstance(session, Mapping)]
    elif rows_in_file:
        recorded = previous.get("backends")
        backends: Mapping[str, Any] = recorded if isinstance(recorded, Mapping) else {}
        sessions = [
            {
                "started": previous.get("started"),
                "ended": previous.get("date"),
                "identity": None,
                "rows_written": rows_in_file,
                "tokens": None,
                "backends": [{"role": role, **dict(record)} for role, record in backends.items()],
                "merged_sessions": int(kept or 1),
            }
        ]
    else:
        sessions = []
    for session in sessions:
        if session.get("ended") is None:
            others = sum(int(s.get("rows_written") or 0) for s in sessions if s is not session)
            session["rows_written"] = max(0, rows_in_file - others)
            session["tokens"] = None
    return [session for session in sessions if session.get("rows_written")]


def open_session() -> dict[str, Any]:
    """This invocation's session record, as written at its start (``ended`` null until it ends; the
    ``identity`` is filled in before its first row is written)."""
    return {
        "started": now(),
        "ended": None,
        "identity": {},
        "rows_written": 0,
        "tokens": {"prompt": 0, "completion": 0},
        "backends": [],
    }


def close_session(session: dict[str, Any], rows_written: int, records: Mapping[str, Any]) -> None:
    """Fill in the session's end, rows and, from this session's backend records, tokens and backends."""
    totals = token_totals(records)
    session["ended"] = now()
    session["rows_written"] = int(rows_written)
    session["tokens"] = {
        "prompt": sum(t["prompt"] for t in totals.values()),
        "completion": sum(t["completion"] for t in totals.values()),
    }
    session["backends"] = [{"role": role, **dict(record)} for role, record in records.items()]


def write_meta(path: str | Path, meta: Mapping[str, Any]) -> None:
    """Write the run metadata atomically."""
    write_json_atomic(Path(path), dict(meta))
