"""One reader of a run's metadata (``methods.output.read_run_meta``) for its three callers -- resuming a run,
merging runs, ``runs show`` -- and one reader of its rows: each problem in one wording, each caller's advice."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from llmrg_data.errors import InputError
from methods import merge_predictions, run_method
from methods.run_report import run_report
from methods.scripted import write_test_data


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A complete run of ``largest``: (data, predictions file)."""
    folder = tmp_path_factory.mktemp("run-files")
    data = write_test_data(folder, n_rows=3, images=False)
    out = folder / "r.jsonl"
    run_method("largest", data, out)
    return data, out


CALLERS: dict[str, tuple[Callable[[Path, Path], object], str]] = {
    "resume": (lambda data, out: run_method("largest", data, out), "pass overwrite=True to start over"),
    "merge": (
        lambda data, out: merge_predictions([out], out.with_name("merged.jsonl")),
        "merge only files written by llmrg-data run",
    ),
    "runs show": (lambda data, out: run_report(out), "only runs of llmrg-data run have a report"),
}
# What the sidecar holds (None: no sidecar), which file the message names, and what it says.
PROBLEMS = {
    "missing": (None, "out", "has no run metadata r.meta.json beside it"),
    "invalid": ("{oops", "meta", "run metadata is not valid JSON (line 1 column 2)"),
    "not an object": ("[1, 2]", "meta", "run metadata must be a JSON object, got list"),
}


@pytest.mark.parametrize("problem", PROBLEMS)
@pytest.mark.parametrize("caller", CALLERS)
def test_each_caller_says_the_problem_in_one_wording_with_its_own_advice(
    finished: tuple[Path, Path], tmp_path: Path, caller: str, problem: str
) -> None:
    data, source = finished
    out = tmp_path / "r.jsonl"
    shutil.copyfile(source, out)
    meta = tmp_path / "r.meta.json"
    text, named, wording = PROBLEMS[problem]
    if text is not None:
        meta.write_text(text)
    call, advice = CALLERS[caller]
    with pytest.raises(InputError) as info:
        call(data, out)
    assert info.value.line() == f"{out if named == 'out' else meta}: {wording}: {advice}"
    assert out.read_bytes() == source.read_bytes() and not (tmp_path / "merged.jsonl").exists()


def test_merge_reads_its_parts_only_and_refuses_a_partial_last_line(finished: tuple[Path, Path], tmp_path: Path):
    _, source = finished
    out = tmp_path / "r.jsonl"
    shutil.copyfile(source, out)
    shutil.copyfile(source.with_suffix(".meta.json"), tmp_path / "r.meta.json")
    with open(out, "ab") as handle:
        handle.write(b'{"sample_id": "s0')
    written = out.read_bytes()
    with pytest.raises(InputError) as info:
        merge_predictions([out], tmp_path / "merged.jsonl")
    assert info.value.line() == (
        f"{out}: ends in a partial last line (17 bytes), which a complete run never leaves: "
        "the file was edited or is being written"
    )
    assert out.read_bytes() == written and not (tmp_path / "merged.jsonl").exists()
