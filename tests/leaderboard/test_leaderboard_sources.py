"""Where a board keeps its files: predictions by sha256 and path (copied only when asked), data by relative path;
what notebooks see (one-line reprs, errors naming Python arguments) and the CLI's own flags."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from test_leaderboard import write_data, write_predictions

import leaderboard
from leaderboard import load_board
from llmrg_data.errors import InputError


@pytest.fixture()
def project(tmp_path: Path) -> Path:
    """A folder holding a board, its data and its runs side by side (as a project would)."""
    root = tmp_path / "project"
    for split in ("val", "test"):
        write_data(root, split)
    return root


def test_add_keeps_sha256_and_path_not_a_copy(project: Path) -> None:
    run = write_predictions(project, "cm", {"val": 40, "test": 30}, extra={"method": "category-match"})
    entry = leaderboard.add(project / "board", run, [project / "data" / "val.parquet"], name="Category match")
    folder = project / "board" / "entries" / "category-match"
    assert sorted(p.name for p in folder.iterdir()) == ["entry.json", "results"]  # no predictions copy
    info = json.loads((folder / "entry.json").read_text())["predictions"]
    assert info["source"] == {"path": "../runs/cm.jsonl", "absolute": str(run.resolve())}
    assert "file" not in info and entry.predictions_path == project / "board" / "../runs/cm.jsonl"
    stored = json.loads((folder / "results" / "toy.val.json").read_text())
    assert stored["provenance"]["data_file"] == "../data/val.parquet"
    # A one-line repr, for notebooks.
    assert repr(entry) == "Entry(id='category-match', name='Category match', kind='rescored', acc@0.5: toy val 50.00)"
    assert "\n" not in repr(load_board(project / "board").entry("category-match"))


def test_moved_project_rescores_by_relative_paths(project: Path, tmp_path: Path) -> None:
    run = write_predictions(project, "cm", {"val": 40})
    leaderboard.add(project / "board", run, [project / "data" / "val.parquet"], name="CM")
    moved = tmp_path / "elsewhere"
    shutil.move(project, moved)  # the absolute paths are gone: only the relative ones can find the files
    summary = leaderboard.rescore(moved / "board")
    assert summary.scored == [("cm", "toy", "val")] and summary.changed == []
    assert leaderboard.build(moved / "board", tmp_path / "site").stale == []


def test_missing_predictions_are_stale_and_rescore_says_where(project: Path, tmp_path: Path) -> None:
    run = write_predictions(project, "cm", {"val": 40})
    leaderboard.add(project / "board", run, [project / "data" / "val.parquet"], name="CM")
    run.unlink()
    result = leaderboard.build(project / "board", tmp_path / "site")  # still builds from the stored results
    assert result.stale == ["cm: predictions not found at ../runs/cm.jsonl: rescore needs them"]
    with pytest.raises(InputError, match=r"predictions not found at \.\./runs/cm\.jsonl .*copy_predictions=True"):
        leaderboard.rescore(project / "board")


def test_copied_predictions_survive_their_source(project: Path) -> None:
    run = write_predictions(project, "cm", {"val": 40}, extra={"method": "category-match"})
    leaderboard.add(project / "board", run, [project / "data" / "val.parquet"], name="CM", copy_predictions=True)
    folder = project / "board" / "entries" / "cm"
    assert (folder / "predictions.jsonl").read_bytes() == run.read_bytes()
    assert (folder / "predictions.meta.json").is_file()
    run.unlink()
    assert leaderboard.rescore(project / "board").scored == [("cm", "toy", "val")]


def test_same_predictions_twice_warns_and_is_flagged(project: Path, tmp_path: Path, cli) -> None:
    run = write_predictions(project, "cm", {"val": 40})
    data = project / "data" / "val.parquet"
    first = leaderboard.add(project / "board", run, [data], name="CM")
    assert first.warnings == []
    twin = project / "runs" / "copy.jsonl"
    twin.write_bytes(run.read_bytes())
    second = leaderboard.add(project / "board", twin, [data], name="CM again")
    assert len(second.warnings) == 1 and "same predictions file" in second.warnings[0] and "cm" in second.warnings[0]
    added = cli("leaderboard", "add", twin, "--board", project / "board", "--data", data, "--name", "CM third")
    assert added.code == 0  # a warning, not a refusal
    assert "warning: cm-third has the same predictions file" in added.stderr
    page = leaderboard.build(project / "board", tmp_path / "site").index.read_text()
    assert page.count(">same file</span>") >= 3 * 2  # each of the three, in its row and its card


def test_errors_name_python_arguments_and_cli_flags(project: Path, cli) -> None:
    run = write_predictions(project, "cm", {"val": 40})
    data = project / "data" / "val.parquet"
    leaderboard.add(project / "board", run, [data], name="CM")
    with pytest.raises(InputError, match=r"pass replace=True, or entry_id= to add a new one"):
        leaderboard.add(project / "board", run, [data], name="CM")
    assert leaderboard.add(project / "board", run, [data], name="CM", replace=True).id == "cm"
    with pytest.raises(InputError, match=r"paper_url= 'ftp://x' must be an absolute http\(s\) URL"):
        leaderboard.add(project / "board", run, [data], name="Other", paper_url="ftp://x")
    again = cli("leaderboard", "add", run, "--board", project / "board", "--data", data, "--name", "CM")
    assert again.code == 2 and "pass --replace, or --id to add a new one" in again.stderr
    assert "replace=True" not in again.stderr
    url = cli("leaderboard", "add", run, "--board", project / "board", "--data", data, "--name", "X", "--code-url", "x")
    assert url.code == 2 and "--code-url 'x' must be an absolute http(s) URL" in url.stderr


def test_init_board_exists_ok(tmp_path: Path, cli) -> None:
    board = tmp_path / "board"
    path = leaderboard.init_board(board, rule="official")
    with pytest.raises(InputError, match="the board already exists: pass exists_ok=True to keep it"):
        leaderboard.init_board(board, rule="official")
    assert leaderboard.init_board(board, rule="official", exists_ok=True) == path
    with pytest.raises(InputError, match="the board exists with rule 'official', not 'paper'"):
        leaderboard.init_board(board, rule="paper", exists_ok=True)
    again = cli("leaderboard", "init", "--board", board, "--rule", "official")
    assert again.code == 2 and again.stderr.rstrip().endswith("the board already exists")
