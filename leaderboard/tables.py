"""The numbers every renderer shows, computed once from a loaded board.

    view = board_view(board, stale)           # BoardView: split tables, method x split tables, breakdowns
    view.splits[("talk2car", "test")].rows    # re-scored rows (ranked, with CIs) then reported rows
    view.method_tables["talk2car"]            # one row per method name, one column per split (for papers)
    view.breakdowns[("talk2car", "test", "expression_type")]

Accuracies are percentages (the scorer's fractions x 100); mean IoU stays a fraction (0.453), as
the terminal prints it (how each is written: :mod:`leaderboard.formatting`). Re-scored rows carry
the 95 % CI, a rank from the scorer's paired comparisons (statistically tied rows share a rank), and the ``bold``
(best re-scored value) and ``underline`` (not significantly worse than it) flags. Reported rows
carry only the published value and its rule; they are never ranked, tested or given a CI, and
they are marked apart in every output (bold marks the best reported value within their own block,
among the rows counted under the same rule). Expression-type columns follow the taxonomy's order
(``llmrg_data.taxonomy.TAGS``) in every split; other breakdowns put their largest bucket first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeVar

from evaluators.intervals import stored_interval_method, stored_test_method
from leaderboard.formatting import BREAKDOWN_DIMENSIONS, FRACTION_METRICS, METRICS, percent, short_rule
from leaderboard.ranking import rank_groups, ranks_from_groups, tied_with
from leaderboard.records import Board, Entry


@dataclass
class Row:
    """One method in one split's table."""

    entry: Entry
    reported: bool
    value: float | None  # Acc@0.5 in percent
    ci: tuple[float, float] | None = None
    metrics: dict[str, float | None] = field(default_factory=dict)
    n: int | None = None
    rule: str = ""
    rank: int | None = None
    bold: bool = False
    underline: bool = False
    failures: int | None = None
    source: str = ""
    note: str = ""
    stale: list[str] = field(default_factory=list)
    frames: int | None = None  # frames of the split (the clusters of its interval)
    ci_method: str | None = None  # the stored method of the interval (evaluators.intervals)


@dataclass
class SplitTable:
    """The table of one dataset and split: re-scored rows by rank, then reported rows."""

    dataset: str
    split: str
    rows: list[Row]
    compared: bool  # whether paired comparisons exist for the re-scored rows
    notes: list[str] = field(default_factory=list)
    test_method: str | None = None  # the stored paired test of the comparison (evaluators.intervals)

    @property
    def rescored(self) -> list[Row]:
        """The re-scored rows."""
        return [r for r in self.rows if not r.reported]

    @property
    def reported(self) -> list[Row]:
        """The reported rows."""
        return [r for r in self.rows if r.reported]


@dataclass
class Cell:
    """One value of a breakdown or method table."""

    value: float | None
    ci: tuple[float, float] | None = None
    n: int | None = None
    small_n: bool = False
    bold: bool = False
    underline: bool = False
    reported: bool = False
    rule: str = ""
    frames: int | None = None  # frames of the bucket: its interval is rough below MIN_CLUSTERS
    ci_method: str | None = None  # the stored method of the interval (evaluators.intervals)

    @property
    def few_frames(self) -> bool:
        """Whether the cell's interval comes from fewer than MIN_CLUSTERS frames (the scorer's warning)."""
        from evaluators.intervals import MIN_CLUSTERS

        return self.value is not None and self.frames is not None and self.frames < MIN_CLUSTERS


@dataclass
class MethodRow:
    """One method across the splits of a dataset (the papers' "Method | val | test" table)."""

    entry: Entry
    reported: bool
    cells: dict[str, Cell]
    group: tuple[str, ...] = ()  # the splits this row has a value for: rows of one block are grouped by them

    @property
    def rules(self) -> list[str]:
        """The distinct rules of this row's values."""
        return list(dict.fromkeys(c.rule for c in self.cells.values() if c.rule))


@dataclass
class MethodTable:
    """Methods x splits for one dataset."""

    dataset: str
    splits: list[str]
    rows: list[MethodRow]
    test_methods: list[str | None] = field(default_factory=list)  # the stored paired tests behind the underline


@dataclass
class Breakdown:
    """Acc@0.5 of each re-scored method per bucket of one dimension (e.g. expression type)."""

    dataset: str
    split: str
    dimension: str
    buckets: list[str]
    bucket_n: dict[str, int]
    rows: list[tuple[Entry, dict[str, Cell]]]
    significance: bool  # whether underline comes from per-bucket paired comparisons
    test_method: str | None = None  # the stored paired test behind the underline


@dataclass
class BoardView:
    """Everything a renderer needs."""

    board: Board
    splits: dict[tuple[str, str], SplitTable]
    method_tables: dict[str, MethodTable]
    breakdowns: dict[tuple[str, str, str], Breakdown]
    stale: list[str]


def _ci(result: dict[str, Any], metric: str = "acc@0.5") -> tuple[float, float] | None:
    interval = (result.get("ci95") or {}).get(metric)
    if not interval or len(interval) != 2 or interval[0] is None:
        return None
    return (100.0 * float(interval[0]), 100.0 * float(interval[1]))


NO_BOX_KEYS = ("null_box_with_error", "missing_scored_as_wrong")


def _failures(result: dict[str, Any]) -> int | None:
    """Samples scored as misses because no box was given: null boxes (with an error) and missing ids."""
    failures = result.get("failures")
    if not isinstance(failures, dict):
        return None
    counts = [failures[k] for k in NO_BOX_KEYS if isinstance(failures.get(k), int)]
    return sum(counts) if counts else None


_Marked = TypeVar("_Marked", Row, Cell)


def _mark_best(cells: list[_Marked]) -> _Marked | None:
    """Set ``bold`` on the cells (or rows) with the highest value; return the first of them."""
    present = [c for c in cells if c.value is not None]
    if len(present) < 2:  # a lone value is not "best" of anything
        return None
    best_value = max(c.value for c in present if c.value is not None)
    best = None
    for cell in present:
        if cell.value == best_value:
            cell.bold = True
            best = best or cell
    return best


def split_table(board: Board, dataset: str, split: str, stale: dict[str, list[str]]) -> SplitTable:
    """The rows of one dataset/split: ranks and flags from the stored paired comparison."""
    rescored: list[Row] = []
    reported: list[Row] = []
    for entry in board.entries:
        if entry.is_reported:
            published = entry.reported_for(dataset, split)
            if published is None:
                continue
            metrics: dict[str, float | None] = {}
            for item in entry.reported:
                if (item.dataset, item.split) == (dataset, split):  # published in percent; mean IoU as a fraction
                    metrics[item.metric] = item.value / 100 if item.metric in FRACTION_METRICS else item.value
            reported.append(
                Row(
                    entry=entry,
                    reported=True,
                    value=published.value,
                    metrics=metrics,
                    rule=published.rule,
                    source=published.source,
                    note=published.note,
                )
            )
            continue
        result = entry.results.get((dataset, split))
        if result is None:
            continue
        rescored.append(
            Row(
                entry=entry,
                reported=False,
                value=percent(result.get("acc@0.5")),
                ci=_ci(result),
                metrics={m: result.get(m) if m in FRACTION_METRICS else percent(result.get(m)) for m in METRICS},
                n=result.get("n"),
                rule=str(result.get("rule", "")),
                failures=_failures(result),
                stale=stale.get(entry.id, []),
                frames=(result.get("bootstrap") or {}).get("clusters"),
                ci_method=stored_interval_method(entry.results[(dataset, split)]),
            )
        )
    rescored.sort(key=lambda r: (-(r.value or 0.0), r.entry.name.lower(), r.entry.id))
    reported.sort(key=lambda r: (-(r.value or 0.0), r.entry.name.lower(), r.entry.id))
    notes: list[str] = []
    comparison = board.comparisons.get((dataset, split))
    pairs = (comparison or {}).get("comparison", {}).get("pairs", []) if comparison else []
    compared = False
    if len(rescored) == 1:
        rescored[0].rank = 1
    elif len(rescored) > 1:
        accuracy = {r.entry.id: r.value or 0.0 for r in rescored}
        ids = set(accuracy)
        known = {p.get("a") for p in pairs} | {p.get("b") for p in pairs}
        if comparison and ids <= known:
            groups = comparison.get("comparison", {}).get("tied_groups") or []
            ranks = ranks_from_groups(groups, ids) or rank_groups(accuracy, pairs)
            for row in rescored:
                row.rank = ranks[row.entry.id]
            compared = True
        else:
            notes.append("no paired comparison stored for these entries: ranks by accuracy only (run rescore)")
            for index, row in enumerate(rescored):
                row.rank = index + 1
    # Re-scored block: best in bold, the rows tied with it (paired test) underlined.
    best = _mark_best(rescored)
    if best is not None and compared:
        tied = tied_with(best.entry.id, pairs)
        for row in rescored:
            if not row.bold and row.entry.id in tied:
                row.underline = True
    # Reported block: bold compares only numbers counted under the same rule (IoU > 0.5 is not IoU >= 0.5).
    for same_rule in rows_by_rule(reported).values():
        _mark_best(same_rule)
    notes += few_frames_notes(rescored)
    return SplitTable(dataset, split, rescored + reported, compared, notes, stored_test_method(comparison))


def rows_by_rule(rows: list[Row]) -> dict[str, list[Row]]:
    """Rows grouped by their rule as shown (``short_rule``), in their order."""
    groups: dict[str, list[Row]] = {}
    for row in rows:
        groups.setdefault(short_rule(row.rule), []).append(row)
    return groups


def few_frames_notes(rows: list[Row]) -> list[str]:
    """The scorer's few-frames warning for rows whose interval comes from fewer than MIN_CLUSTERS frames."""
    from evaluators.intervals import FEW_CLUSTERS_WARNING, MIN_CLUSTERS

    by_frames: dict[int, list[str]] = {}
    for row in rows:
        if row.frames is not None and 0 < row.frames < MIN_CLUSTERS:
            by_frames.setdefault(row.frames, []).append(row.entry.name)
    return [
        f"{', '.join(names)}: 95 % {FEW_CLUSTERS_WARNING.format(k=k, min=MIN_CLUSTERS)}"
        for k, names in sorted(by_frames.items())
    ]


def method_table(board: Board, dataset: str, tables: dict[tuple[str, str], SplitTable]) -> MethodTable:
    """Methods x splits: each entry once, its Acc@0.5 per split, flags taken from the split tables."""
    splits = [split for ds, split in board.splits() if ds == dataset]
    rows: dict[str, MethodRow] = {}
    order: list[str] = []
    for split in splits:
        for row in tables[(dataset, split)].rows:
            if row.entry.id not in rows:
                rows[row.entry.id] = MethodRow(row.entry, row.reported, {})
                order.append(row.entry.id)
            rows[row.entry.id].cells[split] = Cell(
                value=row.value,
                ci=row.ci,
                n=row.n,
                bold=row.bold,
                underline=row.underline,
                reported=row.reported,
                rule=row.rule,
                frames=row.frames,
                ci_method=row.ci_method,
            )
    position = {split: index for index, split in enumerate(splits)}
    for method_row in rows.values():
        method_row.group = tuple(
            s for s in splits if method_row.cells.get(s) is not None and method_row.cells[s].value is not None
        )

    def key(entry_id: str) -> tuple[int, int, list[int], float, str]:
        # Re-scored block first. Inside a block, rows are grouped by the splits they have (all splits
        # first, then those with the later split, e.g. test-only before val-only), and each group is
        # sorted by its primary metric: Acc@0.5 on the last split it has. No group sinks below another
        # by a missing value, so the best of a group is its first row.
        row = rows[entry_id]
        primary = row.group[-1] if row.group else ""
        value = row.cells[primary].value if primary else None
        later_first = sorted(-position[s] for s in row.group)
        return (1 if row.reported else 0, -len(row.group), later_first, -(value or 0.0), row.entry.name.lower())

    tests = [tables[(dataset, split)].test_method for split in splits if tables[(dataset, split)].compared]
    return MethodTable(dataset, splits, [rows[i] for i in sorted(order, key=key)], tests)


def breakdown(board: Board, dataset: str, split: str, dimension: str) -> Breakdown | None:
    """Acc@0.5 per bucket of ``dimension`` for the re-scored entries of a split (``None`` if none has it)."""
    entries = [e for e in board.entries if not e.is_reported and (dataset, split) in e.results]
    buckets: list[str] = []
    bucket_n: dict[str, int] = {}
    found = False
    for entry in entries:
        table = (entry.results[(dataset, split)].get("breakdowns") or {}).get(dimension)
        if not isinstance(table, dict):
            continue
        found = True
        for bucket, stats in table.items():
            if bucket not in bucket_n:
                buckets.append(bucket)
                bucket_n[bucket] = int(stats.get("n") or 0)
    if not found:
        return None
    if dimension == "expression_type":  # the vocabulary's order, the same in every split
        from llmrg_data.taxonomy import TAGS

        buckets = [t for t in TAGS if t in bucket_n] + sorted(b for b in buckets if b not in TAGS)
    else:
        buckets.sort(key=lambda b: (-bucket_n[b], b))
    comparison = board.comparisons.get((dataset, split)) or {}
    per_bucket = (comparison.get("breakdowns") or {}).get(dimension) or {}
    rows: list[tuple[Entry, dict[str, Cell]]] = []
    for entry in entries:
        table = (entry.results[(dataset, split)].get("breakdowns") or {}).get(dimension) or {}
        method = stored_interval_method(entry.results[(dataset, split)])  # buckets: the headline accuracy's method
        cells = {}
        for bucket in buckets:
            stats = table.get(bucket)
            if not isinstance(stats, dict):
                cells[bucket] = Cell(None)
                continue
            interval = stats.get("ci95")
            ci = None
            if interval and len(interval) == 2 and interval[0] is not None:
                ci = (100.0 * interval[0], 100.0 * interval[1])
            cells[bucket] = Cell(
                value=percent(stats.get("acc@0.5")),
                ci=ci,
                n=stats.get("n"),
                small_n=bool(stats.get("small_n")),
                frames=stats.get("frames"),
                ci_method=method if ci is not None else None,
            )
        rows.append((entry, cells))
    significance = bool(per_bucket)
    for bucket in buckets:
        column = [cells[bucket] for _, cells in rows]
        best = _mark_best(column)
        pairs = (per_bucket.get(bucket) or {}).get("pairs") if significance else None
        if best is None or not pairs:
            continue
        best_id = next(entry.id for entry, cells in rows if cells[bucket] is best)
        tied = tied_with(best_id, pairs)
        for entry, cells in rows:
            if not cells[bucket].bold and entry.id in tied:
                cells[bucket].underline = True
    rows.sort(key=lambda item: (-(entry_value(item[0], dataset, split) or 0.0), item[0].name.lower()))
    return Breakdown(dataset, split, dimension, buckets, bucket_n, rows, significance, stored_test_method(comparison))


def entry_value(entry: Entry, dataset: str, split: str) -> float | None:
    """An entry's Acc@0.5 (percent) on a split, re-scored or reported."""
    if entry.is_reported:
        published = entry.reported_for(dataset, split)
        return None if published is None else published.value
    result = entry.results.get((dataset, split))
    return None if result is None else percent(result.get("acc@0.5"))


def board_view(
    board: Board, stale: dict[str, list[str]] | None = None, stale_lines: list[str] | None = None
) -> BoardView:
    """Compute every table of ``board`` (``stale``: entry id -> reasons its results are out of date)."""
    stale = stale or {}
    tables = {pair: split_table(board, *pair, stale) for pair in board.splits()}
    methods = {dataset: method_table(board, dataset, tables) for dataset in board.datasets()}
    breakdowns: dict[tuple[str, str, str], Breakdown] = {}
    for dataset, split in board.splits():
        for dimension in BREAKDOWN_DIMENSIONS:
            table = breakdown(board, dataset, split, dimension)
            if table is not None:
                breakdowns[(dataset, split, dimension)] = table
    return BoardView(board, tables, methods, breakdowns, list(stale_lines or []))
