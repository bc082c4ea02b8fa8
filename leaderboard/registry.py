"""Adding and removing entries of a board (re-scoring: :mod:`leaderboard.rescore`; published numbers:
:mod:`leaderboard.reported`; staleness: :mod:`leaderboard.stale`).

    init_board("board", title="Talk2Car", rule="official", exists_ok=True)
    add("board", "runs/llm-rg.jsonl", ["prepared/talk2car/val.parquet", "prepared/talk2car/test.parquet"],
        name="LLM-RG", paper_url="https://...", models={"vlm": "..."}, replace=True)
    remove("board", "llm-rg")

Every change is computed in full before anything is written: a predictions file the scorer
refuses raises its :class:`InputError` and leaves the board as it was. An entry folder is built
under a temporary name and renamed into place; every JSON file is written atomically.
"""

from __future__ import annotations

import datetime as _dt
import re
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from leaderboard.board import dumps, load_board, make_readable, recorded_data, slugify, write_config
from leaderboard.comparisons import compare_split, refresh_comparison, split_members, write_comparison
from leaderboard.entry_file import read_entry
from leaderboard.escape import latex_problem, safe_url
from leaderboard.records import (
    BOARD_FILE,
    ENTRIES_DIR,
    ENTRY_FILE,
    RESULTS_DIR,
    RULES,
    Board,
    BoardConfig,
    Entry,
    check_entry_id,
    check_name,
    results_file,
)
from leaderboard.sources import file_ref, stored_report
from llmrg_data.errors import InputError
from llmrg_data.fileio import read_sidecar, sha256_file, sidecar_path

_DATE_RE = re.compile(r"^\d{4}(-\d{2}(-\d{2})?)?$")
META_KEYS = ("authors", "team", "paper_url", "code_url", "date", "description")
Progress = Callable[[str], None]


def init_board(
    board_dir: str | Path,
    title: str = "Leaderboard",
    description: str = "",
    rule: str = "paper",
    n_boot: int = 1000,
    seed: int = 0,
    split_order: Sequence[str] | None = None,
    exists_ok: bool = False,
) -> Path:
    """Create ``board_dir/board.json``; an existing board is refused, or with ``exists_ok`` kept as it is
    (when its rule is the one asked for: a board scored under another rule is never silently reused)."""
    root = Path(board_dir)
    if (root / BOARD_FILE).exists():
        if not exists_ok:
            raise InputError(root / BOARD_FILE, "the board already exists: pass exists_ok=True to keep it")
        held = load_board(root).config.rule
        if held != rule:
            raise InputError(root / BOARD_FILE, f"the board exists with rule {held!r}, not {rule!r}")
        return root / BOARD_FILE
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
            raise InputError(None, f"{key}= {value!r} must be an absolute http(s) URL")
        if key == "date" and not _is_date(value):
            raise InputError(None, f"date= {value!r} must be a date: YYYY, YYYY-MM or YYYY-MM-DD")
        out[key] = value
    return out


def _entry_head(
    entry_id: str, name: str, kind: str, described: Mapping[str, Any], baseline: bool, models: Mapping[str, str]
) -> dict[str, Any]:
    """The fields every new entry's metadata starts with: id, name, kind, its description, baseline, models."""
    return {
        "id": entry_id,
        "name": name.strip(),
        "kind": kind,
        **described,
        "baseline": bool(baseline),
        "models": dict(models),
    }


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
        raise InputError(None, "the entry needs a non-empty name=")
    problem = latex_problem(name)
    if problem is not None:  # the LaTeX tables could not print it: refused now, not at build
        raise InputError(None, f"the name {name!r} cannot be printed in the LaTeX tables: {problem}")
    chosen = check_entry_id(entry_id) if entry_id else slugify(name)
    existing = board.entry(chosen)
    if existing is not None and not replace:
        raise InputError(
            board.path / ENTRIES_DIR / chosen,
            f"an entry with id {chosen!r} exists ({existing.name!r}): pass replace=True, or entry_id= to add a new one",
        )
    return chosen


def _split_of(report: dict[str, Any], data: Path) -> tuple[str, str]:
    prov = report.get("provenance") or {}
    dataset, split = prov.get("dataset"), prov.get("split")
    if not isinstance(dataset, str) or not isinstance(split, str):
        raise InputError(data, "the scorer's report names no dataset and split for this data file")
    check_name(dataset, "dataset", data)
    check_name(split, "split", data)
    return dataset, split


def publish_dir(staging: Path, final: Path) -> None:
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
        publish_dir(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return read_entry(entries_dir / entry_id)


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
    copy_predictions: bool = False,
) -> Entry:
    """Score ``predictions`` on each prepared split in ``data`` and record the entry (creating the board if needed).

    The entry keeps the predictions' sha256 and where they are (relative to the board and
    absolute, :mod:`leaderboard.sources`); with ``copy_predictions`` the file (and its
    ``.meta.json`` run metadata) is copied into the entry. The paired comparisons of every split
    touched are recomputed. ``replace=True`` replaces an entry with the same id. The returned
    entry's ``warnings`` say what deserves a look (another entry with the same predictions file).
    """
    from leaderboard.evaluator_calls import score

    board = _open_or_new(board_dir)
    predictions = Path(predictions)
    if not predictions.is_file():
        raise InputError(predictions, "predictions file not found" if not predictions.exists() else "is not a file")
    data_paths = [Path(d) for d in ([data] if isinstance(data, (str, Path)) else data)]
    if not data_paths:
        raise InputError(None, "pass at least one data file (a prepared split) to score the predictions on")
    chosen = _choose_id(board, name, entry_id, replace)
    run = read_sidecar(predictions) or {}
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
        report = score(predictions, data_path, board.config, data_paths)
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
        members = split_members(board, dataset, split, exclude=chosen)
        members[chosen] = predictions
        if progress and len(members) > 1:
            progress(f"comparing {len(members)} entries on {dataset} {split}")
        data_path = data_paths[list(reports).index((dataset, split))]
        payload = compare_split(board, dataset, split, members, data_path)
        comparisons[(dataset, split)] = payload
    meta = _entry_head(chosen, name, "rescored", described, baseline, models or run.get("models") or {})
    if run.get("method_version"):
        meta["method_version"] = str(run["method_version"])
    if run.get("method"):
        meta["method"] = str(run["method"])
    meta["added"] = _today()
    sha = sha256_file(predictions)
    meta["predictions"] = {
        "sha256": sha,
        "original_name": predictions.name,
        "source": file_ref(board.path, predictions),
    }
    files: dict[str, Path | str] = {}
    if copy_predictions:
        meta["predictions"]["file"] = file_name
        files[file_name] = predictions
        side = sidecar_path(predictions)
        if side.is_file():
            files["predictions.meta.json"] = side
            meta["predictions"]["run_metadata"] = "predictions.meta.json"
    for (dataset, split), report in reports.items():
        stored = stored_report(report, board.path, data_paths[list(reports).index((dataset, split))])
        files[f"{RESULTS_DIR}/{results_file(dataset, split)}"] = dumps(stored)
    same = [e.id for e in board.entries if not e.is_reported and e.id != chosen and e.predictions_sha256 == sha]
    old = board.entry(chosen)
    _ensure_config(board)
    entry = _write_entry(board, chosen, meta, files)
    if same:
        entry.warnings.append(
            f"{chosen} has the same predictions file (sha256 {sha[:12]}…) as {', '.join(same)}: the same run added twice?"
        )
    for (dataset, split), payload in comparisons.items():
        write_comparison(board.path, dataset, split, payload)
    if old is not None:
        entry.replaced = describe_entry(
            old
        )  # splits the replaced entry had and the new one has not: recompare without it
        for pair in old.splits():
            if pair not in reports:
                refresh_comparison(board.path, pair, data_hint=None)
    return entry


def describe_entry(entry: Entry) -> str:
    """``'method-a' (Method A, added 2026-01-01; toy val 40.00)``: an entry in one line, for what was replaced."""
    if entry.is_reported:
        values = [f"{r.dataset} {r.split} {r.value:g}" for r in entry.reported]
    else:
        values = [f"{d} {s} {100 * r['acc@0.5']:.2f}" for (d, s), r in sorted(entry.results.items())]
    added = f", added {entry.meta['added']}" if entry.meta.get("added") else ""
    return f"{entry.id!r} ({entry.name}{added}; {', '.join(values) or 'no results'})"


def _run_date(run: Mapping[str, Any]) -> str | None:
    value = run.get("date")
    return str(value)[:10] if isinstance(value, str) and value else None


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
                f"data sha256 {old_sha[:12]}…, this file {new_sha[:12]}…): rescore the board with this data first",
            )


def remove(board_dir: str | Path, entry_id: str) -> None:
    """Delete an entry and recompute the comparisons of its splits (where the data is still at hand)."""
    board = load_board(board_dir)
    entry = board.entry(entry_id)
    if entry is None:
        named = [e.id for e in board.entries if e.name == entry_id or e.name.casefold() == entry_id.casefold()]
        hint = (
            f": {entry_id!r} is the name of entry {' and '.join(map(repr, named))}; remove it by its id"
            if named
            else ""
        )
        raise InputError(Path(board_dir) / ENTRIES_DIR, f"no entry with id {entry_id!r}{hint}")
    data = {pair: recorded_data(board, pair) for pair in entry.splits()}
    shutil.rmtree(entry.path)
    if not entry.is_reported:
        for pair in entry.splits():
            refresh_comparison(board.path, pair, data[pair])
