"""Where a board's predictions and data files live: recorded by reference, found again later.

    ref = file_ref(board_dir, "runs/cm.jsonl")        # {"path": "../runs/cm.jsonl", "absolute": "/.../cm.jsonl"}
    resolve_ref(board_dir, ref)                        # the first of the two that exists, else None

A board never needs a copy of a predictions file (Talk2Car predictions are licensed data, and a
board often lives inside a git clone): an entry records the file's sha256 and where it came from,
and copies it into the entry folder only when asked (``copy_predictions=True``,
``leaderboard add --copy-predictions``). Paths are stored relative to the board folder, so a board
moved together with its data and runs still finds them, and also absolute, so a board moved alone
still finds files that stayed where they were. Whichever is found must still have the recorded
sha256 before it is used.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def file_ref(board_dir: str | Path, path: str | Path) -> dict[str, str]:
    """``path`` as stored on a board: relative to ``board_dir`` where one exists, and absolute."""
    absolute = Path(path).resolve()
    ref = {"absolute": str(absolute)}
    try:
        ref["path"] = Path(os.path.relpath(absolute, Path(board_dir).resolve())).as_posix()
    except ValueError:  # another drive (Windows): no relative path exists
        ref["path"] = str(absolute)
    return ref


def resolve_ref(board_dir: str | Path, ref: Mapping[str, Any] | str | None) -> Path | None:
    """The file a stored reference names: relative to the board first, then absolute; ``None`` if neither exists."""
    if ref is None:
        return None
    candidates = [ref] if isinstance(ref, str) else [ref.get("path"), ref.get("absolute")]
    for candidate in candidates:
        if not isinstance(candidate, str) or not candidate:
            continue
        path = Path(candidate)
        if not path.is_absolute():
            path = Path(board_dir) / path
        if path.is_file():
            return path
    return None


def described_ref(ref: Mapping[str, Any] | str | None) -> str:
    """A stored reference as text for a message (the relative path, else the absolute one)."""
    if isinstance(ref, str):
        return ref
    if not ref:
        return "(no path recorded)"
    return str(ref.get("path") or ref.get("absolute"))


def stored_report(report: dict[str, Any], board_dir: Path, data: Path) -> dict[str, Any]:
    """The report as stored: predictions by plain name, the data file relative to the board (and absolute)."""
    stored = json.loads(json.dumps(report))
    prov = stored.get("provenance") or {}
    if isinstance(prov.get("predictions_file"), str):
        prov["predictions_file"] = Path(prov["predictions_file"]).name
    if "provenance" in stored:
        ref = file_ref(board_dir, data)
        prov["data_file"], prov["data_file_absolute"] = ref["path"], ref["absolute"]
    return stored


def recorded_data_file(board_dir: Path, result: Mapping[str, Any]) -> Path | None:
    """The data file a stored result was scored on, if it still exists (relative to the board, else absolute)."""
    prov = result.get("provenance") or {}
    return resolve_ref(board_dir, {"path": prov.get("data_file"), "absolute": prov.get("data_file_absolute")})
