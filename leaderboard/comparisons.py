"""A board's stored paired comparisons: one file per split over the entries re-scored on it.

payload = compare_split(board, "talk2car", "test", {"a": path_a, "b": path_b}, data)   # None below two
write_comparison(board.path, "talk2car", "test", payload)
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from leaderboard.board import load_board, make_readable, recorded_data
from leaderboard.records import COMPARISONS_DIR, Board, results_file
from llmrg_data.fileio import sha256_file, write_json_atomic


def _comparison_payload(
    dataset: str, split: str, board: Board, members: Mapping[str, Path], data: Path, result: dict[str, Any]
) -> dict[str, Any]:
    from leaderboard.evaluator_calls import current_versions

    versions = current_versions()
    return {
        "dataset": dataset,
        "split": split,
        "scorer_version": versions["scorer_version"],
        "taxonomy_version": versions["taxonomy_version"],
        "n_boot": board.config.n_boot,
        "seed": board.config.seed,
        "data_sha256": sha256_file(data),
        "entries": {entry_id: sha256_file(path) for entry_id, path in sorted(members.items())},
        "comparison": result["comparison"],
        "breakdowns": result.get("breakdowns", {}),
    }


def compare_split(
    board: Board, dataset: str, split: str, members: Mapping[str, Path], data: Path
) -> dict[str, Any] | None:
    """The stored comparison payload for a split (``None`` when fewer than two entries are re-scored)."""
    if len(members) < 2:
        return None
    from leaderboard.evaluator_calls import compare

    result = compare(members, data, board.config)
    return _comparison_payload(dataset, split, board, members, data, result)


def split_members(board: Board, dataset: str, split: str, exclude: str | None = None) -> dict[str, Path]:
    members: dict[str, Path] = {}
    for entry in board.entries:
        if entry.is_reported or entry.id == exclude or (dataset, split) not in entry.results:
            continue
        path = entry.predictions_path
        if path is not None:  # predictions no longer found: left out (find_stale reports the comparison)
            members[entry.id] = path
    return members


def write_comparison(board_dir: Path, dataset: str, split: str, payload: dict[str, Any] | None) -> None:
    path = board_dir / COMPARISONS_DIR / results_file(dataset, split)
    if payload is None:
        path.unlink(missing_ok=True)
    else:
        write_json_atomic(path, payload)
        make_readable(path)


def refresh_comparison(board_dir: Path, pair: tuple[str, str], data_hint: Path | None) -> None:
    board = load_board(board_dir)
    members = split_members(board, *pair)
    if len(members) < 2:
        write_comparison(board_dir, *pair, None)
        return
    data = data_hint or recorded_data(board, pair)
    if data is None:
        return  # the comparison stays stale; build reports it
    write_comparison(board_dir, *pair, compare_split(board, *pair, members, data))
