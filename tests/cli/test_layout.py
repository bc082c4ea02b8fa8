"""The rooms' dependency rules, as import-linter contracts ([tool.importlinter] in pyproject.toml):
the app layer (llmrg_data.cli, llmrg_data.demo) is imported by nothing else; llmrg_data outside it
imports none of methods, evaluators, leaderboard; methods and evaluators are independent;
leaderboard never imports methods; evaluators and leaderboard never import torch or transformers.
CI runs ``lint-imports`` itself; this test runs the same check so that ``pytest`` keeps it too."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LINT = "import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports(no_cache=True, no_logo=True))"


def test_the_import_contracts_are_kept() -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    result = subprocess.run([sys.executable, "-c", LINT], cwd=REPO, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    contracts = (REPO / "pyproject.toml").read_text().count("[[tool.importlinter.contracts]]")
    assert contracts >= 6 and f"Contracts: {contracts} kept, 0 broken." in result.stdout, result.stdout
