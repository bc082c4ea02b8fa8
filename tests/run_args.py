"""Command lines the tests start runs with, and the in-process run of one (imported by the test modules;
tests/ is on sys.path)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

CLI = [sys.executable, "-m", "llmrg_data.cli.main"]  # the CLI in a fresh interpreter, for subprocess runs


def llm_wrapper_args(data: Path, out: Path, base_url: str, model: str) -> list[str]:
    """``run llm-wrapper`` on ``data`` into ``out`` against the chat server at ``base_url`` serving ``model``."""
    return ["run", "llm-wrapper", "--data", str(data), "--out", str(out), "--llm-url", base_url, "--llm-model", model]


def run_cli(args: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run ``llmrg-data ARGS`` through the real entry point (its error handling included) in this process;
    return the exit status and what it printed, stderr first."""
    from llmrg_data.cli.main import main

    monkeypatch.setattr(sys, "argv", ["llmrg-data", *args])
    with pytest.raises(SystemExit) as info:
        main()
    captured = capsys.readouterr()
    return int(info.value.code or 0), captured.err + captured.out
