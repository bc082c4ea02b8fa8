"""Every command's output at 80 columns (a pipe, a CI log, COLUMNS=80): wrapped or stacked, never cut.

The commands run as a user runs them (a subprocess with COLUMNS=80, stdout a pipe). A cut shows as an
ellipsis; a path or number broken inside a table cell shows as a line that does not hold it whole.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

WIDTH = 80


def run(*args: object, cwd: Path, width: int = WIDTH) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": str(width), "TERM": "dumb", "NO_COLOR": "1"}
    env.pop("FORCE_COLOR", None)
    return subprocess.run(
        [sys.executable, "-m", "llmrg_data.cli", *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True
    )


def assert_readable(text: str, whole: list[str] = ()) -> None:
    """No ellipsis; every line fits, except lines that hold one of ``whole`` (a path) in one piece."""
    assert "…" not in text, text
    for line in text.splitlines():
        if any(item in line for item in whole):
            continue
        assert len(line) <= WIDTH, f"{len(line)} columns: {line!r}"
    for item in whole:
        assert item in text, f"{item!r} is not printed whole:\n{text}"


@pytest.fixture(scope="module")
def project(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from llmrg_data.demo.synthetic import generate_demo_talk2car

    root = tmp_path_factory.mktemp("width")
    generate_demo_talk2car(root / "source", n_frames=12)
    return root


@pytest.fixture(scope="module")
def prepare_run(project: Path) -> tuple[Path, str]:
    out = project / "a-rather-long-folder-name-for-the-prepared-splits" / "of-this-experiment" / "prepared"
    result = run("prepare", "talk2car", "--root", project / "source", "--out", out, "--proposals",
                 project / "source" / "talk2car_w_rpn_no_duplicates.json", cwd=project)  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out / "talk2car" / "val.parquet", result.stdout


@pytest.fixture(scope="module")
def prepared(prepare_run: tuple[Path, str]) -> Path:
    return prepare_run[0]


@pytest.fixture(scope="module")
def runs(project: Path, prepared: Path) -> list[Path]:
    from methods import run_method

    paths = []
    for method in ("category-match-with-a-long-run-name", "largest", "center"):
        out = project / "runs" / f"{method}.jsonl"
        run_method(method.split("-with")[0], prepared, out)
        paths.append(out)
    return paths


def test_prepare_summary_prints_whole_paths(prepare_run: tuple[Path, str]) -> None:
    prepared, text = prepare_run
    assert len(str(prepared)) > WIDTH  # the path cannot fit a table cell at this width
    assert_readable(text, whole=[str(prepared), str(prepared.with_name("test.parquet"))])
    assert "16 rows" in text or "│ val" in text


def test_score_official_at_80_columns(project: Path, prepared: Path, runs: list[Path]) -> None:
    result = run("score", runs[0], "--data", prepared, "--official", cwd=project)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    title = f"{runs[0]} on talk2car val"
    assert len(title) > WIDTH
    assert_readable(text, whole=[title])
    # The AP50 ... AP95 row Talk2Car's eval.py prints, each threshold with its value.
    for threshold in range(50, 100, 5):
        assert f"AP{threshold}" in text
    assert "AP50..95" in text and "mIoU" in text
    # Mean IoU is a fraction with three decimals, here as on the page.
    mean_line = next(line for line in text.splitlines() if "mean IoU" in line)
    assert mean_line.split("│")[2].strip().count(".") == 1 and len(mean_line.split("│")[2].strip()) == 5


def test_compare_stacks_at_80_columns(project: Path, prepared: Path, runs: list[Path]) -> None:
    result = run("compare", *runs, "--data", prepared, cwd=project)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert_readable(text)
    assert "category-match-with-a-long-run-name vs largest: " in text  # names whole, a verdict in words
    assert "p Holm" in text
    wide = run("compare", *runs, "--data", prepared, cwd=project, width=200)
    assert (
        "verdict" in wide.stdout.splitlines()[next(i for i, x in enumerate(wide.stdout.splitlines()) if "A only" in x)]
    )


def test_leaderboard_commands_at_80_columns(project: Path, prepared: Path, runs: list[Path]) -> None:
    board = project / "board"
    added = run("leaderboard", "add", runs[0], "--board", board, "--data", prepared, "--name", "CM", cwd=project)
    assert added.returncode == 0, added.stderr
    assert_readable(added.stdout)
    built = run("leaderboard", "build", "--board", board, "--out", project / "site", cwd=project)
    assert built.returncode == 0, built.stderr
    assert_readable(built.stdout, whole=[str(project / "site" / "index.html")])
    page = (project / "site" / "index.html").read_text()
    score = run("score", runs[0], "--data", prepared, "-q", cwd=project).stdout
    mean_iou = score.split("mean IoU ")[1].split()[0]
    assert f">{mean_iou}<" in page  # the same mean IoU, written the same way, on the page and at the terminal


def test_board_upkeep_and_export_at_80_columns(project: Path, prepared: Path, runs: list[Path]) -> None:
    board = project / "upkeep-board"
    init = run("leaderboard", "init", "--board", board, "--title", "T", cwd=project)
    assert init.returncode == 0, init.stderr
    assert_readable(init.stdout, whole=[str(board / "board.json")])
    for path, name in ((runs[1], "Largest"), (runs[2], "Centre")):
        added = run("leaderboard", "add", path, "--board", board, "--data", prepared, "--name", name, cwd=project)
        assert added.returncode == 0, added.stderr
        assert_readable(added.stdout)
    reported = run("leaderboard", "add-reported", "--board", board, "--name", "A published method with a long name",
                   "--dataset", "talk2car", "--result", "val=63.1", "--rule", "official", cwd=project)  # fmt: skip
    assert reported.returncode == 0, reported.stderr
    assert_readable(reported.stdout)
    rescored = run("leaderboard", "rescore", "--board", board, cwd=project)
    assert rescored.returncode == 0, rescored.stderr
    assert_readable(rescored.stdout)
    removed = run("leaderboard", "remove", "centre", "--board", board, cwd=project)
    assert removed.returncode == 0 and removed.stdout.strip() == "removed centre"
    out = project / "an-export-folder-with-a-name-long-enough-to-need-more-than-one-line" / "val.coco.json"
    exported = run("export", "coco", prepared, "--out", out, cwd=project)
    assert exported.returncode == 0, exported.stderr
    assert_readable(exported.stdout, whole=[str(out)])


def test_demo_at_80_columns(tmp_path: Path) -> None:
    out = tmp_path / "a-demo-folder-whose-name-is-long-enough-to-be-wrapped-at-eighty-columns"
    result = run("demo", "--out", out, "--frames", "6", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert_readable(result.stdout, whole=[str(out)])  # each step's line ends with the path it wrote, whole
    steps = [line for line in result.stdout.splitlines() if line.startswith("✓")]
    assert len(steps) > 10 and all(line.split(": ")[-1].startswith(str(out)) for line in steps), steps
    marked = [line for line in result.stdout.splitlines() if "†" in line and line.startswith("│")]
    assert len(marked) >= 2 and all("]" in line for line in marked), marked  # each mark beside its interval
    assert "† interval from fewer than 10 frames (" in result.stdout  # the caption names the frame counts


def test_run_and_merge_at_80_columns(project: Path, prepared: Path) -> None:
    folder = project / "runs-with-a-long-folder-name-as-experiments-get" / "category-match-on-val-split"
    out = folder / "category-match-predictions.jsonl"
    assert len(str(out)) > WIDTH
    result = run("run", "category-match", "--data", prepared, "--out", out, cwd=project)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert_readable(text, whole=[str(out), str(out.with_suffix(".meta.json"))])
    assert "run category-match" in text and str(out) not in text.split("wrote ")[0]  # the title holds no path
    assert [line.strip("│ ").split()[-1] for line in text.splitlines() if "engine" in line] == ["local"]
    other = folder / "category-match-predictions-on-the-test-split.jsonl"
    test_split = prepared.with_name("test.parquet")
    assert run("run", "category-match", "--data", test_split, "--out", other, "--quiet", cwd=project).returncode == 0
    merged = folder / "category-match-val-and-test-merged-submission.jsonl"
    result = run("merge", out, other, "--out", merged, cwd=project)
    assert result.returncode == 0, result.stderr
    assert_readable(result.stdout, whole=[str(out), str(other), str(merged)])
    assert result.stdout.startswith("merged 2 runs:")
