"""Command lines the tests start runs with (imported by the test modules; tests/ is on sys.path)."""

from __future__ import annotations

import sys
from pathlib import Path

CLI = [sys.executable, "-m", "llmrg_data.cli.main"]  # the CLI in a fresh interpreter, for subprocess runs


def llm_wrapper_args(data: Path, out: Path, base_url: str, model: str) -> list[str]:
    """``run llm-wrapper`` on ``data`` into ``out`` against the chat server at ``base_url`` serving ``model``."""
    return ["run", "llm-wrapper", "--data", str(data), "--out", str(out), "--llm-url", base_url, "--llm-model", model]
