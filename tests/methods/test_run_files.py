"""One reader of a run's rows (``methods.output.PredictionLog.read_existing``): ``merge`` reads its parts
without repairing them. (The one reader of its metadata, for every room: tests/cli/test_sidecar_reader.py.)"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from llmrg_data.errors import InputError
from methods import merge_predictions


def test_merge_reads_its_parts_only_and_refuses_a_partial_last_line(finished_run: tuple[Path, Path], tmp_path: Path):
    _, source = finished_run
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
