"""Shared fixtures: the real Talk2Car data in ../shared/data (skipped with a reason when absent)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def _require(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real data not available: {path} is absent (it lives in ../shared/data beside the checkout)")
    return path


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (skips when absent)."""
    return _require(SHARED_DATA)


@pytest.fixture(scope="session")
def talk2car_root(tmp_path_factory: pytest.TempPathFactory, shared_data: Path) -> Path:
    """A Talk2Car root with ``commands/{val,test}_commands.json`` copied from the shared data."""
    root = tmp_path_factory.mktemp("talk2car_root")
    (root / "commands").mkdir()
    for split in ("val", "test"):
        shutil.copy(_require(shared_data / "talk2car" / f"{split}_commands.json"), root / "commands")
    return root


@pytest.fixture(scope="session")
def prepared_talk2car(tmp_path_factory: pytest.TempPathFactory, talk2car_root: Path) -> Path:
    """The real val and test splits prepared once per session: returns the OUT folder."""
    from llmrg_data.loaders.talk2car import prepare_talk2car

    out = tmp_path_factory.mktemp("prepared")
    prepare_talk2car(talk2car_root, out)
    return out


@pytest.fixture(scope="session")
def c4av_predictions(shared_data: Path) -> Path:
    """The official C4AV baseline predictions (val + test, 3,610 ids)."""
    return _require(shared_data / "talk2car" / "predictions" / "c4av_baseline.json")


class CliResult:
    """Exit code and captured output of one in-process ``llmrg-data`` call."""

    def __init__(self, code: int, stdout: str, stderr: str) -> None:
        self.code = code
        self.stdout = stdout
        self.stderr = stderr

    def __repr__(self) -> str:
        return f"CliResult(code={self.code}, stdout={self.stdout[-500:]!r}, stderr={self.stderr[-500:]!r})"


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A complete model-free run (``largest`` on 3 generated rows): (data, predictions file ``r.jsonl``)."""
    from methods import run_method
    from methods.scripted import write_test_data

    folder = tmp_path_factory.mktemp("finished-run")
    data = write_test_data(folder, n_rows=3, images=False)
    out = folder / "r.jsonl"
    run_method("largest", data, out)
    return data, out


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """Run ``llmrg-data ARGS...`` in-process through the real entry point (``main``)."""
    import sys

    from llmrg_data.cli.main import main

    def run(*args: object) -> CliResult:
        capsys.readouterr()
        monkeypatch.setattr(sys, "argv", ["llmrg-data", *map(str, args)])
        monkeypatch.setenv("COLUMNS", "200")
        code = 0
        try:
            main()
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run
