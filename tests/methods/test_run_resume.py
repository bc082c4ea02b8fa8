"""Resume: kill -9 a real ``llmrg-data run`` mid-way, start it again, lose and repeat nothing."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from run_args import CLI, llm_wrapper_args

from llmrg_data.errors import InputError
from methods import run_method
from methods.output import PredictionLog
from methods.scripted import OpenAITestServer, request_text, write_test_data

N_ROWS = 40


def _answer(request: dict) -> str:
    number = int(re.search(r"[\"']command (\d+)[\"']", request_text(request)).group(1))
    return f'{{"reasoning": "rule", "id": {number % 4}}}'


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _command(data: Path, out: Path, base_url: str) -> list[str]:
    return [
        *CLI,
        *llm_wrapper_args(data, out, base_url, "m"),
        "--batch-size",
        "2",
        "--concurrency",
        "2",
        "--quiet",
    ]


@pytest.mark.slow
def test_kill_9_then_resume(tmp_path: Path):
    data = write_test_data(tmp_path, n_rows=N_ROWS, images=False, expressions=[f"command {i}" for i in range(N_ROWS)])
    expected = {f"s{i:03d}": f"c{i % 4}" for i in range(N_ROWS)}
    out = tmp_path / "runs" / "w.jsonl"
    with OpenAITestServer(_answer, delay=0.05) as server:
        process = subprocess.Popen(_command(data, out, server.base_url), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not out.exists() or len(out.read_bytes().splitlines()) < 6):
            if process.poll() is not None:
                break
            time.sleep(0.02)
        assert process.poll() is None, f"run ended before it could be killed: {process.communicate()}"
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        assert process.returncode == -signal.SIGKILL
        written = _records(out)
        assert 6 <= len(written) < N_ROWS
        # A kill inside a write leaves a partial last line: simulate the worst case on top.
        with open(out, "ab") as handle:
            handle.write(b'{"sample_id": "s0')
        rerun = subprocess.run(_command(data, out, server.base_url), capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert "resumed: cut off a partial last line (17 bytes)" in rerun.stderr
    final = _records(out)
    ids = [r["sample_id"] for r in final]
    assert len(ids) == len(set(ids)) == N_ROWS
    assert final[: len(written)] == written  # completed rows kept as they were
    assert {r["sample_id"]: r["object_id"] for r in final} == expected
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["status"] == "complete" and len(meta["sessions"]) == 2
    killed, resumed = meta["sessions"]
    # the killed session: its rows counted from the file, its tokens unknown (it never ended)
    assert killed["ended"] is None and killed["rows_written"] == len(written) and killed["tokens"] is None
    assert killed["identity"]["llm"]["served_model"] == "m" and resumed["identity"] == killed["identity"]
    assert resumed["ended"] and resumed["rows_written"] == N_ROWS - len(written)
    assert resumed["tokens"]["prompt"] >= N_ROWS - len(written) and resumed["backends"][0]["role"] == "llm"
    assert meta["summary"]["rows"] == N_ROWS and meta["summary"]["resumed_rows"] == len(written)
    assert meta["summary"]["new_rows"] == N_ROWS - len(written) and meta["summary"]["repaired_bytes"] == 17
    # Nothing was asked twice beyond the batches in flight when the process died (pipeline of 2 x 2 rows).
    asked = [int(re.search(r"[\"']command (\d+)[\"']", request_text(r)).group(1)) for r in server.requests]
    assert set(asked) == set(range(N_ROWS)) and len(asked) - N_ROWS <= 4


def test_partial_line_is_repaired_and_complete_lines_kept(tmp_path: Path):
    path = tmp_path / "p.jsonl"
    path.write_bytes(b'{"sample_id": "a", "box": null, "error": "x"}\n{"sample_id": "b", "bo')
    log = PredictionLog(path)
    assert [r["sample_id"] for r in log.read_existing()] == ["a"]
    assert log.repaired_bytes == len(b'{"sample_id": "b", "bo')
    assert path.read_bytes() == b'{"sample_id": "a", "box": null, "error": "x"}\n'


def test_reading_without_repair_leaves_the_partial_line_out_and_the_file_alone(tmp_path: Path):
    path = tmp_path / "p.jsonl"
    written = b'{"sample_id": "a", "box": null, "error": "x"}\n{"sample_id": "b", "bo'
    path.write_bytes(written)
    log = PredictionLog(path)
    assert [r["sample_id"] for r in log.read_existing(repair=False)] == ["a"]
    assert log.partial_bytes == len(b'{"sample_id": "b", "bo') and log.repaired_bytes == 0
    assert path.read_bytes() == written
    path.write_bytes(written[: written.index(b"\n") + 1])  # whole again: the next read counts nothing
    assert len(log.read_existing(repair=False)) == 1 and log.partial_bytes == 0


@pytest.mark.parametrize("repair", [True, False])
def test_corrupt_or_duplicated_lines_are_refused(tmp_path: Path, repair: bool):
    path = tmp_path / "p.jsonl"
    path.write_text('{"sample_id": "a", "box": null}\nnot json\n{"sample_id": "c", "box": null}\n')
    with pytest.raises(InputError, match="p.jsonl: line 2: not valid JSON"):
        PredictionLog(path).read_existing(repair=repair)
    path.write_text('{"sample_id": "a", "box": null}\n{"sample_id": "a", "box": null}\n')
    with pytest.raises(InputError, match="line 2: sample_id 'a' appears twice"):
        PredictionLog(path).read_existing(repair=repair)


def test_resume_refuses_another_run_and_overwrite_starts_over(tmp_path: Path):
    data = write_test_data(tmp_path, n_rows=6, images=False)
    out = tmp_path / "r.jsonl"
    run_method("largest", data, out, {"limit": 3})
    assert len(_records(out)) == 3
    # Same method and answers-deciding config: a larger limit continues the run.
    summary = run_method("largest", data, out)
    assert summary.resumed_rows == 3 and summary.new_rows == 3 and len(_records(out)) == 6
    with pytest.raises(InputError, match="holds a run of 'largest', not 'center': pass overwrite=True"):
        run_method("center", data, out)
    with pytest.raises(InputError, match="was written with another config"):
        run_method("largest", data, out, {"fallback": "none"})
    other = write_test_data(tmp_path / "other", n_rows=7, images=False)
    with pytest.raises(InputError, match="was written for other data than"):
        run_method("largest", other, out)
    # A bad config with --overwrite leaves the old run alone.
    with pytest.raises(InputError, match="fallback must be one of"):
        run_method("center", data, out, {"fallback": "bad"}, overwrite=True)
    assert len(_records(out)) == 6
    summary = run_method("center", data, out, overwrite=True)
    assert summary.resumed_rows == 0 and {r["object_id"] for r in _records(out)} == {"c3"}
    out.with_suffix(".meta.json").unlink()
    with pytest.raises(InputError, match="has no run metadata r.meta.json beside it: pass overwrite=True"):
        run_method("center", data, out)
    out.with_suffix(".meta.json").write_text("{oops")
    with pytest.raises(InputError, match=r"r.meta.json: run metadata is not valid JSON \(line 1 column 2\): pass ove"):
        run_method("center", data, out)
    out.with_suffix(".meta.json").write_text("[]")
    with pytest.raises(InputError, match="r.meta.json: run metadata must be a JSON object, got list: pass overwrite"):
        run_method("center", data, out)


def test_rows_from_other_data_are_refused(tmp_path: Path):
    data = write_test_data(tmp_path, n_rows=3, images=False)
    out = tmp_path / "r.jsonl"
    run_method("largest", data, out, {"limit": 1})
    with open(out, "a") as handle:
        handle.write('{"sample_id": "zzz", "box": [1, 1, 1, 1]}\n')
    with pytest.raises(InputError, match="has 1 rows not in .* \\(e.g. 'zzz'\\)"):
        run_method("largest", data, out)
