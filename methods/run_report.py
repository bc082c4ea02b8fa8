"""A run report a reviewer can read: what ran, in how many sessions, how every answer was read.

    report = run_report("runs/llm-rg.jsonl")   # reads the predictions file and its meta.json; writes nothing
    report.identity      # {role: {"model": ..., "served_model": ..., "weights_sha256": ...}} (latest session)
    report.sessions      # [{"started", "ended", "rows_written", "tokens", "sent"}, ...] oldest first
    report.parses, report.errors, report.finish_reasons, report.truncated, report.content_null
    report.tokens        # {role: {"prompt": n, "completion": m}}, summed over the sessions
    report.failure_replies   # the five most common replies of failed rows: {"reply", "rows", "errors"}
    report.partial_lines     # 1 where the file ends in a partial line (a run in progress): left out, not an error
    report.to_dict()     # what ``llmrg-data runs show OUT --json`` prints
    print_report(console, report)   # what ``llmrg-data runs show OUT`` prints (fits 80 columns)

Sessions come from ``meta.json``'s ``sessions`` list (one object per ``llmrg-data run`` that wrote
rows). Metadata written before that list existed (``sessions`` a count) holds only the last
session's backends and tokens: the report then shows one session made of the top-level fields and
says how many sessions there were (``sessions_recorded`` is False). Failure replies are grouped by
their first :data:`REPLY_CHARS` characters, whitespace collapsed, so replies that differ only
after that count as one. The rows are read by :class:`methods.output.PredictionLog` without repairing
(a repeated ``sample_id`` or a malformed line is an InputError), the metadata by
:func:`methods.output.read_run_meta`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError

REPLY_CHARS = 60  # a failure reply is shown (and grouped) by this many characters
FAILURE_REPLIES = 5
# What the identity of a role shows, from a backend record of metadata without sessions.
IDENTITY_KEYS = (
    "model",
    "served_model",
    "system_fingerprint",
    "base_url",
    "weights_sha256",
    "revision",
    "dtype",
    "image_format",
    "json_mode",
)


@dataclass
class RunReport:
    """A predictions file's run, as :func:`run_report` reads it (see the module docstring)."""

    predictions: str
    meta: str
    method: str | None
    method_version: str | None
    status: str | None
    rows: int
    total: int | None
    partial_lines: int = 0  # 1 where the file ends in a partial line (left out of ``rows``)
    identity: dict[str, dict[str, Any]] = field(default_factory=dict)
    sessions: list[dict[str, Any]] = field(default_factory=list)
    sessions_count: int = 0
    sessions_recorded: bool = True  # False: older metadata, only the last session's details
    parses: dict[str, int] = field(default_factory=dict)
    errors: dict[str, int] = field(default_factory=dict)
    finish_reasons: dict[str, int] = field(default_factory=dict)
    truncated: int = 0
    content_null: int = 0
    tokens: dict[str, dict[str, int]] = field(default_factory=dict)
    failure_replies: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data."""
        return asdict(self)


def shorten(text: str | None, limit: int = REPLY_CHARS) -> str:
    """``text`` on one line (whitespace collapsed), cut to ``limit`` characters with ``...``."""
    line = " ".join(str(text or "").split())
    return line if len(line) <= limit else line[: limit - 3].rstrip() + "..."


def _tokens(value: Any) -> dict[str, dict[str, int]]:
    """``{role: {"prompt", "completion"}}`` from a session's or summary's ``tokens`` (a role -> counts map,
    or one prompt/completion pair, which is given the role ``all``)."""
    if not isinstance(value, Mapping):
        return {}
    if "prompt" in value or "completion" in value:
        value = {"all": value}
    return {
        str(role): {"prompt": int(counts.get("prompt") or 0), "completion": int(counts.get("completion") or 0)}
        for role, counts in value.items()
        if isinstance(counts, Mapping)
    }


def _mapping(value: Any) -> Mapping[str, Any]:
    """``value`` when it is a mapping, else an empty one (metadata written by other versions)."""
    return value if isinstance(value, Mapping) else {}


def _older_identity(meta: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Per role, the identity fields of the top-level ``backends`` records (or just the model name)."""
    backends = _mapping(meta.get("backends"))
    identity: dict[str, dict[str, Any]] = {}
    for role, model in dict(meta.get("models") or {}).items():
        record = _mapping(backends.get(role))
        entry = {key: record[key] for key in IDENTITY_KEYS if record.get(key) is not None}
        entry.setdefault("model", model)
        identity[str(role)] = entry
    return identity


def _sessions(meta: Mapping[str, Any]) -> tuple[list[dict[str, Any]], int, bool]:
    """The sessions (oldest first), how many there were, and whether each one is recorded."""
    listed = meta.get("sessions")
    if isinstance(listed, list) and all(isinstance(s, Mapping) for s in listed):
        sessions = [
            {
                "started": s.get("started"),
                "ended": s.get("ended"),
                "rows_written": s.get("rows_written"),
                "tokens": _tokens(s.get("tokens")),
                "sent": s.get("sent") or {},
                "identity": s.get("identity") or {},
            }
            for s in listed
        ]
        return sessions, len(sessions), True
    summary = _mapping(meta.get("summary"))
    last = {
        "started": meta.get("started"),
        "ended": meta.get("date"),
        "rows_written": summary.get("new_rows"),
        "tokens": _tokens(summary.get("tokens")),
        "sent": meta.get("sent") or {},
        "identity": _older_identity(meta),
    }
    count = listed if isinstance(listed, int) and not isinstance(listed, bool) and listed > 0 else 1
    return [last], count, count == 1


def _failure_replies(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The most common replies of failed rows (shortened), with their row count and error types."""
    counts: Counter[str] = Counter()
    errors: dict[str, Counter[str]] = {}
    for row in rows:
        if not row.get("error"):
            continue
        reply = shorten(row.get("raw_output")) if row.get("raw_output") is not None else "(no reply)"
        if row.get("content_null"):
            reply = "(content null)"
        counts[reply] += 1
        errors.setdefault(reply, Counter())[str(row["error"])] += 1
    return [
        {"reply": reply, "rows": count, "errors": dict(errors[reply].most_common())}
        for reply, count in counts.most_common(FAILURE_REPLIES)
    ]


def run_report(predictions: str | Path) -> RunReport:
    """The report of the run that wrote ``predictions`` (its ``.meta.json`` beside it); reads only."""
    from llmrg_data.fileio import sidecar_path
    from methods.output import PredictionLog, read_run_meta

    path = Path(predictions)
    if not path.is_file():
        raise InputError(path, "predictions file not found")
    meta = read_run_meta(path, "only runs of llmrg-data run have a report")
    log = PredictionLog(path)
    rows = log.read_existing(repair=False)  # a report never writes: a partial last line is left out
    sessions, count, recorded = _sessions(meta)
    tokens: dict[str, dict[str, int]] = {}
    for session in sessions:
        for role, pair in session["tokens"].items():
            total = tokens.setdefault(role, {"prompt": 0, "completion": 0})
            total["prompt"] += pair["prompt"]
            total["completion"] += pair["completion"]
    summary = _mapping(meta.get("summary"))

    def counted(key: str) -> dict[str, int]:
        return dict(Counter(str(row[key]) for row in rows if row.get(key)).most_common())

    return RunReport(
        predictions=str(path),
        meta=str(sidecar_path(path)),
        method=meta.get("method"),
        method_version=meta.get("method_version"),
        status=meta.get("status"),
        rows=len(rows),
        partial_lines=1 if log.partial_bytes else 0,
        total=summary.get("total"),
        identity=dict(sessions[-1]["identity"]),
        sessions=[{k: v for k, v in s.items() if k != "identity"} for s in sessions],
        sessions_count=count,
        sessions_recorded=recorded,
        parses=counted("parse"),
        errors=counted("error"),
        finish_reasons=counted("finish_reason"),
        truncated=sum(row.get("truncated") is True for row in rows),
        content_null=sum(row.get("content_null") is True for row in rows),
        tokens=tokens,
        failure_replies=_failure_replies(rows),
    )


def partial_line_note(count: int) -> str:
    """The line that says a report left out a partial last line (``count`` is 0 or 1)."""
    return f"{count} partial last line (a run in progress, or killed mid-write: resuming cuts it)"


def _listing(counts: Mapping[str, int]) -> str:
    return ", ".join(f"{name} {count:,}" for name, count in counts.items()) or "none"


def _sent_text(sent: Mapping[str, Any]) -> str:
    parts = []
    for role, record in sent.items():
        if isinstance(record, Mapping):
            mode = str(record.get("structured_output", "?"))
            where = record.get("downgraded_at") if isinstance(record.get("downgraded_at"), Mapping) else None
            if where and where.get("sample_id"):
                mode += f" at {where['sample_id']}"
            parts.append(f"{role} {mode}")
    return ", ".join(parts)


def print_report(console: Any, report: RunReport) -> None:
    """The report for a terminal (a rich Console): a grid of labels and values that wrap within their
    column, so it reads whole at 80 columns; paths are printed whole on their own lines."""
    from rich.table import Table
    from rich.text import Text

    status = report.status or "unknown"
    total = f" of {report.total:,}" if isinstance(report.total, int) else ""
    title = f"run {report.method} v{report.method_version}: {status}, {report.rows:,}{total} rows"
    console.print(Text(title, style="bold"))
    console.print(Text.assemble(("predictions ", "dim"), report.predictions), soft_wrap=True)
    console.print(Text.assemble(("meta ", "dim"), report.meta), soft_wrap=True)
    grid = Table.grid(padding=(0, 1))
    grid.add_column(style="bold", no_wrap=True)
    grid.add_column(overflow="fold")
    for role, identity in report.identity.items():
        # a session's identity record names the model "name" (methods.identity), older metadata "model"
        model = identity.get("model", identity.get("name", "?"))
        details = ", ".join(f"{k} {v}" for k, v in identity.items() if k not in ("model", "name") and v is not None)
        grid.add_row(f"model {role}", Text(f"{model}" + (f" ({details})" if details else "")))
    sessions = str(report.sessions_count)
    if not report.sessions_recorded:
        sessions += " (older metadata: only the last session is recorded)"
    grid.add_row("sessions", sessions)
    first = report.sessions_count - len(report.sessions) + 1
    for number, session in enumerate(report.sessions, start=first):
        rows = session.get("rows_written")
        text = f"{session.get('started')} to {session.get('ended') or 'killed'}"
        text += f", {rows:,} rows" if isinstance(rows, int) else ""
        tokens = session.get("tokens") or {}
        if tokens:
            text += "; tokens " + ", ".join(f"{r} {t['prompt']:,}+{t['completion']:,}" for r, t in tokens.items())
        if session.get("sent"):
            text += "; sent " + _sent_text(session["sent"])
        grid.add_row(f"  {number}.", Text(text))
    grid.add_row("parse", _listing(report.parses))
    grid.add_row("errors", _listing(report.errors))
    ends = _listing(report.finish_reasons)
    grid.add_row("finish", f"{ends}; truncated {report.truncated:,}, content null {report.content_null:,}")
    tokens_text = ", ".join(
        f"{r} {t['prompt']:,} prompt / {t['completion']:,} completion" for r, t in report.tokens.items()
    )
    grid.add_row("tokens", tokens_text or "none")
    console.print(grid)
    if report.failure_replies:
        console.print(Text(f"most common failure replies (first {REPLY_CHARS} characters):", style="bold"))
        replies = Table.grid(padding=(0, 1))
        replies.add_column(justify="right", no_wrap=True)
        replies.add_column(overflow="fold")
        for item in report.failure_replies:
            replies.add_row(f"  {item['rows']:,}", Text(f"{', '.join(item['errors'])}: {item['reply']}"))
        console.print(replies)
    if report.partial_lines:
        console.print(Text(partial_line_note(report.partial_lines), style="bold yellow"))
