"""``--engine ray`` on one local Ray (``ray.init(num_cpus=2)``, started once for this module).

Same rows as the local engine (model-free: byte-identical after sorting; ``llm-wrapper`` against
the fake OpenAI-compatible server), a worker killed mid-run, Ctrl-C and kill -9 of a driver that
joined this module's cluster followed by a resume, the resources on the built plan, and the bad
arguments that must stop with one line before any work starts.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from run_args import CLI, llm_wrapper_args

from llmrg_data.errors import InputError
from methods import registry, run_method
from methods.config import comparable
from methods.scripted import OpenAITestServer, request_text, write_test_data

ray = pytest.importorskip("ray", reason="the [ray] extra is not installed")

N_ROWS = 40


@pytest.fixture(scope="module")
def cluster():
    """One local Ray for the whole module: its GCS address (drivers in subprocesses join it)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


@pytest.fixture
def busy_method(monkeypatch: pytest.MonkeyPatch) -> str:
    installed = registry.available
    monkeypatch.setattr(registry, "available", lambda: {**installed(), "test-busy": "methods.scripted:BusyMethod"})
    return "test-busy"


def _answer(request: dict) -> object:
    number = int(re.search(r"""["']command (\d+)["']""", request_text(request)).group(1))  # either prompt's quotes
    if number % 13 == 7:  # a call that fails (no retries): backend_error and the fallback
        return 500, {"error": {"message": "overloaded"}}
    if number % 11 == 5:  # an answer with no id: parse_failure
        return "I cannot tell."
    return f'{{"reasoning": "rule", "id": {number % 4}}}'


def _lines(path: Path) -> list[str]:
    return sorted(path.read_text(encoding="utf-8").splitlines())


def _meta(path: Path) -> dict:
    return json.loads(path.with_suffix(".meta.json").read_text(encoding="utf-8"))


def _data(tmp_path: Path) -> Path:
    commands = [f"command {i}" for i in range(N_ROWS)]
    return write_test_data(tmp_path, n_rows=N_ROWS, images=False, expressions=commands)


def test_model_free_rows_are_byte_identical_to_local(cluster: str, tmp_path: Path):
    from evaluators import score_predictions

    data = write_test_data(tmp_path, n_rows=30, images=False)
    local = run_method("category-match", data, tmp_path / "local.jsonl")
    remote = run_method("category-match", data, tmp_path / "ray.jsonl", {"batch_size": 4}, engine="ray")
    assert _lines(tmp_path / "ray.jsonl") == _lines(tmp_path / "local.jsonl")
    assert (remote.rows, remote.errors, remote.fallbacks) == (local.rows, local.errors, local.fallbacks)
    meta = _meta(tmp_path / "ray.jsonl")
    assert meta["status"] == "complete" and comparable(meta["config"]) == comparable(
        _meta(tmp_path / "local.jsonl")["config"]
    )
    engine = meta["engine"]
    assert engine["name"] == "ray" and engine["workers"] == 2 and engine["resources_per_worker"] == {"CPU": 1, "GPU": 0}
    assert engine["cluster"] == {"nodes": 1, "CPU": 2, "GPU": 0} and engine["caches"] == {"shared": 2}
    assert _meta(tmp_path / "local.jsonl")["engine"] == {"name": "local", "workers": 1}
    # the closing summary says where the batches ran
    from llmrg_data.cli.summary import engine_text

    assert engine_text(remote.engine) == "ray: 2 workers on 1 host" + (
        f" ({engine['address']})" if engine["address"] else ""
    )
    assert engine_text(local.engine) == "local"
    reports = [score_predictions(tmp_path / name, data) for name in ("local.jsonl", "ray.jsonl")]
    assert reports[0].to_dict()["acc@0.5"] == reports[1].to_dict()["acc@0.5"]
    tables = [r.per_sample.sort_values("sample_id").reset_index(drop=True) for r in reports]
    assert tables[0].equals(tables[1])
    # Resume with the other engine: nothing left to do, nothing written twice.
    again = run_method("category-match", data, tmp_path / "ray.jsonl", {"batch_size": 4})
    assert again.new_rows == 0 and again.resumed_rows == 30 and len(_lines(tmp_path / "ray.jsonl")) == 30


def test_llm_wrapper_same_rows_calls_and_errors_as_local(cluster: str, tmp_path: Path):
    data = _data(tmp_path)
    with OpenAITestServer(_answer) as server:
        llm = {"backend": "openai", "base_url": server.base_url, "model": "m", "concurrency": 2, "max_retries": 0}
        config = {"llm": llm, "batch_size": 3}
        local = run_method("llm-wrapper", data, tmp_path / "local.jsonl", config)
        asked_locally = len(server.requests)
        remote = run_method("llm-wrapper", data, tmp_path / "ray.jsonl", config, engine="ray", workers=2)
        asked_by_ray = len(server.requests) - asked_locally
    assert _lines(tmp_path / "ray.jsonl") == _lines(tmp_path / "local.jsonl")
    assert asked_locally == asked_by_ray == N_ROWS  # one call per row, none repeated
    assert remote.errors == local.errors and set(local.errors) == {"backend_error", "parse_failure"}
    assert remote.calls == local.calls == {"llm": N_ROWS}
    assert remote.call_failures == local.call_failures == {"llm": 3}
    assert remote.models == local.models == {"llm": "m"}
    assert _meta(tmp_path / "ray.jsonl")["models"] == {"llm": "m"}
    # A backend that stops the run on a worker stops it with the local run's line (nothing answers on port 9).
    dead = {"llm": {**llm, "base_url": "http://127.0.0.1:9/v1"}, "batch_size": 3}
    with pytest.raises(InputError, match=r"llm-wrapper: the backend stopped the run after 0 rows \(run the same"):
        run_method("llm-wrapper", data, tmp_path / "dead.jsonl", dead, engine="ray", workers=2)
    assert _meta(tmp_path / "dead.jsonl")["status"] == "incomplete"


def _scripted(request: dict) -> str:
    text = request_text(request)
    if "Describe it in one short phrase" in text:
        return "a grey car parked facing away"
    if "List the objects the command names" in text:
        return '{"objects": [{"type": "car", "attributes": []}, {"type": "truck", "attributes": []}]}'
    return '{"reasoning": "first", "id": 0}'


def test_llm_rg_with_images_and_the_shared_caption_cache(cluster: str, tmp_path: Path):
    data = write_test_data(tmp_path, n_rows=8)  # images on disk, two rows per frame
    with OpenAITestServer(_scripted) as server:
        backend = {"backend": "openai", "base_url": server.base_url, "model": "scripted", "concurrency": 2}
        config = {"options": {"max_candidates": 4}, "llm": backend, "vlm": backend, "batch_size": 2}
        local = run_method("llm-rg", data, tmp_path / "local" / "p.jsonl", config)
        remote = run_method("llm-rg", data, tmp_path / "ray" / "p.jsonl", config, engine="ray", workers=2)
        again = run_method("llm-rg", data, tmp_path / "ray" / "again.jsonl", config, engine="ray", workers=2)
    assert _lines(tmp_path / "ray" / "p.jsonl") == _lines(tmp_path / "local" / "p.jsonl")
    assert any("image_url" in json.dumps(r) for r in server.requests)  # the workers read the images
    asked = sum(local.cache["captions"].values())
    assert sum(remote.cache["captions"].values()) == asked and remote.calls["llm"] == local.calls["llm"]
    assert again.cache["captions"] == {"hits": asked, "misses": 0}  # every caption from the run's cache
    assert "vlm" not in again.calls
    assert set(_meta(tmp_path / "ray" / "again.jsonl")["engine"]["caches"]) == {"shared"}
    assert not list((tmp_path / "ray" / ".llmrg-cache").glob(".ray-driver-*"))  # the token is gone


def test_a_killed_worker_has_its_batch_retried(cluster: str, tmp_path: Path, busy_method: str):
    data = write_test_data(tmp_path, n_rows=N_ROWS, images=False)
    pid_dir = tmp_path / "pids"
    options = {"options": {"sleep_ms": 40.0, "pid_dir": str(pid_dir)}, "batch_size": 4}
    run_method(busy_method, data, tmp_path / "local.jsonl", {**options, "options": {"sleep_ms": 0.0}})
    killed: list[int] = []

    def kill_one_worker(done: int, total: int) -> None:
        if killed:
            return
        # One batch is written; the other worker is inside its batch (4 rows x 40 ms).
        pids = sorted(int(p.name) for p in pid_dir.iterdir())
        os.kill(pids[0], signal.SIGKILL)
        killed.append(pids[0])

    summary = run_method(busy_method, data, tmp_path / "ray.jsonl", options, engine="ray", on_progress=kill_one_worker)
    assert killed and summary.complete and summary.new_rows == N_ROWS
    lines = _lines(tmp_path / "ray.jsonl")
    assert len({json.loads(line)["sample_id"] for line in lines}) == len(lines) == N_ROWS
    assert lines == _lines(tmp_path / "local.jsonl")
    engine = _meta(tmp_path / "ray.jsonl")["engine"]
    assert engine["worker_processes"] >= 3  # the two first ones and the killed one's replacement
    assert len(list(pid_dir.iterdir())) >= 3


def _cli(data: Path, out: Path, base_url: str, address: str) -> list[str]:
    return [
        *CLI,
        *llm_wrapper_args(data, out, base_url, "m"),
        "--batch-size",
        "2",
        "--concurrency",
        "2",
        "--engine",
        "ray",
        "--address",
        address,
        "--workers",
        "2",
        "--quiet",
    ]


def _start_and_wait(command: list[str], out: Path, lines: int) -> subprocess.Popen:
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not out.exists() or len(out.read_bytes().splitlines()) < lines):
        if process.poll() is not None:
            break
        time.sleep(0.02)
    assert process.poll() is None, f"run ended before it could be stopped: {process.communicate()}"
    return process


@pytest.mark.slow
def test_ctrl_c_and_kill_9_of_the_driver_then_resume(cluster: str, tmp_path: Path):
    data = _data(tmp_path)
    out = tmp_path / "runs" / "w.jsonl"
    expected = {f"s{i:03d}" for i in range(N_ROWS)}
    with OpenAITestServer(lambda r: '{"id": 1}', delay=0.05) as server:
        command = _cli(data, out, server.base_url, cluster)
        # Ctrl-C: the workers stop, the run says how to resume, the metadata says incomplete.
        process = _start_and_wait(command, out, 4)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
        assert process.returncode == 130, stderr
        assert "the ray workers are stopped" in stderr.lower() and "resume with: " in stderr, stderr
        assert stderr.count("interrupted:") == 1, stderr  # one line says how to resume, not two
        assert _meta(out)["status"] == "incomplete"
        after_interrupt = out.read_text().splitlines()
        # kill -9: complete lines stay, the same command resumes.
        process = _start_and_wait(command, out, len(after_interrupt) + 4)
        os.kill(process.pid, signal.SIGKILL)
        process.communicate()
        written = out.read_text().splitlines()
        assert len(after_interrupt) < len(written) < N_ROWS
        assert written[: len(after_interrupt)] == after_interrupt
        rerun = subprocess.run(command, capture_output=True, text=True, timeout=180)
        assert rerun.returncode == 0, rerun.stderr
    final = out.read_text().splitlines()
    ids = [json.loads(line)["sample_id"] for line in final]
    assert len(ids) == len(set(ids)) == N_ROWS and set(ids) == expected  # 0 lost, 0 duplicated
    assert final[: len(written)] == written
    meta = _meta(out)
    assert meta["status"] == "complete" and len(meta["sessions"]) == 3
    assert meta["summary"]["resumed_rows"] == len(written) and meta["engine"]["address"] == cluster
    asked = {int(re.search(r"command (\d+)", request_text(r)).group(1)) for r in server.requests}
    assert asked == set(range(N_ROWS))


def test_the_plan_asks_for_the_resources(cluster: str, tmp_path: Path):
    from llmrg_data.schema import read_table
    from methods.context import MethodContext
    from methods.engine_ray import RayEngine
    from methods.llm_wrapper import LLMWrapper
    from methods.prompting import PromptStore

    data = write_test_data(tmp_path, n_rows=10, images=False)
    table, _ = read_table(data)
    engine = RayEngine(None, 3, 1.0, 2.0, lambda message: None, ray.__version__)
    engine._resolved = {"batch_size": 4, "cache_dir": None, "options": {}, "fallback": "none"}
    dataset = engine.dataset(LLMWrapper, table, list(range(10)), MethodContext(options={}, prompts=PromptStore()))
    operator = dataset._logical_plan.dag
    assert type(operator).__name__ == "MapBatches"
    assert operator.ray_remote_args["num_gpus"] == 1.0 and operator.ray_remote_args["num_cpus"] == 2.0
    assert (operator.compute.min_size, operator.compute.max_size) == (3, 3)
    assert operator.batch_size == 4 and operator.batch_format == "pyarrow"
    assert operator.fn_constructor_args[0].gpus == 1.0  # the workers put local models on "cuda"


def test_workers_put_local_models_on_their_gpu_and_choose_their_cache(tmp_path: Path):
    from methods.prompting import PromptStore
    from methods.ray_worker import WorkerSpec, choose_cache, local_cache_dir, worker_config

    resolved = {"llm": {"backend": "openai", "base_url": "http://x/v1"}, "vlm": {"backend": "hf", "device": "cpu"}}
    assert worker_config(resolved, 1.0)["vlm"]["device"] == "cuda" and resolved["vlm"]["device"] == "cpu"
    assert worker_config(resolved, 1.0)["llm"] == resolved["llm"] and worker_config(resolved, 0.0) == resolved
    spec = WorkerSpec(object, "x", {}, PromptStore(), cache_dir=str(tmp_path), cache_token=".ray-driver-t")
    spec.driver_host = socket.gethostname()
    assert choose_cache(spec) == (str(local_cache_dir(str(tmp_path))), "local")  # no token: not the driver's folder
    (tmp_path / ".ray-driver-t").touch()
    assert choose_cache(spec) == (str(tmp_path), "shared")
    spec.driver_host = "another-machine"
    assert choose_cache(spec)[1] == "local"
    spec.cache_dir = None
    assert choose_cache(spec) == (None, "off")


def test_the_identity_comes_with_every_batch_in_any_order(tmp_path: Path):
    """Ray may hand the driver a worker's second batch before its first (seen in a resume after kill -9):
    every batch's report carries the models' identity, so it is known before the first row is written,
    and a batch with other models stops the run."""
    from methods.backends.base import CallCounter
    from methods.cache import DiskCache
    from methods.engine_ray import RayEngine
    from methods.identity import MixedModelsError

    class Context:
        counter = CallCounter()
        cache = DiskCache(None)

    engine = RayEngine(None, 2, 0.0, 1.0, lambda message: None, ray.__version__)
    identity = {"llm": {"name": "m", "served_model": "m", "system_fingerprint": None}}
    later_batch = {"calls": {"llm": 3}, "failures": {}, "cache": {}, "warnings": [], "identity": identity}
    engine._merge(later_batch, Context())  # (no "worker": not this worker's first report)
    assert engine.identity() == identity and Context.counter.calls["llm"] == 3
    other = {"llm": {**identity["llm"], "served_model": "other"}}
    with pytest.raises(MixedModelsError, match="llm.served_model 'm' -> 'other'"):
        engine._merge({**later_batch, "identity": other}, Context())


def test_bad_arguments_stop_before_any_work(cluster: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    data = write_test_data(tmp_path, n_rows=4, images=False)
    out = tmp_path / "p.jsonl"
    with pytest.raises(InputError, match=r"gpus_per_worker=1: the Ray cluster \(1 node, 2 CPUs, 0 GPUs\) has no GPU"):
        run_method("largest", data, out, engine="ray", gpus_per_worker=1)
    with pytest.raises(InputError, match=r"workers=3 x \(0 GPUs, 1 CPUs\) per worker: the Ray cluster .* holds 2"):
        run_method("largest", data, out, engine="ray", workers=3)
    with pytest.raises(InputError, match="address='127.0.0.1:9': no Ray cluster answers at 127.0.0.1:9"):
        run_method("largest", data, out, engine="ray", address="127.0.0.1:9")
    with pytest.raises(InputError, match="workers=2 is an option of engine='ray'"):
        run_method("largest", data, out, workers=2)
    with pytest.raises(InputError, match="engine='spark': must be one of local, ray"):
        run_method("largest", data, out, engine="spark")
    with pytest.raises(InputError, match="engine='ray' builds each worker's backends from the config"):
        run_method("llm-wrapper", data, out, engine="ray", backends={"llm": object()})
    assert not out.exists() and not out.with_suffix(".meta.json").exists()
    monkeypatch.setitem(sys.modules, "ray", None)  # as without the [ray] extra
    with pytest.raises(InputError, match=r"engine='ray' needs the \[ray\] extra: pip install 'llmrg-data\[ray\]'"):
        run_method("largest", data, out, engine="ray")
    assert not out.exists()


def test_cli_bad_address_is_one_line_and_exit_2(tmp_path: Path):
    data = write_test_data(tmp_path, n_rows=4, images=False)
    out = tmp_path / "p.jsonl"
    command = [*CLI, "run", "largest", "--data", str(data), "--out", str(out)]
    result = subprocess.run([*command, "--engine", "ray", "--address", "127.0.0.1:9"], capture_output=True, text=True)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert "no Ray cluster answers at 127.0.0.1:9" in result.stderr
    assert not out.exists()


@pytest.mark.models
def test_a_local_transformers_model_is_built_on_each_worker(cluster: str, tmp_path: Path):
    pytest.importorskip("torch", reason="the [models] extra (torch) is not installed")
    pytest.importorskip("transformers", reason="the [models] extra (transformers) is not installed")
    from methods.backends.hf_tiny import build_tiny_causal_lm

    data = write_test_data(tmp_path, n_rows=6, images=False)
    folder = build_tiny_causal_lm(tmp_path / "models" / "tiny-llm")
    config = {"llm": {"backend": "hf", "path": str(folder)}, "options": {"max_tokens": 6}, "batch_size": 3}
    local = run_method("llm-wrapper", data, tmp_path / "local.jsonl", config)
    remote = run_method("llm-wrapper", data, tmp_path / "ray.jsonl", config, engine="ray", workers=2)
    # Random weights answer noise; greedy decoding in other processes (other thread counts) may break a
    # near-tie differently, so the rows are compared by id and the counts by kind, not byte for byte.
    ids = [{json.loads(line)["sample_id"] for line in _lines(tmp_path / name)} for name in ("local.jsonl", "ray.jsonl")]
    assert ids[0] == ids[1] and len(ids[1]) == 6 and remote.complete
    assert remote.calls == local.calls == {"llm": 6} and remote.models == local.models == {"llm": "tiny-llm"}
    assert _meta(tmp_path / "ray.jsonl")["engine"]["worker_build_s"] > 0  # the model was loaded on the workers
