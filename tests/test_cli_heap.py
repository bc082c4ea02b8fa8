"""The heap warm-up of ``score`` and ``compare`` (llmrg_data.cli.heap): what it changes and when it stays out."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_scorer_support import make_rows, write_jsonl, write_split

from evaluators import jsonl_fast
from llmrg_data.cli.heap import HEAP_EXTRA, HEAP_MAX, HEAP_PER_INPUT_BYTE, HEAP_PER_JSONL_BYTE, heap_estimate

GLIBC_LINUX = sys.platform.startswith("linux") and os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")


def _python(code: str, **env: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env={**os.environ, **env}
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1]


def test_heap_estimate_counts_the_input_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    data = tmp_path / "prepared" / "demo" / "test.parquet"
    data.parent.mkdir(parents=True)
    data.write_bytes(b"x" * 1000)
    predictions = tmp_path / "run.csv"
    predictions.write_bytes(b"y" * 500)
    assert heap_estimate([predictions, data]) == HEAP_PER_INPUT_BYTE * 1500 + HEAP_EXTRA
    # a prepare output folder counts its files of the split; missing paths and None count nothing
    assert heap_estimate([predictions, tmp_path / "prepared"], "test") == HEAP_PER_INPUT_BYTE * 1500 + HEAP_EXTRA
    assert heap_estimate([predictions, tmp_path / "prepared"], "val") == HEAP_PER_INPUT_BYTE * 500 + HEAP_EXTRA
    assert heap_estimate([tmp_path / "missing.jsonl", None]) == HEAP_EXTRA
    # JSON Lines for the compiled reader need far less heap than arrow's reader (and other formats)
    lines = tmp_path / "run.jsonl"
    lines.write_bytes(b"y" * 1000)
    factor = HEAP_PER_JSONL_BYTE if jsonl_fast.built() else HEAP_PER_INPUT_BYTE
    assert heap_estimate([lines]) == int(factor * 1000) + HEAP_EXTRA
    monkeypatch.setenv("LLMRG_JSONL_READER", "arrow")
    assert heap_estimate([lines]) == HEAP_PER_INPUT_BYTE * 1000 + HEAP_EXTRA
    big = tmp_path / "big.bin"
    with open(big, "wb") as handle:
        handle.truncate(HEAP_MAX)  # sparse: the size counts, not the disk
    assert heap_estimate([big]) == HEAP_MAX


@pytest.mark.skipif(not GLIBC_LINUX, reason="the warm-up is for Linux with glibc; elsewhere it changes nothing")
def test_warm_heap_fills_the_heap_and_has_arrow_allocate_from_it() -> None:
    code = (
        "import os\n"
        "from llmrg_data.cli.heap import warm_heap\n"
        "def rss():\n"
        "    return int([l for l in open('/proc/self/status') if l.startswith('VmRSS')][0].split()[1]) * 1024\n"
        "before = rss()\n"
        "thread = warm_heap(64 << 20)\n"
        "thread.join()\n"
        "grown = rss() - before\n"
        "import pyarrow as pa\n"
        "print(os.environ['ARROW_DEFAULT_MEMORY_POOL'], pa.default_memory_pool().backend_name, grown >> 20)\n"
    )
    env_pool, backend, grown_mb = _python(code).split()
    assert (env_pool, backend) == ("system", "system")
    kernel = tuple(int(part) for part in os.uname().release.split(".")[:2] if part.isdigit())
    if kernel >= (5, 14):  # MADV_POPULATE_WRITE: the pages are mapped before anything uses them
        assert int(grown_mb) >= 60


@pytest.mark.skipif(not GLIBC_LINUX, reason="the warm-up is for Linux with glibc")
def test_warm_heap_stays_out_when_asked_or_too_late() -> None:
    code = (
        "import os\nfrom llmrg_data.cli.heap import warm_heap\n"
        "print(warm_heap(1 << 20) is None, os.environ.get('ARROW_DEFAULT_MEMORY_POOL'))\n"
    )
    assert _python(code, LLMRG_HEAP_WARMUP="0") == "True None"
    assert _python(code, ARROW_DEFAULT_MEMORY_POOL="mimalloc") == "True mimalloc"
    assert _python("import pyarrow\n" + code) == "True None"  # arrow's pool is chosen when it loads


def test_scores_are_the_same_with_and_without_the_warm_up(tmp_path: Path) -> None:
    rows = make_rows(300, frames=120)
    data = write_split(tmp_path / "prepared", rows)
    records = [{"sample_id": r["sample_id"], "box": [100 + (i % 7) * 9, 100, 100, 100]} for i, r in enumerate(rows)]
    predictions = write_jsonl(tmp_path / "run.jsonl", records)
    results = []
    for setting in ("1", "0"):
        out = tmp_path / f"result{setting}.json"
        code = (
            "import sys\nfrom llmrg_data.cli.main import run\n"
            f"sys.argv = ['llmrg-data', 'score', {str(predictions)!r}, '--data', {str(data)!r}, '--json', {str(out)!r}]\n"
            "run()\n"
        )
        done = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=120,
            env={**os.environ, "LLMRG_HEAP_WARMUP": setting},
        )
        assert done.returncode == 0, done.stderr
        result = json.loads(out.read_text())
        result.pop("provenance", None)
        results.append(result)
    assert results[0] == results[1]
    assert results[0]["n"] == 300 and 0 < results[0]["acc@0.5"] < 1


def test_hashes_started_early_are_picked_up_only_for_the_same_unchanged_file(tmp_path: Path) -> None:
    import hashlib
    import time

    from llmrg_data import fileio

    first, second = tmp_path / "a.bin", tmp_path / "b.bin"
    first.write_bytes(b"a" * 3_000_000)
    second.write_bytes(b"b" * 10)
    fileio.start_sha256([first, second, tmp_path, tmp_path / "missing", None])  # folders and missing files: skipped
    assert fileio.sha256_file(first) == hashlib.sha256(first.read_bytes()).hexdigest()
    assert not any(f for f in fileio._STARTED.values() if f.done() and f.exception())
    time.sleep(0.01)
    second.write_bytes(b"c" * 10)  # changed after it was hashed: hashed again
    assert fileio.sha256_file(second) == hashlib.sha256(b"c" * 10).hexdigest()
    with fileio._STARTED_LOCK:
        fileio._STARTED.clear()


def test_sha256_of_large_small_empty_files_and_pipes(tmp_path: Path) -> None:
    import hashlib
    import os

    from llmrg_data import fileio

    large, small, empty = tmp_path / "large.bin", tmp_path / "small.bin", tmp_path / "empty.bin"
    large.write_bytes(os.urandom(3 << 20) + b"end")  # hashed in several steps
    small.write_bytes(b"x")
    empty.write_bytes(b"")
    for path in (large, small, empty):
        assert fileio._sha256(path, chunk_size=1 << 20) == hashlib.sha256(path.read_bytes()).hexdigest()
    read, write = os.pipe()  # not a regular file
    os.write(write, b"piped bytes")
    os.close(write)
    try:
        assert fileio._sha256(f"/dev/fd/{read}") == hashlib.sha256(b"piped bytes").hexdigest()
    finally:
        os.close(read)


def test_hashes_started_for_a_command_do_not_outlive_it(tmp_path: Path) -> None:
    from llmrg_data import fileio

    unused = tmp_path / "unused.bin"
    unused.write_bytes(b"u" * 100)
    with fileio.hashing_ahead([unused, None, tmp_path]):
        assert fileio._file_identity(unused) in fileio._STARTED
    assert fileio._file_identity(unused) not in fileio._STARTED  # a failed command leaves no hash behind
    with pytest.raises(ValueError), fileio.hashing_ahead([unused]):
        raise ValueError("the command failed")
    assert fileio._file_identity(unused) not in fileio._STARTED
    gone = tmp_path / "gone.bin"
    gone.write_bytes(b"x")
    fileio.start_sha256([gone])
    fileio._STARTED[fileio._file_identity(gone)].result()
    gone.unlink()  # removed after it was hashed: the later call reports it as it always did
    with pytest.raises(FileNotFoundError):
        fileio.sha256_file(gone)
    fileio._STARTED.clear()


def test_the_console_script_names_the_inputs_of_the_scoring_commands(tmp_path: Path) -> None:
    from llmrg_data.cli.launch import named_inputs

    data = tmp_path / "prepared"
    (data / "demo").mkdir(parents=True)
    run_file = tmp_path / "run.jsonl"
    run_file.write_text("{}\n")
    old_result = tmp_path / "result.json"
    old_result.write_text("{}")
    args = [str(run_file), "--data", str(data), "--split", "val", "--json", str(old_result), "-q"]
    assert named_inputs(args) == ([run_file, data], "val")  # the --json value is an output, not an input
    assert named_inputs([str(run_file), str(tmp_path / "missing.jsonl"), "--split=test"]) == ([run_file], "test")
    assert named_inputs(["--label", str(run_file), str(run_file)]) == ([run_file], None)


def test_python_dash_m_runs_the_console_script(tmp_path: Path) -> None:
    rows = make_rows(50, frames=20)
    data = write_split(tmp_path / "prepared", rows)
    predictions = write_jsonl(
        tmp_path / "run.jsonl", [{"sample_id": r["sample_id"], "box": r["target_box"]} for r in rows]
    )
    code = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('warmed', __import__('llmrg_data.cli.heap').cli.heap._started, flush=True))\n"
        f"sys.argv = ['llmrg-data', 'score', {str(predictions)!r}, '--data', {str(data)!r}, '-q']\n"
        "import runpy\nrunpy.run_module('llmrg_data.cli', run_name='__main__')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[0].startswith("acc@0.5 100.00 % (50/50)") and lines[-1] == "warmed True"
    bad = subprocess.run(
        [sys.executable, "-m", "llmrg_data.cli", "score", str(tmp_path / "missing.jsonl"), "--data", str(data)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and bad.stderr.strip() == f"error: {tmp_path / 'missing.jsonl'}: file not found"
