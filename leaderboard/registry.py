"""Adding, re-scoring and checking entries of a board.

    init_board("board", title="Talk2Car", rule="official")
    add("board", "runs/llm-rg.jsonl", ["prepared/talk2car/val.parquet", "prepared/talk2car/test.parquet"],
        name="LLM-RG", paper_url="https://...", models={"vlm": "..."})
    add_reported("board", "MAC", [ReportedResult("talk2car", "test", 50.51, "official: IoU > 0.5",
                                                 source="Talk2Car leaderboard")])
    rescore("board", data=["prepared/talk2car/val.parquet"])   # every entry, current scorer and taxonomy
    find_stale(load_board("board"))                            # {entry id: [reasons]}, [board-level lines]

Every change is computed in full before anything is written: a predictions file the scorer
refuses raises its :class:`InputError` and leaves the board as it was. An entry folder is built
under a temporary name and renamed into place; every JSON file is written atomically.
"""

from __future__ import annotations

import datetime as _dt
import json
import re
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from leaderboard.board import (
    BOARD_FILE,
    COMPARISONS_DIR,
    ENTRIES_DIR,
    ENTRY_FILE,
    RESULTS_DIR,
    RULES,
    Board,
    BoardConfig,
    Entry,
    ReportedResult,
    check_entry_id,
    check_name,
    dumps,
    load_board,
    make_readable,
    read_entry,
    results_file,
    slugify,
    write_config,
)
from leaderboard.escape import safe_url
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, write_json_atomic, write_text_atomic

_DATE_RE = re.compile(r"^\d{4}(-\d{2}(-\d{2})?)?$")
META_KEYS = ("authors", "team", "paper_url", "code_url", "date", "description")
Progress = Callable[[str], None]


@dataclass
class RescoreSummary:
    """What :func:`rescore` did."""

    scored: list[tuple[str, str, str]] = field(default_factory=list)  # (entry id, dataset, split)
    comparisons: list[tuple[str, str]] = field(default_factory=list)
    changed: list[str] = field(default_factory=list)  # "entry dataset split: acc 43.51 -> 43.60"


def init_board(
    board_dir: str | Path,
    title: str = "Leaderboard",
    description: str = "",
    rule: str = "paper",
    n_boot: int = 1000,
    seed: int = 0,
    split_order: Sequence[str] | None = None,
) -> Path:
    """Create ``board_dir/board.json`` (refuses a folder that already is a board)."""
    root = Path(board_dir)
    if (root / BOARD_FILE).exists():
        raise InputError(root / BOARD_FILE, "the board already exists")
    if rule not in RULES:
        raise InputError(None, f"unknown rule {rule!r} (expected official or paper)")
    if n_boot < 1:
        raise InputError(None, f"n_boot must be positive, got {n_boot}")
    if seed < 0:
        raise InputError(None, f"seed must be >= 0, got {seed}")
    config = BoardConfig(title=title, description=description, rule=rule, n_boot=n_boot, seed=seed)
    if split_order:
        config.split_order = list(split_order)
    root.mkdir(parents=True, exist_ok=True)
    path = write_config(root, config)
    make_readable(path)
    return path


def _open_or_new(board_dir: str | Path) -> Board:
    """The board at ``board_dir``, or a new empty one (default settings) that is written only with its first entry."""
    root = Path(board_dir)
    if (root / BOARD_FILE).exists():
        return load_board(root)
    if root.exists() and not root.is_dir():
        raise InputError(root, "is not a folder")
    if root.exists() and any(root.iterdir()):
        raise InputError(root, f"folder is not empty and has no {BOARD_FILE}: not a board")
    return Board(path=root, config=BoardConfig(), entries=[], comparisons={})


def _ensure_config(board: Board) -> None:
    if not (board.path / BOARD_FILE).exists():
        board.path.mkdir(parents=True, exist_ok=True)
        write_config(board.path, board.config)
        make_readable(board.path)


def _today() -> str:
    return _dt.date.today().isoformat()


def _clean_meta(values: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in META_KEYS:
        value = values.get(key)
        if value is None:
            continue
        if not isinstance(value, str):
            raise InputError(None, f"{key} must be text, got {type(value).__name__}")
        value = value.strip()
        if not value:
            continue
        if key.endswith("_url") and safe_url(value) is None:
            raise InputError(None, f"--{key.replace('_', '-')} {value!r} must be an absolute http(s) URL")
        if key == "date" and not _is_date(value):
            raise InputError(None, f"--date {value!r} must be a date: YYYY, YYYY-MM or YYYY-MM-DD")
        out[key] = value
    return out


def _is_date(value: str) -> bool:
    """YYYY, YYYY-MM or YYYY-MM-DD naming a real month and day (2026-02-30 is not one)."""
    import datetime

    if not _DATE_RE.match(value):
        return False
    parts = [int(p) for p in value.split("-")] + [1, 1]
    try:
        datetime.date(parts[0], parts[1], parts[2])
    except ValueError:
        return False
    return True


def _choose_id(board: Board, name: str, entry_id: str | None, replace: bool) -> str:
    if not isinstance(name, str) or not name.strip():
        raise InputError(None, "the entry needs a non-empty --name")
    chosen = check_entry_id(entry_id) if entry_id else slugify(name)
    existing = board.entry(chosen)
    if existing is not None and not replace:
        raise InputError(
            board.path / ENTRIES_DIR / chosen,
            f"an entry with id {chosen!r} exists ({existing.name!r}): pass --replace, or --id to add a new one",
        )
    return chosen


def _sidecar(predictions: Path) -> Path:
    from llmrg_data.fileio import sidecar_path

    return sidecar_path(predictions)


def _read_run_meta(predictions: Path) -> dict[str, Any]:
    sidecar = _sidecar(predictions)
    if not sidecar.is_file():
        return {}
    from llmrg_data.loaders.jsonfile import read_json

    payload = read_json(sidecar)
    if not isinstance(payload, dict):
        raise InputError(sidecar, f"run metadata must be an object, got {type(payload).__name__}")
    return payload


def _split_of(report: dict[str, Any], data: Path) -> tuple[str, str]:
    prov = report.get("provenance") or {}
    dataset, split = prov.get("dataset"), prov.get("split")
    if not isinstance(dataset, str) or not isinstance(split, str):
        raise InputError(data, "the scorer's report names no dataset and split for this data file")
    check_name(dataset, "dataset", data)
    check_name(split, "split", data)
    return dataset, split


def _publish_dir(staging: Path, final: Path) -> None:
    """Move a fully written ``staging`` folder to ``final``, replacing an old one only at the end."""
    old = None
    if final.exists():
        old = final.with_name(f".old-{final.name}-{staging.name}")
        final.rename(old)
    try:
        staging.rename(final)
    except BaseException:
        if old is not None:
            old.rename(final)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _write_entry(board: Board, entry_id: str, meta: dict[str, Any], files: Mapping[str, Path | str]) -> Entry:
    """Write an entry folder under a temporary name, check it reads back, rename it into place."""
    entries_dir = board.path / ENTRIES_DIR
    entries_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".new-{entry_id}-", dir=entries_dir))
    try:
        (staging / ENTRY_FILE).write_text(dumps(meta), encoding="utf-8")
        for relative, content in files.items():
            target = staging / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(content, Path):
                shutil.copyfile(content, target)
            else:
                target.write_text(content, encoding="utf-8")
        final = entries_dir / entry_id
        read_entry(staging, expected_id=entry_id)  # the staged folder must read back before it is published
        make_readable(staging)
        _publish_dir(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return read_entry(entries_dir / entry_id)


def _comparison_payload(
    dataset: str, split: str, board: Board, members: Mapping[str, Path], data: Path, result: dict[str, Any]
) -> dict[str, Any]:
    from leaderboard.scorer import current_versions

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


def _compare_split(
    board: Board, dataset: str, split: str, members: Mapping[str, Path], data: Path
) -> dict[str, Any] | None:
    """The stored comparison payload for a split (``None`` when fewer than two entries are re-scored)."""
    if len(members) < 2:
        return None
    from leaderboard.scorer import compare

    result = compare(members, data, board.config)
    return _comparison_payload(dataset, split, board, members, data, result)


def _split_members(board: Board, dataset: str, split: str, exclude: str | None = None) -> dict[str, Path]:
    members: dict[str, Path] = {}
    for entry in board.entries:
        if entry.is_reported or entry.id == exclude or (dataset, split) not in entry.results:
            continue
        path = entry.predictions_path
        if path is not None:
            members[entry.id] = path
    return members


def _write_comparison(board_dir: Path, dataset: str, split: str, payload: dict[str, Any] | None) -> None:
    path = board_dir / COMPARISONS_DIR / results_file(dataset, split)
    if payload is None:
        path.unlink(missing_ok=True)
    else:
        write_json_atomic(path, payload)
        make_readable(path)


def add(
    board_dir: str | Path,
    predictions: str | Path,
    data: Sequence[str | Path] | str | Path,
    name: str,
    *,
    entry_id: str | None = None,
    authors: str | None = None,
    team: str | None = None,
    paper_url: str | None = None,
    code_url: str | None = None,
    date: str | None = None,
    description: str | None = None,
    baseline: bool = False,
    models: Mapping[str, str] | None = None,
    replace: bool = False,
    progress: Progress | None = None,
) -> Entry:
    """Score ``predictions`` on each prepared split in ``data`` and record the entry (creating the board if needed).

    The predictions (and their ``.meta.json`` run metadata, when present) are copied into the
    entry with their sha256; the paired comparisons of every split touched are recomputed.
    """
    from leaderboard.scorer import score

    board = _open_or_new(board_dir)
    predictions = Path(predictions)
    if not predictions.is_file():
        raise InputError(predictions, "predictions file not found" if not predictions.exists() else "is not a file")
    data_paths = [Path(d) for d in ([data] if isinstance(data, (str, Path)) else data)]
    if not data_paths:
        raise InputError(None, "pass at least one --data file (a prepared split) to score the predictions on")
    chosen = _choose_id(board, name, entry_id, replace)
    run = _read_run_meta(predictions)
    described = _clean_meta(
        {
            "authors": authors,
            "team": team,
            "paper_url": paper_url,
            "code_url": code_url,
            "date": date or _run_date(run),
            "description": description,
        }
    )
    reports: dict[tuple[str, str], dict[str, Any]] = {}
    for data_path in data_paths:
        if not data_path.is_file():
            raise InputError(data_path, "data file not found")
        if progress:
            progress(f"scoring {predictions.name} on {data_path}")
        report = score(predictions, data_path, board.config)
        pair = _split_of(report, data_path)
        if pair in reports:
            raise InputError(data_path, f"two --data files hold {pair[0]} {pair[1]}")
        _check_same_data(board, pair, report, data_path, exclude=chosen)
        reports[pair] = report
    # Paired comparisons with the entries already on the board, before anything is written.
    suffix = predictions.suffix.lower() or ".json"
    file_name = f"predictions{suffix}"
    comparisons: dict[tuple[str, str], dict[str, Any] | None] = {}
    for (dataset, split), _report in reports.items():
        members = _split_members(board, dataset, split, exclude=chosen)
        members[chosen] = predictions
        if progress and len(members) > 1:
            progress(f"comparing {len(members)} entries on {dataset} {split}")
        data_path = data_paths[list(reports).index((dataset, split))]
        payload = _compare_split(board, dataset, split, members, data_path)
        comparisons[(dataset, split)] = payload
    meta: dict[str, Any] = {"id": chosen, "name": name.strip(), "kind": "rescored", **described}
    meta["baseline"] = bool(baseline)
    meta["models"] = dict(models) if models else dict(run.get("models") or {})
    if run.get("method_version"):
        meta["method_version"] = str(run["method_version"])
    if run.get("method"):
        meta["method"] = str(run["method"])
    meta["added"] = _today()
    meta["predictions"] = {"file": file_name, "sha256": sha256_file(predictions), "original_name": predictions.name}
    files: dict[str, Path | str] = {file_name: predictions}
    if _sidecar(predictions).is_file():
        files["predictions.meta.json"] = _sidecar(predictions)
        meta["predictions"]["run_metadata"] = "predictions.meta.json"
    for (dataset, split), report in reports.items():
        files[f"{RESULTS_DIR}/{results_file(dataset, split)}"] = dumps(_stored_report(report))
    old = board.entry(chosen)
    _ensure_config(board)
    entry = _write_entry(board, chosen, meta, files)
    for (dataset, split), payload in comparisons.items():
        _write_comparison(board.path, dataset, split, payload)
    if old is not None:  # splits the replaced entry had and the new one has not: recompare without it
        for pair in old.splits():
            if pair not in reports:
                _refresh_comparison(board.path, pair, data_hint=None)
    return entry


def _run_date(run: Mapping[str, Any]) -> str | None:
    value = run.get("date")
    return str(value)[:10] if isinstance(value, str) and value else None


def _stored_report(report: dict[str, Any]) -> dict[str, Any]:
    """The report as stored: the scorer's dict, with the absolute file names made plain names."""
    stored = json.loads(json.dumps(report))
    prov = stored.get("provenance") or {}
    if isinstance(prov.get("predictions_file"), str):
        prov["predictions_file"] = Path(prov["predictions_file"]).name
    return stored


def _check_same_data(board: Board, pair: tuple[str, str], report: dict[str, Any], data: Path, exclude: str) -> None:
    new_sha = (report.get("provenance") or {}).get("data_sha256")
    for entry in board.entries:
        if entry.is_reported or entry.id == exclude:
            continue
        result = entry.results.get(pair)
        if result is None:
            continue
        old_sha = (result.get("provenance") or {}).get("data_sha256")
        if old_sha and new_sha and old_sha != new_sha:
            raise InputError(
                data,
                f"differs from the {pair[0]} {pair[1]} data the board's entries were scored on (entry {entry.id}: "
                f"data sha256 {old_sha[:12]}…, this file {new_sha[:12]}…): run leaderboard rescore with this --data first",
            )


def _refresh_comparison(board_dir: Path, pair: tuple[str, str], data_hint: Path | None) -> None:
    board = load_board(board_dir)
    members = _split_members(board, *pair)
    if len(members) < 2:
        _write_comparison(board_dir, *pair, None)
        return
    data = data_hint or _recorded_data(board, pair)
    if data is None:
        return  # the comparison stays stale; build reports it
    _write_comparison(board_dir, *pair, _compare_split(board, *pair, members, data))


def _recorded_data(board: Board, pair: tuple[str, str]) -> Path | None:
    for entry in board.entries:
        result = entry.results.get(pair)
        if result is None:
            continue
        prov = result.get("provenance") or {}
        file = prov.get("data_file")
        if isinstance(file, str) and Path(file).is_file() and sha256_file(file) == prov.get("data_sha256"):
            return Path(file)
    return None


def add_reported(
    board_dir: str | Path,
    name: str,
    results: Sequence[ReportedResult],
    *,
    entry_id: str | None = None,
    authors: str | None = None,
    team: str | None = None,
    paper_url: str | None = None,
    code_url: str | None = None,
    date: str | None = None,
    description: str | None = None,
    baseline: bool = False,
    models: Mapping[str, str] | None = None,
    replace: bool = False,
) -> Entry:
    """Record published numbers (no predictions): shown apart, never with a CI or a significance test."""
    board = _open_or_new(board_dir)
    chosen = _choose_id(board, name, entry_id, replace)
    if not results:
        raise InputError(None, "a reported entry needs at least one --result SPLIT=VALUE")
    meta: dict[str, Any] = {"id": chosen, "name": name.strip(), "kind": "reported"}
    meta.update(
        _clean_meta(
            {
                "authors": authors,
                "team": team,
                "paper_url": paper_url,
                "code_url": code_url,
                "date": date,
                "description": description,
            }
        )
    )
    meta["baseline"] = bool(baseline)
    meta["models"] = dict(models or {})
    meta["added"] = _today()
    meta["reported"] = [r.to_dict() for r in results]
    _ensure_config(board)
    return _write_entry(board, chosen, meta, {})


def reported_rule(rule: str, metric: str = "acc@0.5") -> str:
    """The rule text stored for a reported number: ``official``/``paper`` expand to the scorer's wording."""
    text = rule.strip()
    if text not in RULES:
        if not text:
            raise InputError(None, "--rule must say how a hit was counted (official, paper, or your own words)")
        return text
    from evaluators.params import rule_text

    if metric.startswith("acc@") and metric[4:].replace(".", "", 1).isdigit():
        return rule_text(text, float(metric[4:]))
    if metric == "acc@[0.5:0.95]":
        return rule_text(text) + ", t = 0.5:0.05:0.95"
    return f"{text} rule (no IoU threshold for {metric})"


def parse_reported(
    dataset: str,
    items: Sequence[str],
    rule: str,
    metric: str = "acc@0.5",
    source: str = "",
    note: str = "",
) -> list[ReportedResult]:
    """``["val=63.12", "test=63.78"]`` -> reported results (values in percent, as published)."""
    from leaderboard.board import REPORTED_METRICS

    check_name(dataset, "dataset")
    if metric not in REPORTED_METRICS:
        raise InputError(None, f"--metric {metric!r} must be one of {', '.join(REPORTED_METRICS)}")
    rule_text = reported_rule(rule, metric)
    out: list[ReportedResult] = []
    seen: set[str] = set()
    for item in items:
        split, sep, raw = item.partition("=")
        split = split.strip()
        if not sep or not split:
            raise InputError(None, f"--result {item!r} must be SPLIT=PERCENT, e.g. test=63.1")
        check_name(split, "split")
        try:
            value = float(raw.strip().rstrip("%"))
        except ValueError:
            raise InputError(None, f"--result {item!r}: {raw.strip()!r} is not a number") from None
        if not 0 <= value <= 100 or value != value:
            raise InputError(None, f"--result {item!r}: {value:g} is not a percentage in [0, 100]")
        if split in seen:
            raise InputError(None, f"--result gives {split} twice")
        seen.add(split)
        out.append(ReportedResult(dataset, split, value, rule_text, metric, source.strip(), note.strip()))
    if not out:
        raise InputError(None, "pass at least one --result SPLIT=PERCENT")
    return out


def remove(board_dir: str | Path, entry_id: str) -> None:
    """Delete an entry and recompute the comparisons of its splits (where the data is still at hand)."""
    board = load_board(board_dir)
    entry = board.entry(entry_id)
    if entry is None:
        raise InputError(Path(board_dir) / ENTRIES_DIR, f"no entry with id {entry_id!r}")
    data = {pair: _recorded_data(board, pair) for pair in entry.splits()}
    shutil.rmtree(entry.path)
    if not entry.is_reported:
        for pair in entry.splits():
            _refresh_comparison(board.path, pair, data[pair])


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
    from leaderboard.scorer import score

    board = load_board(board_dir)
    given = data_by_split(data or [])
    pairs = sorted({pair for entry in board.entries if not entry.is_reported for pair in entry.results})
    resolved: dict[tuple[str, str], Path] = {}
    for pair in pairs:
        path = given.get(pair) or _recorded_data(board, pair)
        if path is None:
            raise InputError(
                board.path, f"no data for {pair[0]} {pair[1]}: pass --data with the prepared {pair[1]}.parquet"
            )
        resolved[pair] = path
    summary = RescoreSummary()
    new_results: dict[str, dict[tuple[str, str], dict[str, Any]]] = {}
    for entry in board.entries:
        if entry.is_reported:
            continue
        predictions = entry.predictions_path
        assert predictions is not None  # checked by read_entry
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
        members = _split_members(board, *pair)
        if progress and len(members) > 1:
            progress(f"comparing {len(members)} entries on {pair[0]} {pair[1]}")
        comparisons[pair] = _compare_split(board, *pair, members, resolved[pair])
        if comparisons[pair] is not None:
            summary.comparisons.append(pair)
    for entry_id, results in new_results.items():
        for pair, report in results.items():
            path = board.path / ENTRIES_DIR / entry_id / RESULTS_DIR / results_file(*pair)
            write_text_atomic(path, dumps(_stored_report(report)))
            make_readable(path)
    for pair, payload in comparisons.items():
        _write_comparison(board.path, *pair, payload)
    return summary


def _pct(value: Any) -> str:
    return "?" if not isinstance(value, (int, float)) else f"{100 * value:.2f}"


def find_stale(board: Board, check_data_files: bool = True) -> tuple[dict[str, list[str]], list[str]]:
    """Why stored results are out of date: ``({entry id: [reasons]}, [every line, for the build summary])``.

    A result is stale when its scorer or taxonomy version differs from the installed scorer's, when
    its predictions sha256 no longer matches the copied file, when entries of one split were scored
    on different data, or (``check_data_files``) when the recorded data file now has another sha256.
    A split's comparison is stale when it is missing or covers other entries or file versions.
    """
    from leaderboard.scorer import current_versions

    versions = current_versions()
    by_entry: dict[str, list[str]] = {}
    lines: list[str] = []

    def flag(entry_id: str | None, reason: str) -> None:
        if entry_id is not None:
            by_entry.setdefault(entry_id, []).append(reason)
        lines.append(f"{entry_id}: {reason}" if entry_id else reason)

    data_sha: dict[tuple[str, str], dict[str, list[str]]] = {}
    hashed: dict[str, str] = {}
    for entry in board.entries:
        if entry.is_reported:
            continue
        path = entry.predictions_path
        actual = sha256_file(path) if path is not None else None
        if actual != entry.predictions_sha256:
            flag(entry.id, "predictions file changed since it was added (sha256 differs from entry.json)")
        for pair, result in entry.results.items():
            prov = result.get("provenance") or {}
            where = f"{pair[0]} {pair[1]}"
            scorer = str(prov.get("scorer_version"))
            if scorer != versions["scorer_version"]:
                flag(entry.id, f"{where} scored by scorer {scorer}, installed {versions['scorer_version']}")
            taxonomy = str(result.get("taxonomy_version"))
            if taxonomy != versions["taxonomy_version"]:
                flag(entry.id, f"{where} tagged with taxonomy {taxonomy}, installed {versions['taxonomy_version']}")
            if prov.get("predictions_sha256") and prov.get("predictions_sha256") != entry.predictions_sha256:
                flag(entry.id, f"{where} result was computed from other predictions")
            sha = str(prov.get("data_sha256"))
            data_sha.setdefault(pair, {}).setdefault(sha, []).append(entry.id)
            file = prov.get("data_file")
            if check_data_files and isinstance(file, str) and Path(file).is_file():
                current = hashed.get(file) or sha256_file(file)
                hashed[file] = current
                if current != sha:
                    flag(entry.id, f"{where} data file {file} changed since scoring (sha256 differs)")
    for pair, groups in sorted(data_sha.items()):
        if len(groups) > 1:
            detail = "; ".join(f"{sha[:12]}…: {', '.join(ids)}" for sha, ids in groups.items())
            flag(None, f"{pair[0]} {pair[1]}: entries were scored on different data ({detail})")
        members = {e.id: e.predictions_sha256 for e in board.entries if not e.is_reported and pair in e.results}
        stored = board.comparisons.get(pair)
        if len(members) < 2:
            continue
        if stored is None:
            flag(None, f"{pair[0]} {pair[1]}: no paired comparison stored (ranks fall back to accuracy order)")
        elif stored.get("entries") != dict(sorted(members.items())):
            flag(None, f"{pair[0]} {pair[1]}: the stored paired comparison covers other entries or predictions")
        elif str(stored.get("scorer_version")) != versions["scorer_version"]:
            flag(None, f"{pair[0]} {pair[1]}: paired comparison from scorer {stored.get('scorer_version')}")
    return by_entry, lines
