"""The board: a folder of plain-text files that diff well in git.

    board = load_board("boards/talk2car")        # validates every file; InputError names the bad one
    board.config.rule                            # "official" or "paper": how re-scored entries are scored
    for entry in board.entries: entry.name, entry.kind, entry.results   # results: (dataset, split) -> dict
    board.comparisons[("talk2car", "test")]      # the scorer's paired comparisons of that split

Layout (every file JSON, indented, keys in a fixed order)::

    BOARD/board.json                               title, description, rule, n_boot, seed, split order
    BOARD/entries/<id>/entry.json                  metadata: name, kind, authors, links, date, models, ...
    BOARD/entries/<id>/predictions.<ext>           only with copy_predictions: the predictions, copied
    BOARD/entries/<id>/predictions.meta.json       their run metadata, copied with them when there is a sidecar
    BOARD/entries/<id>/results/<dataset>.<split>.json   the scorer's report.to_dict() for that split
    BOARD/comparisons/<dataset>.<split>.json       compare_predictions(...).to_dict() over the split's entries

A re-scored entry's ``entry.json`` keeps the predictions' sha256 and where they came from
(``predictions.source``: a path relative to the board and an absolute one, see
:mod:`leaderboard.sources`); the file itself is copied into the entry only when asked.
The records (:class:`BoardConfig`, :class:`Entry`, :class:`ReportedResult`, :class:`Board`) and
the layout's names are in :mod:`leaderboard.records`.

Entries of kind ``reported`` hold published numbers in ``entry.json`` (``reported``: a list of
``{dataset, split, metric, value, rule, source}``, ``value`` in percent as published) and have no
predictions, results or comparisons: they never get confidence intervals or significance.
"""

from __future__ import annotations

import json
import os
import re
import unicodedata
from pathlib import Path
from typing import Any

from leaderboard.entry_file import read_entry
from leaderboard.records import (
    BOARD_FILE,
    BOARD_FORMAT,
    COMPARISONS_DIR,
    DEFAULT_SPLIT_ORDER,
    ENTRIES_DIR,
    RULES,
    Board,
    BoardConfig,
    Entry,
    results_file,
)
from leaderboard.sources import recorded_data_file
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, write_json_atomic
from llmrg_data.loaders.jsonfile import read_json


def slugify(name: str) -> str:
    """An entry id from a method name: lowercase ASCII letters, digits and hyphens (at most 60 chars)."""
    text = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode().lower()
    slug = re.sub(r"[^a-z0-9]+", "-", text).strip("-")[:60].strip("-")
    return slug or "entry"


def rule_text(rule: str, threshold: float = 0.5) -> str:
    """The scorer's rule string for ``rule`` ("official"/"paper") at ``threshold``, e.g. ``official: IoU > 0.5``."""
    from evaluators.params import rule_text as scorer_rule_text

    if rule not in RULES:
        raise InputError(None, f"unknown rule {rule!r} (expected official or paper)")
    return scorer_rule_text(rule, threshold)


def read_config(path: Path) -> BoardConfig:
    """Read and check ``board.json``."""
    payload = read_json(path)
    if not isinstance(payload, dict):
        raise InputError(path, f"expected an object, got {type(payload).__name__}")
    if payload.get("format") != BOARD_FORMAT:
        raise InputError(path, f"format is {payload.get('format')!r}, expected {BOARD_FORMAT!r}")
    rule = payload.get("rule", "paper")
    if rule not in RULES:
        raise InputError(path, f"rule {rule!r} must be 'official' or 'paper'", "rule")
    n_boot = payload.get("n_boot", 1000)
    if not isinstance(n_boot, int) or isinstance(n_boot, bool) or n_boot < 1:
        raise InputError(path, f"n_boot must be a positive integer, got {n_boot!r}", "n_boot")
    seed = payload.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise InputError(path, f"seed must be an integer, got {seed!r}", "seed")
    order = payload.get("split_order", list(DEFAULT_SPLIT_ORDER))
    if not isinstance(order, list) or not all(isinstance(s, str) for s in order):
        raise InputError(path, "split_order must be a list of split names", "split_order")
    for key in ("title", "description"):
        if not isinstance(payload.get(key, ""), str):
            raise InputError(path, f"{key} must be a string", key)
    return BoardConfig(
        title=payload.get("title", "Leaderboard"),
        description=payload.get("description", ""),
        rule=rule,
        n_boot=n_boot,
        seed=seed,
        split_order=order,
    )


def load_board(board_dir: str | Path) -> Board:
    """Read a board folder, checking every file; a problem raises :class:`InputError` naming the file."""
    root = Path(board_dir)
    if not root.is_dir():
        raise InputError(root, "board folder not found" if not root.exists() else "is not a folder")
    config_path = root / BOARD_FILE
    if not config_path.is_file():
        raise InputError(root, f"has no {BOARD_FILE} (create one with: llmrg-data leaderboard init --board {root})")
    config = read_config(config_path)
    entries: list[Entry] = []
    entries_dir = root / ENTRIES_DIR
    if entries_dir.is_dir():
        for entry_dir in sorted(p for p in entries_dir.iterdir() if p.is_dir() and not p.name.startswith(".")):
            entries.append(read_entry(entry_dir))
    comparisons: dict[tuple[str, str], dict[str, Any]] = {}
    comparisons_dir = root / COMPARISONS_DIR
    if comparisons_dir.is_dir():
        for path in sorted(comparisons_dir.glob("*.json")):
            payload = read_json(path)
            if not isinstance(payload, dict) or not isinstance(payload.get("comparison"), dict):
                raise InputError(path, "expected an object with a 'comparison' from the scorer")
            dataset, split = payload.get("dataset"), payload.get("split")
            if not isinstance(dataset, str) or not isinstance(split, str) or path.name != results_file(dataset, split):
                raise InputError(path, "dataset/split missing or not matching the file name")
            comparisons[(dataset, split)] = payload
    return Board(path=root, config=config, entries=entries, comparisons=comparisons)


def write_config(board_dir: str | Path, config: BoardConfig) -> Path:
    """Write ``board.json`` (atomically)."""
    path = Path(board_dir) / BOARD_FILE
    write_json_atomic(path, config.to_dict())
    make_readable(path)
    return path


def dumps(payload: Any) -> str:
    """The JSON text every board file uses (indented, UTF-8, trailing newline)."""
    return json.dumps(payload, indent=2, ensure_ascii=False) + "\n"


def make_readable(path: Path) -> None:
    """Give ``path`` (and, for a folder, everything in it) the modes the umask allows, not mkstemp's 0600/0700."""
    umask = os.umask(0)
    os.umask(umask)
    paths = [path, *path.rglob("*")] if path.is_dir() else [path]
    for item in paths:
        item.chmod((0o777 if item.is_dir() else 0o666) & ~umask)


def recorded_data(board: Board, pair: tuple[str, str]) -> Path | None:
    """The data file a split's entries were scored on, if one still exists with its recorded sha256."""
    for entry in board.entries:
        result = entry.results.get(pair)
        if result is None:
            continue
        file = recorded_data_file(board.path, result)
        if file is not None and sha256_file(file) == (result.get("provenance") or {}).get("data_sha256"):
            return file
    return None
