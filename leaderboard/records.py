"""The records of a board and the names of its files: what :mod:`leaderboard.board` reads and writes.

    config = BoardConfig(title="Talk2Car", rule="official")   # board.json
    entry.name, entry.kind, entry.results, entry.reported      # an Entry: one folder under entries/
    board.entry("llm-rg"), board.splits()                      # a Board: the folder, loaded
    results_file("talk2car", "test")                           # "talk2car.test.json"

A leaf of the package: it imports only :mod:`leaderboard.sources` (where recorded files are) and
``llmrg_data``, so every module that reads or writes a board can share these without a circle.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from leaderboard.sources import described_ref, resolve_ref
from llmrg_data.errors import InputError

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
        info = self.meta.get("predictions")
        if not info:
            return None
        if info.get("file"):
            return self.path / info["file"]
        return resolve_ref(self.board_path, info.get("source"))

    @property
    def predictions_source(self) -> str:
        """Where the predictions are (the copy's name, or the recorded source path), for messages."""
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


def results_file(dataset: str, split: str) -> str:
    """The file name of a split's results and comparison: ``<dataset>.<split>.json``."""
    return f"{dataset}.{split}.json"
