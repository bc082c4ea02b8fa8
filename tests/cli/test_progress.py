"""The progress bars of long commands: one task per name, shown from the first report of work.

``prepare`` reports per split and ``run`` per written batch, both through
:func:`llmrg_data.cli.common.progress_by_name`.
"""

from __future__ import annotations

import io
import os
import subprocess
from pathlib import Path

from run_args import CLI


def test_one_task_per_name_added_and_started_at_its_first_report() -> None:
    from rich.console import Console
    from rich.progress import Progress

    from llmrg_data.cli.common import progress_by_name

    bar = Progress(console=Console(file=io.StringIO(), width=80))
    on_progress = progress_by_name(bar, "talk2car ")
    assert not bar.live.is_started and not bar.tasks  # nothing drawn before the work begins
    on_progress("val", 3, 10)
    assert bar.live.is_started
    on_progress("val", 10, 10)
    on_progress("test", 1, 4)
    bar.stop()
    bar.stop()  # (a second stop, as the run command's exit makes after an early one, does nothing)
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
