"""One reader of a run's sidecar (``PRED.meta.json``, :func:`llmrg_data.fileio.read_sidecar`) for every
room that reads it: the runner's three commands (resuming a run, merging runs, ``runs show``, through
``methods.output.read_run_meta`` with each one's advice), the scorer (``load_predictions``) and the
leaderboard (``add``). Each problem has one wording, naming the sidecar; a missing sidecar is an error to
the runner's commands and nothing to the scorer and the leaderboard."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from evaluators import load_predictions
from leaderboard.registry import add
from llmrg_data.errors import InputError
from llmrg_data.fileio import read_sidecar
from methods import merge_predictions, run_method
from methods.run_report import run_report

Reader = Callable[[Path, Path], object]  # (data, predictions) -> whatever the reader gives
RUNNER: dict[str, tuple[Reader, str]] = {  # name -> (call, the advice its messages end in)
    "resume": (lambda data, out: run_method("largest", data, out), "pass overwrite=True to start over"),
    "merge": (
        lambda data, out: merge_predictions([out], out.with_name("merged.jsonl")),
        "merge only files written by llmrg-data run",
    ),
    "runs show": (lambda data, out: run_report(out), "only runs of llmrg-data run have a report"),
}
OTHERS: dict[str, tuple[Reader, str]] = {
    "scorer": (lambda data, out: load_predictions(out), ""),
    "leaderboard": (lambda data, out: add(out.with_name("board"), out, data, "largest"), ""),
}
PROBLEMS = {  # what the sidecar holds -> what the message says
    "invalid": (b"{oops", "run metadata is not valid JSON (line 1 column 2)"),
    "not an object": (b"[1, 2]", "run metadata must be a JSON object, got list"),
    "not text": (b"\xff\xfe{", "run metadata is not valid JSON (encoding)"),
}


def _copy(source: Path, folder: Path) -> tuple[Path, Path]:
    out = folder / "r.jsonl"
    shutil.copyfile(source, out)
    return out, folder / "r.meta.json"


@pytest.mark.parametrize("problem", PROBLEMS)
@pytest.mark.parametrize("reader", [*RUNNER, *OTHERS])
def test_every_reader_says_a_bad_sidecar_in_one_wording(
    finished_run: tuple[Path, Path], tmp_path: Path, reader: str, problem: str
) -> None:
    data, source = finished_run
    out, meta = _copy(source, tmp_path)
    content, wording = PROBLEMS[problem]
    meta.write_bytes(content)
    call, advice = {**RUNNER, **OTHERS}[reader]
    with pytest.raises(InputError) as info:
        call(data, out)
    assert info.value.line() == f"{meta}: {wording}" + (f": {advice}" if advice else "")
    assert out.read_bytes() == source.read_bytes()
    assert not (tmp_path / "merged.jsonl").exists() and not (tmp_path / "board").exists()


@pytest.mark.parametrize("reader", RUNNER)
def test_a_missing_sidecar_is_the_runners_error(finished_run: tuple[Path, Path], tmp_path: Path, reader: str) -> None:
    data, source = finished_run
    out, _ = _copy(source, tmp_path)
    call, advice = RUNNER[reader]
    with pytest.raises(InputError) as info:
        call(data, out)
    assert info.value.line() == f"{out}: has no run metadata r.meta.json beside it: {advice}"


def test_a_missing_sidecar_is_nothing_to_the_scorer(finished_run: tuple[Path, Path], tmp_path: Path) -> None:
    _, source = finished_run
    out, meta = _copy(source, tmp_path)
    assert read_sidecar(out) is None and load_predictions(out).meta == {}
    shutil.copyfile(source.with_suffix(".meta.json"), meta)
    assert read_sidecar(out) == load_predictions(out).meta != {}


@pytest.mark.parametrize("reader", [*RUNNER, *OTHERS])
def test_a_sidecar_that_cannot_be_read_is_named_by_every_reader(
    finished_run: tuple[Path, Path], tmp_path: Path, reader: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A sidecar that is there but refuses reading (root reads past file modes, so the refusal is made
    by hand, for the sidecar only)."""
    data, source = finished_run
    out, meta = _copy(source, tmp_path)
    shutil.copyfile(source.with_suffix(".meta.json"), meta)
    read_bytes = Path.read_bytes

    def refuse_the_sidecar(path: Path) -> bytes:
        if path == meta:
            raise PermissionError(13, "Permission denied", str(path))
        return read_bytes(path)

    monkeypatch.setattr(Path, "read_bytes", refuse_the_sidecar)
    call, advice = {**RUNNER, **OTHERS}[reader]
    with pytest.raises(InputError) as info:
        call(data, out)
    assert info.value.line() == f"{meta}: run metadata cannot be read (Permission denied)" + (
        f": {advice}" if advice else ""
    )
    assert out.read_bytes() == source.read_bytes()
    assert not (tmp_path / "merged.jsonl").exists() and not (tmp_path / "board").exists()
