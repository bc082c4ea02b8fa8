"""One reader of a run's sidecar (``PRED.meta.json``) for the three rooms that read it: the runner
(``methods.output.read_run_meta``, with its callers' advice), the scorer (``load_predictions``) and the
leaderboard (``add``). Each problem has one wording, naming the sidecar; a missing sidecar is the runner's
error and nothing to the scorer and the leaderboard."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from evaluators import load_predictions
from leaderboard.registry import add
from llmrg_data.errors import InputError
from llmrg_data.fileio import read_sidecar
from methods import run_method
from methods.output import read_run_meta
from methods.scripted import write_test_data


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A complete run of ``largest``: (data, predictions file)."""
    folder = tmp_path_factory.mktemp("sidecar")
    data = write_test_data(folder, n_rows=3, images=False)
    out = folder / "r.jsonl"
    run_method("largest", data, out)
    return data, out


READERS: dict[str, tuple[Callable[[Path, Path, Path], object], str]] = {
    "runner": (lambda data, out, board: read_run_meta(out, "pass overwrite=True to start over"), ": pass overwrite"),
    "scorer": (lambda data, out, board: load_predictions(out), ""),
    "leaderboard": (lambda data, out, board: add(board, out, data, "largest"), ""),
}
PROBLEMS = {
    "invalid": ("{oops", "run metadata is not valid JSON (line 1 column 2)"),
    "not an object": ("[1, 2]", "run metadata must be a JSON object, got list"),
    "not text": (b"\xff\xfe{", "run metadata is not valid JSON (encoding)"),
}


@pytest.mark.parametrize("problem", PROBLEMS)
@pytest.mark.parametrize("reader", READERS)
def test_every_room_says_a_bad_sidecar_in_one_wording(
    finished: tuple[Path, Path], tmp_path: Path, reader: str, problem: str
) -> None:
    data, source = finished
    out = tmp_path / "r.jsonl"
    shutil.copyfile(source, out)
    meta = tmp_path / "r.meta.json"
    content, wording = PROBLEMS[problem]
    meta.write_bytes(content if isinstance(content, bytes) else content.encode())
    call, advice = READERS[reader]
    with pytest.raises(InputError) as info:
        call(data, out, tmp_path / "board")
    assert info.value.line().startswith(f"{meta}: {wording}{advice}")
    assert not (tmp_path / "board").exists()


def test_a_missing_sidecar_is_none_to_the_reader_and_the_runners_error(finished: tuple[Path, Path], tmp_path: Path):
    _, source = finished
    out = tmp_path / "r.jsonl"
    shutil.copyfile(source, out)
    assert read_sidecar(out) is None
    assert load_predictions(out).meta == {}
    with pytest.raises(InputError, match=r"r.jsonl: has no run metadata r.meta.json beside it: merge only"):
        read_run_meta(out, "merge only files written by llmrg-data run")
    shutil.copyfile(source.with_suffix(".meta.json"), tmp_path / "r.meta.json")
    assert read_sidecar(out) == load_predictions(out).meta == read_run_meta(out, "") != {}
