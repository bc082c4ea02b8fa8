"""Re-scoring a whole board with the installed scorer and taxonomy.

    summary = rescore("board")                                  # data found by the paths the results recorded
    summary = rescore("board", data=["prepared/talk2car/val.parquet"])
    summary.scored, summary.comparisons, summary.changed

Everything is scored and compared before any file is written.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from leaderboard.board import dumps, load_board, make_readable, recorded_data
from leaderboard.comparisons import compare_split, split_members, write_comparison
from leaderboard.records import ENTRIES_DIR, ENTRY_FILE, RESULTS_DIR, results_file
from leaderboard.registry import Progress, _split_of
from leaderboard.sources import stored_report
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, write_text_atomic


@dataclass
class RescoreSummary:
    """What :func:`rescore` did."""

    scored: list[tuple[str, str, str]] = field(default_factory=list)  # (entry id, dataset, split)
    comparisons: list[tuple[str, str]] = field(default_factory=list)
    changed: list[str] = field(default_factory=list)  # "entry dataset split: acc 43.51 -> 43.60"


def data_by_split(paths: Sequence[str | Path]) -> dict[tuple[str, str], Path]:
    """Prepared split files keyed by the (dataset, split) in their Parquet metadata."""
    from llmrg_data.schema import read_metadata

    out: dict[tuple[str, str], Path] = {}
    for raw in paths:
        path = Path(raw)
        if not path.is_file():
            raise InputError(path, "data file not found")
        try:
            meta = read_metadata(path)
        except Exception as error:  # pyarrow raises several types for a non-Parquet file
            raise InputError(path, f"not a prepared Parquet file ({type(error).__name__})") from None
        dataset, split = meta.get("dataset"), meta.get("split")
        if not isinstance(dataset, str) or not isinstance(split, str):
            raise InputError(path, "has no llmrg_data metadata naming its dataset and split (prepare it first)")
        if (dataset, split) in out:
            raise InputError(path, f"a second --data file for {dataset} {split}")
        out[(dataset, split)] = path
    return out


def rescore(
    board_dir: str | Path, data: Sequence[str | Path] | None = None, progress: Progress | None = None
) -> RescoreSummary:
    """Re-score every re-scored entry from its copied predictions with the current scorer and taxonomy.

    ``data`` gives the prepared splits; a split without one falls back to the data file recorded
    in the stored results when it still exists with the same sha256. Everything is scored and
    compared before any file is written.
    """
    from leaderboard.evaluator_calls import score

    board = load_board(board_dir)
    given = data_by_split(data or [])
    pairs = sorted({pair for entry in board.entries if not entry.is_reported for pair in entry.results})
    resolved: dict[tuple[str, str], Path] = {}
    for pair in pairs:
        path = given.get(pair) or recorded_data(board, pair)
        if path is None:
            raise InputError(
                board.path, f"no data for {pair[0]} {pair[1]}: pass data= with the prepared {pair[1]}.parquet"
            )
        resolved[pair] = path
    summary = RescoreSummary()
    new_results: dict[str, dict[tuple[str, str], dict[str, Any]]] = {}
    for entry in board.entries:
        if entry.is_reported:
            continue
        predictions = entry.predictions_path
        if predictions is None:
            raise InputError(
                entry.path / ENTRY_FILE,
                f"predictions not found at {entry.predictions_source} (relative to the board) nor at their absolute "
                "path: put the file back, or add the entry again with copy_predictions=True",
            )
        actual = sha256_file(predictions)
        if actual != entry.predictions_sha256:
            raise InputError(
                predictions, f"sha256 {actual[:12]}… differs from entry.json's {str(entry.predictions_sha256)[:12]}…"
            )
        for pair in entry.results:
            if progress:
                progress(f"scoring {entry.id} on {pair[0]} {pair[1]}")
            report = score(predictions, resolved[pair], board.config)
            if _split_of(report, resolved[pair]) != pair:
                raise InputError(resolved[pair], f"holds {_split_of(report, resolved[pair])}, expected {pair}")
            new_results.setdefault(entry.id, {})[pair] = report
            summary.scored.append((entry.id, *pair))
            before, after = entry.results[pair].get("acc@0.5"), report.get("acc@0.5")
            if before != after:
                summary.changed.append(f"{entry.id} {pair[0]} {pair[1]}: Acc@0.5 {_pct(before)} -> {_pct(after)}")
    comparisons: dict[tuple[str, str], dict[str, Any] | None] = {}
    for pair in pairs:
        members = split_members(board, *pair)
        if progress and len(members) > 1:
            progress(f"comparing {len(members)} entries on {pair[0]} {pair[1]}")
        comparisons[pair] = compare_split(board, *pair, members, resolved[pair])
        if comparisons[pair] is not None:
            summary.comparisons.append(pair)
    for entry_id, results in new_results.items():
        for pair, report in results.items():
            path = board.path / ENTRIES_DIR / entry_id / RESULTS_DIR / results_file(*pair)
            write_text_atomic(path, dumps(stored_report(report, board.path, resolved[pair])))
            make_readable(path)
    for pair, payload in comparisons.items():
        write_comparison(board.path, *pair, payload)
    return summary


def _pct(value: Any) -> str:
    return "?" if not isinstance(value, (int, float)) else f"{100 * value:.2f}"
