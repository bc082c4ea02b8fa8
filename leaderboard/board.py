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

Entries of kind ``reported`` hold published numbers in ``entry.json`` (``reported``: a list of
``{dataset, split, metric, value, rule, source}``, ``value`` in percent as published) and have no
predictions, results or comparisons: they never get confidence intervals or significance.
"""

from __future__ import annotations

import json
import os
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from llmrg_data.fileio import write_json_atomic
from llmrg_data.loaders.jsonfile import read_json

BOARD_FORMAT = "llmrg-leaderboard/1"
BOARD_FILE = "board.json"
ENTRIES_DIR = "entries"
COMPARISONS_DIR = "comparisons"
ENTRY_FILE = "entry.json"
RESULTS_DIR = "results"
KINDS = ("rescored", "reported")
RULES = ("official", "paper")  # the wording of each is evaluators.params.rule_text
REPORTED_METRICS = ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
DEFAULT_SPLIT_ORDER = ("train", "val", "test")
_ID_RE = re.compile(r"^[a-z0-9][a-z0-9-]{0,79}$")
_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,79}$")


@dataclass
class BoardConfig:
    """``board.json``: how the board scores, compares and orders its entries."""

    title: str = "Leaderboard"
    description: str = ""
    rule: str = "paper"
    n_boot: int = 1000
    seed: int = 0
    split_order: list[str] = field(default_factory=lambda: list(DEFAULT_SPLIT_ORDER))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form written to ``board.json``."""
        return {
            "format": BOARD_FORMAT,
            "title": self.title,
            "description": self.description,
            "rule": self.rule,
            "n_boot": self.n_boot,
            "seed": self.seed,
            "split_order": list(self.split_order),
        }


@dataclass
class ReportedResult:
    """A published number: ``value`` is in percent, as the paper or leaderboard printed it."""

    dataset: str
    split: str
    value: float
    rule: str
    metric: str = "acc@0.5"
    source: str = ""
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The JSON form stored in ``entry.json``."""
        out: dict[str, Any] = {
            "dataset": self.dataset,
            "split": self.split,
            "metric": self.metric,
            "value": self.value,
            "rule": self.rule,
            "source": self.source,
        }
        if self.note:
            out["note"] = self.note
        return out


@dataclass
class Entry:
    """One submission: its metadata and, for re-scored entries, the scorer's results per split."""

    id: str
    name: str
    kind: str
    path: Path
    meta: dict[str, Any]
    results: dict[tuple[str, str], dict[str, Any]] = field(default_factory=dict)
    reported: list[ReportedResult] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # what add() found worth a look (not stored)
    replaced: str | None = None  # what add(replace=True) replaced, in words (not stored)

    @property
    def is_reported(self) -> bool:
        """True for published numbers without predictions."""
        return self.kind == "reported"

    def __repr__(self) -> str:
        """One line: id, name, kind and the Acc@0.5 of each split."""
        if self.is_reported:
            values = ", ".join(f"{r.dataset} {r.split} {r.value:g}" for r in self.reported)
        else:
            values = ", ".join(
                f"{dataset} {split} {100 * float(result['acc@0.5']):.2f}"
                for (dataset, split), result in self.results.items()
            )
        return f"Entry(id={self.id!r}, name={self.name!r}, kind={self.kind!r}, acc@0.5: {values or 'none'})"

    @property
    def board_path(self) -> Path:
        """The board folder this entry belongs to (``BOARD/entries/<id>``)."""
        return self.path.parent.parent

    @property
    def predictions_path(self) -> Path | None:
        """The predictions file: the entry's copy, else the recorded source if it still exists (else ``None``)."""
        from leaderboard.sources import resolve_ref

        info = self.meta.get("predictions")
        if not info:
            return None
        if info.get("file"):
            return self.path / info["file"]
        return resolve_ref(self.board_path, info.get("source"))

    @property
    def predictions_source(self) -> str:
        """Where the predictions are (the copy's name, or the recorded source path), for messages."""
        from leaderboard.sources import described_ref

        info = self.meta.get("predictions") or {}
        return str(info["file"]) if info.get("file") else described_ref(info.get("source"))

    @property
    def predictions_sha256(self) -> str | None:
        """The sha256 recorded when the predictions were copied."""
        info = self.meta.get("predictions")
        return None if not info else info["sha256"]

    def splits(self) -> list[tuple[str, str]]:
        """The (dataset, split) pairs this entry has numbers for."""
        if self.is_reported:
            return list(dict.fromkeys((r.dataset, r.split) for r in self.reported))
        return list(self.results)

    def reported_for(self, dataset: str, split: str, metric: str = "acc@0.5") -> ReportedResult | None:
        """The reported number for this split and metric, if any."""
        for result in self.reported:
            if (result.dataset, result.split, result.metric) == (dataset, split, metric):
                return result
        return None


@dataclass
class Board:
    """A loaded board: its folder, its configuration, its entries and stored comparisons."""

    path: Path
    config: BoardConfig
    entries: list[Entry]
    comparisons: dict[tuple[str, str], dict[str, Any]]

    def entry(self, entry_id: str) -> Entry | None:
        """The entry with this id, or ``None``."""
        return next((e for e in self.entries if e.id == entry_id), None)

    def splits(self) -> list[tuple[str, str]]:
        """Every (dataset, split) with at least one entry, datasets alphabetical, splits in board order."""
        found = {pair for entry in self.entries for pair in entry.splits()}
        order = {name: index for index, name in enumerate(self.config.split_order)}
        return sorted(found, key=lambda pair: (pair[0], order.get(pair[1], len(order)), pair[1]))

    def datasets(self) -> list[str]:
        """The datasets of the board, alphabetical."""
        return list(dict.fromkeys(dataset for dataset, _ in self.splits()))


def slugify(name: str) -> str:
    """An entry id from a method name: lowercase ASCII letters, digits and hyphens (at most 60 chars)."""
    text = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode().lower()
    slug = re.sub(r"[^a-z0-9]+", "-", text).strip("-")[:60].strip("-")
    return slug or "entry"


def check_entry_id(entry_id: str, where: str | Path | None = None) -> str:
    """``entry_id`` if it is a valid id (lowercase letters, digits, hyphens), else :class:`InputError`."""
    if not isinstance(entry_id, str) or not _ID_RE.match(entry_id):
        raise InputError(
            where, f"entry id {entry_id!r} must be 1-80 lowercase letters, digits or hyphens, starting with one"
        )
    return entry_id


def check_name(value: str, what: str, where: str | Path | None = None) -> str:
    """A dataset or split name usable in a file name (lowercase letters, digits, ``_ . -``)."""
    if not isinstance(value, str) or not _NAME_RE.match(value):
        raise InputError(where, f"{what} {value!r} must be lowercase letters, digits, '_', '.' or '-'")
    return value


def rule_text(rule: str, threshold: float = 0.5) -> str:
    """The scorer's rule string for ``rule`` ("official"/"paper") at ``threshold``, e.g. ``official: IoU > 0.5``."""
    from evaluators.params import rule_text as scorer_rule_text

    if rule not in RULES:
        raise InputError(None, f"unknown rule {rule!r} (expected official or paper)")
    return scorer_rule_text(rule, threshold)


def results_file(dataset: str, split: str) -> str:
    """The file name of a split's results and comparison: ``<dataset>.<split>.json``."""
    return f"{dataset}.{split}.json"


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
    from leaderboard.entry_file import read_entry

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
