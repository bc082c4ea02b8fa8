"""Reading and checking one entry folder: ``entry.json`` (metadata, predictions reference or published
numbers) and its ``results/*.json``.

    entry = read_entry(Path("board/entries/llm-rg"))   # an Entry; InputError names the file and key at fault
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from leaderboard.records import (
    ENTRY_FILE,
    KINDS,
    REPORTED_METRICS,
    RESULTS_DIR,
    Entry,
    ReportedResult,
    check_entry_id,
    check_name,
    results_file,
)
from llmrg_data.errors import InputError
from llmrg_data.loaders.jsonfile import read_json


def _require(mapping: dict[str, Any], key: str, kind: type | tuple[type, ...], path: Path, record: str) -> Any:
    if key not in mapping:
        raise InputError(path, f"missing key {key!r}", record)
    value = mapping[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        expected = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise InputError(path, f"{key!r} must be {expected}, got {type(value).__name__}", record)
    return value


def _read_reported(path: Path, items: Any) -> list[ReportedResult]:
    if not isinstance(items, list) or not items:
        raise InputError(path, "a reported entry needs a non-empty 'reported' list", "reported")
    out: list[ReportedResult] = []
    seen: set[tuple[str, str, str]] = set()
    for index, item in enumerate(items):
        record = f"reported[{index}]"
        if not isinstance(item, dict):
            raise InputError(path, "must be an object", record)
        dataset = check_name(_require(item, "dataset", str, path, record), "dataset", path)
        split = check_name(_require(item, "split", str, path, record), "split", path)
        metric = item.get("metric", "acc@0.5")
        if metric not in REPORTED_METRICS:
            raise InputError(path, f"metric {metric!r} must be one of {', '.join(REPORTED_METRICS)}", record)
        value = _require(item, "value", (int, float), path, record)
        if not 0 <= value <= 100:
            raise InputError(path, f"value {value!r} must be a percentage in [0, 100]", record)
        rule = _require(item, "rule", str, path, record).strip()
        if not rule:
            raise InputError(path, "rule must say how a hit was counted (e.g. 'official: IoU > 0.5')", record)
        key = (dataset, split, metric)
        if key in seen:
            raise InputError(path, f"two values for {dataset} {split} {metric}", record)
        seen.add(key)
        source = item.get("source", "")
        note = item.get("note", "")
        if not isinstance(source, str) or not isinstance(note, str):
            raise InputError(path, "source and note must be strings", record)
        out.append(ReportedResult(dataset, split, float(value), rule, metric, source, note))
    return out


def read_entry(entry_dir: Path, expected_id: str | None = None) -> Entry:
    """Read and check one entry folder (``entry.json`` and its results); its id must be the folder name."""
    path = entry_dir / ENTRY_FILE
    meta = read_json(path)
    if not isinstance(meta, dict):
        raise InputError(path, f"expected an object, got {type(meta).__name__}")
    entry_id = check_entry_id(_require(meta, "id", str, path, "id"), path)
    expected = expected_id or entry_dir.name
    if entry_id != expected:
        raise InputError(path, f"id {entry_id!r} differs from the folder name {expected!r}", "id")
    name = _require(meta, "name", str, path, "name")
    if not name.strip():
        raise InputError(path, "name is empty", "name")
    kind = _require(meta, "kind", str, path, "kind")
    if kind not in KINDS:
        raise InputError(path, f"kind {kind!r} must be 'rescored' or 'reported'", "kind")
    for key in ("authors", "team", "paper_url", "code_url", "date", "description", "added"):
        if meta.get(key) is not None and not isinstance(meta[key], str):
            raise InputError(path, f"{key} must be a string", key)
    if not isinstance(meta.get("baseline", False), bool):
        raise InputError(path, "baseline must be true or false", "baseline")
    models = meta.get("models", {})
    if not isinstance(models, dict) or not all(isinstance(v, str) for v in models.values()):
        raise InputError(path, "models must map a role to a model name", "models")
    entry = Entry(id=entry_id, name=name, kind=kind, path=entry_dir, meta=meta)
    if kind == "reported":
        if "predictions" in meta:
            raise InputError(path, "a reported entry has no predictions (make it kind 'rescored')", "predictions")
        entry.reported = _read_reported(path, meta.get("reported"))
        return entry
    info = _require(meta, "predictions", dict, path, "predictions")
    sha = _require(info, "sha256", str, path, "predictions.sha256")
    if not re.fullmatch(r"[0-9a-f]{64}", sha):
        raise InputError(path, "predictions.sha256 must be 64 hex digits", "predictions.sha256")
    if info.get("file") is not None:  # a copy inside the entry folder
        file_name = _require(info, "file", str, path, "predictions.file")
        if "/" in file_name or "\\" in file_name or file_name.startswith("."):
            raise InputError(path, f"predictions.file {file_name!r} must be a file name inside the entry folder")
        if not (entry_dir / file_name).is_file():
            raise InputError(entry_dir / file_name, "predictions file of the entry is missing")
    else:  # recorded by reference: the file may have moved since (find_stale and rescore say so)
        source = _require(info, "source", dict, path, "predictions.source")
        if not any(isinstance(source.get(k), str) and source[k] for k in ("path", "absolute")):
            raise InputError(path, "predictions.source needs a path or an absolute path", "predictions.source")
    results_dir = entry_dir / RESULTS_DIR
    for result_path in sorted(results_dir.glob("*.json")) if results_dir.is_dir() else []:
        result = read_json(result_path)
        if not isinstance(result, dict):
            raise InputError(result_path, "expected the scorer's JSON report (an object)")
        prov = result.get("provenance")
        if (
            not isinstance(prov, dict)
            or not isinstance(prov.get("dataset"), str)
            or not isinstance(prov.get("split"), str)
        ):
            raise InputError(result_path, "report has no provenance with dataset and split", "provenance")
        pair = (prov["dataset"], prov["split"])
        if result_path.name != results_file(*pair):
            raise InputError(result_path, f"holds {pair[0]} {pair[1]}, expected file {results_file(*pair)}")
        for key in ("n", "acc@0.5"):
            if not isinstance(result.get(key), (int, float)):
                raise InputError(result_path, f"report has no numeric {key!r}", key)
        entry.results[pair] = result
    if not entry.results:
        raise InputError(entry_dir, "re-scored entry has no results/*.json (run leaderboard rescore)")
    return entry
