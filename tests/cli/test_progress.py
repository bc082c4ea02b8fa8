"""The progress bars of long commands: one task per name, shown from the first report of work.

``prepare`` reports per split and ``run`` per written batch, both through
:func:`llmrg_data.cli.common.progress_by_name`.
"""

from __future__ import annotations

import io
import os
import subprocess
from pathlib import Path

import pytest
from run_args import CLI


def test_one_task_per_name_added_and_started_at_its_first_report(monkeypatch: pytest.MonkeyPatch) -> None:
    from rich.console import Console
    from rich.progress import Progress

    import llmrg_data.cli.common as common

    bars: list[Progress] = []

    def a_bar(transient: bool = True) -> Progress:
        bars.append(Progress(console=Console(file=io.StringIO(), width=80), transient=transient))
        return bars[-1]

    monkeypatch.setattr(common, "progress", a_bar)
    with common.progress_by_name("talk2car ") as on_progress:
        bar = bars[0]
        assert not bar.live.is_started and not bar.tasks  # nothing drawn before the work begins
        on_progress("val", 3, 10)
        assert bar.live.is_started
        on_progress("val", 10, 10)
        on_progress("test", 1, 4)
    assert not bar.live.is_started  # stopped with the block
    tasks = [(task.description, task.completed, task.total) for task in bar.tasks]
    assert tasks == [("talk2car val", 10, 10), ("talk2car test", 1, 4)]


def test_run_shows_its_bar_on_stderr_and_quiet_does_not(finished_run: tuple[Path, Path], tmp_path: Path) -> None:
    data, _ = finished_run
    env = {**os.environ, "COLUMNS": "100", "NO_COLOR": "1"}
    shown = subprocess.run(
        [*CLI, "run", "largest", "--data", str(data), "--out", str(tmp_path / "a.jsonl")],
        env=env,
        capture_output=True,
        text=True,
    )
    assert shown.returncode == 0, shown.stderr
    bar_lines = [line for line in shown.stderr.splitlines() if line.startswith("largest ")]
    assert len(bar_lines) == 1 and "3/3" in bar_lines[0] and "100%" in bar_lines[0], shown.stderr
    quiet = subprocess.run(
        [*CLI, "run", "largest", "--data", str(data), "--out", str(tmp_path / "b.jsonl"), "-q"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert quiet.returncode == 0, quiet.stderr
    assert not any(line.startswith("largest ") for line in quiet.stderr.splitlines()), quiet.stderr


@pytest.mark.parametrize("command", ["run", "prepare"])
def test_bad_input_before_any_work_prints_only_its_error(tmp_path: Path, command: str) -> None:
    """No bar was shown, so none is stopped: rich's stop of a bar on a non-terminal prints a blank line."""
    env = {**os.environ, "COLUMNS": "100", "NO_COLOR": "1"}
    (tmp_path / "commands").mkdir()
    (tmp_path / "commands" / "val_commands.json").write_text('{"commands": [1]}')
    args = {
        "run": ["run", "largest", "--data", str(tmp_path / "missing.parquet"), "--out", str(tmp_path / "a.jsonl")],
        "prepare": ["prepare", "talk2car", "--root", str(tmp_path), "--out", str(tmp_path / "out")],
    }[command]
    result = subprocess.run([*CLI, *args], env=env, capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1, repr(result.stderr)
