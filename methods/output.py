"""The resumable predictions file and its run metadata: one reader of each.

    log = PredictionLog("runs/llm-rg.jsonl")
    existing = log.read_existing() # rows already written (a truncated last line is cut off first)
    log.open()
    log.append([prediction.to_dict(), ...])    # one write + flush + fsync per batch
    log.close()
    rows = PredictionLog(path).read_existing(repair=False)   # reads only: a partial last line is left out
    meta = read_run_meta(path, "pass overwrite=True to start over")   # OUT.meta.json as a dict

A run killed at any moment (kill -9) leaves complete lines plus at most one partial last line;
:meth:`PredictionLog.read_existing` truncates the partial line, so no completed row is lost and none is
written twice (with ``repair=False`` it leaves the file alone and counts the line in ``partial_bytes``).
A malformed line anywhere else, or a repeated ``sample_id``, is an InputError: that file was not
written by this toolkit, or was edited. :func:`read_run_meta` reads the sidecar through
:func:`llmrg_data.fileio.read_sidecar` (the scorer's and the leaderboard's reader too): a missing,
unreadable or invalid one, or one that is not a JSON object, is an InputError that ends in what the
caller advises doing about it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

from llmrg_data.errors import InputError
from llmrg_data.fileio import read_sidecar, sidecar_path


def read_run_meta(predictions: str | Path, advice: str) -> dict[str, Any]:
    """The run metadata beside ``predictions`` (:func:`llmrg_data.fileio.sidecar_path`), as a dict.

    A missing sidecar is an InputError naming the predictions file; an unreadable one, one that is not
    valid JSON or not a JSON object, an InputError naming the sidecar. Each message ends in ``advice``
    (what the caller's user can do about it, e.g. ``"pass overwrite=True to start over"``).
    """
    path = Path(predictions)
    meta = read_sidecar(path, advice)
    if meta is None:
        raise InputError(path, f"has no run metadata {sidecar_path(path).name} beside it: {advice}")
    return meta


class PredictionLog:
    """An append-only JSONL predictions file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.partial_bytes = 0  # the partial last line found by the last read_existing (0: none)
        self.repaired_bytes = 0  # the bytes it cut off (repair=True)
        self._handle: BinaryIO | None = None

    def read_existing(self, *, repair: bool = True) -> list[dict[str, Any]]:
        """The complete rows on disk; a repeated ``sample_id`` or a malformed line is an InputError.

        A partial last line (the bytes after the last newline) is left out and its size kept in
        ``partial_bytes``; with ``repair`` (resuming) it is also cut off the file (``repaired_bytes``),
        without it the file is only read (a report of a run in progress, a merge).
        """
        self.partial_bytes = self.repaired_bytes = 0
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        self.partial_bytes = len(data) - end
        if self.partial_bytes and repair:
            self.repaired_bytes = self.partial_bytes
            with open(self.path, "r+b") as handle:
                handle.truncate(end)
                handle.flush()
                os.fsync(handle.fileno())
        data = data[:end]
        rows: list[dict[str, Any]] = []
        seen: set[str] = set()
        for number, line in enumerate(data.split(b"\n")[:-1], start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError:
                raise InputError(
                    self.path,
                    "not valid JSON: the file was not written by llmrg-data run or was edited",
                    f"line {number}",
                ) from None
            if not isinstance(record, dict) or not isinstance(record.get("sample_id"), str):
                raise InputError(self.path, "expected an object with a string sample_id", f"line {number}")
            if record["sample_id"] in seen:
                raise InputError(self.path, f"sample_id {record['sample_id']!r} appears twice", f"line {number}")
            seen.add(record["sample_id"])
            rows.append(record)
        return rows

    def open(self) -> None:
        """Open for appending (creating the file); call :meth:`read_existing` first to repair it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._handle = open(self.path, "ab")

    def append(self, records: Iterable[Mapping[str, Any]]) -> None:
        """Write the records as one block, then flush and fsync."""
        if self._handle is None:
            raise RuntimeError("PredictionLog.append before open")
        block = "".join(json.dumps(dict(r), ensure_ascii=False, allow_nan=False) + "\n" for r in records)
        if not block:
            return
        self._handle.write(block.encode("utf-8"))
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        """Close the file."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def _run_identity(meta: Mapping[str, Any], key: str) -> Any:
    """What must agree between merged runs; operational config keys (cache dir, batch size) may differ."""
    from methods.config import comparable

    return comparable(meta.get("config") or {}) if key == "config" else meta.get(key)


def merge_predictions(parts: Iterable[str | Path], out: str | Path) -> Path:
    """Merge the predictions of several runs (one per split) into one submission file.

    Rows are concatenated in order (a repeated ``sample_id`` is an error); each part must be a
    complete run with its sidecar. The merged sidecar keeps the first run's method, models,
    config and prompt hashes (all parts must agree on them) and lists every part with its sha256,
    data sha256 and summary under ``parts``. Both files are written atomically.
    """
    from llmrg_data.fileio import atomic_path, sha256_file, write_json_atomic

    paths = [Path(part) for part in parts]
    if not paths:
        raise InputError(None, "nothing to merge: give at least one predictions file")
    rows: list[dict[str, Any]] = []
    seen: dict[str, Path] = {}
    metas: list[dict[str, Any]] = []
    for path in paths:
        if not path.is_file():
            raise InputError(path, "predictions file not found")
        if sum(p.resolve() == path.resolve() for p in paths) > 1:
            raise InputError(path, "is given twice")
        meta = read_run_meta(path, "merge only files written by llmrg-data run")
        if meta.get("status") != "complete":
            raise InputError(path, "the run is incomplete: finish it (rerun the same command) before merging")
        for key in ("method", "config", "prompt_hashes", "models"):
            if metas and _run_identity(meta, key) != _run_identity(metas[0], key):
                raise InputError(path, f"its run differs from {paths[0].name} in {key!r}: these are different runs")
        metas.append(meta)
        log = PredictionLog(path)
        part_rows = log.read_existing(repair=False)  # a merge only reads its parts
        if log.partial_bytes:
            raise InputError(
                path,
                f"ends in a partial last line ({log.partial_bytes} bytes), which a complete run never leaves: "
                "the file was edited or is being written",
            )
        for row in part_rows:
            if row["sample_id"] in seen:
                raise InputError(path, f"sample_id {row['sample_id']!r} is also in {seen[row['sample_id']]}")
            seen[row["sample_id"]] = path
            rows.append(row)
    out = Path(out)
    with atomic_path(out) as tmp:
        tmp.write_text("".join(json.dumps(row, ensure_ascii=False) + "\n" for row in rows), encoding="utf-8")
    merged = {key: value for key, value in metas[0].items() if key not in ("summary", "data_sha256", "data_file")}
    merged["data_sha256"] = [meta.get("data_sha256") for meta in metas]
    merged["parts"] = [
        {
            "file": path.name,
            "sha256": sha256_file(path),
            "data_sha256": meta.get("data_sha256"),
            "summary": meta.get("summary"),
        }
        for path, meta in zip(paths, metas)
    ]
    write_json_atomic(sidecar_path(out), merged)
    return out
