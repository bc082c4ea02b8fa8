"""What a run did, counted over its whole predictions file: rows, errors, fallbacks, parses, alerts.

    summary = run_method(...)                 # a RunSummary
    summary.errors, summary.fallbacks, summary.parses, summary.echoes, summary.failed_rows
    summary.alerts()                          # the lines the end of a run must say plainly
    summary.all_failed                        # every row ended in an error: the CLI exits 1

"Most rows" means more than half of the file's rows.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class RunSummary:
    """What a run did: counts over the whole predictions file, plus this session's costs."""

    method: str
    out: Path
    meta: Path
    rows: int = 0  # rows in the predictions file now
    total: int = 0  # rows the run covers (the data, or its first ``limit`` rows)
    new_rows: int = 0  # written in this session
    resumed_rows: int = 0  # already there when this session started
    errors: dict[str, int] = field(default_factory=dict)  # error type -> rows (whole file)
    fallbacks: dict[str, int] = field(default_factory=dict)  # fallback -> rows (whole file)
    null_boxes: int = 0
    cache: dict[str, dict[str, int]] = field(default_factory=dict)  # kind -> hits/misses (this session)
    calls: dict[str, int] = field(default_factory=dict)  # role -> model calls (this session)
    call_failures: dict[str, int] = field(default_factory=dict)
    models: dict[str, str] = field(default_factory=dict)
    parses: dict[str, int] = field(default_factory=dict)  # how answers were read -> rows (whole file)
    failed_rows: int = 0  # rows with an error (whole file), fallback box or not
    tokens: dict[str, dict[str, int]] = field(default_factory=dict)  # role -> prompt/completion (this session)
    downgrades: dict[str, str] = field(default_factory=dict)  # role -> why structured output was dropped
    # where the batches ran: {"name": "local", "workers": 1} or Ray's name, workers, hosts and address
    engine: dict[str, Any] = field(default_factory=lambda: {"name": "local", "workers": 1})
    seconds: float = 0.0
    repaired_bytes: int = 0  # partial last line cut off on resume
    complete: bool = False
    interrupted: bool = False

    @property
    def parse_failures(self) -> int:
        """Rows whose answer could not be read (``parse_failure``)."""
        return self.errors.get("parse_failure", 0)

    @property
    def echoes(self) -> int:
        """Rows whose reply repeated the prompt or an example (``echo``)."""
        return self.errors.get("echo", 0)

    @property
    def all_failed(self) -> bool:
        """Every row of the file ended in an error (the CLI then exits non-zero)."""
        return self.rows > 0 and self.failed_rows == self.rows

    def alerts(self) -> list[str]:
        """The lines a run's end must say plainly: failed rows, most rows fallbacks/echoes/backend
        errors, a refused structured-output option."""
        lines = []
        n = self.rows
        if self.all_failed:
            lines.append(f"every row failed ({n:,} of {n:,}): {_listing(self.errors)}")
        elif self.failed_rows:
            lines.append(f"{self.failed_rows:,} of {n:,} rows failed: {_listing(self.errors)}")
        for what, count in (
            ("fell back to the declared fallback", sum(self.fallbacks.values())),
            ("were echoes of the prompt (the model repeated it instead of answering)", self.echoes),
            ("were backend errors", self.errors.get("backend_error", 0)),
        ):
            if n and count * 2 > n:
                lines.append(f"most rows {what}: {count:,} of {n:,}")
        for role, why in self.downgrades.items():
            lines.append(f"{role}: structured output refused, asked in plain text: {why}")
        return lines

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready counts (paths as strings) and the alert lines."""
        record = asdict(self)
        record["out"] = str(self.out)
        record["meta"] = str(self.meta)
        record["alerts"] = self.alerts()
        return record


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during a run: what was saved is kept; ``summary`` says how much."""

    def __init__(self, summary: RunSummary) -> None:
        super().__init__(f"interrupted after {summary.rows} rows")
        self.summary = summary


def _listing(counts: Mapping[str, int]) -> str:
    return ", ".join(f"{name} {count:,}" for name, count in counts.items())


def count_records(summary: RunSummary, records: Sequence[Mapping[str, Any]]) -> None:
    """Fill the summary's whole-file counts (errors, fallbacks, parses, null boxes) from the rows."""
    errors: Counter[str] = Counter()
    fallbacks: Counter[str] = Counter()
    parses: Counter[str] = Counter()
    for record in records:
        if record.get("error"):
            errors[str(record["error"])] += 1
        if record.get("fallback"):
            fallbacks[str(record["fallback"])] += 1
        if record.get("parse"):
            parses[str(record["parse"])] += 1
    summary.rows = len(records)
    summary.errors = dict(sorted(errors.items()))
    summary.fallbacks = dict(sorted(fallbacks.items()))
    summary.parses = dict(sorted(parses.items()))
    summary.failed_rows = sum(errors.values())
    summary.null_boxes = sum(record.get("box") is None for record in records)
