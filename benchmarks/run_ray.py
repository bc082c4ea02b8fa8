"""Benchmark: ``--engine ray`` against the local engine, and worker scaling, ratios in one run.

    python benchmarks/run_ray.py [--samples 1000] [--delay 0.05] [--cpu-rows 200] [--cpu-ms 20]

1. The fake OpenAI-compatible server (``_chat_server.py``, its own process) answers every call
   after ``--delay``. ``llm-wrapper`` (one call per row) over ``--samples`` rows: the local engine
   at concurrency 16, and Ray with 2 actors x 8 concurrent calls each, both against the ideal
   ``calls x delay / 16``. Ray's start-up (``ray.init``, a local 2-CPU Ray) is timed apart; each
   engine gets one untimed warm-up run first. A Ray run's wall time includes starting its actors
   (worker processes importing the method and building the backend: seconds), printed apart;
   "after start-up" is the window from the first batch written after the last actor was up
   (``engine.worker_ready_s`` in the metadata) to the end, against the ideal for the rows written
   in it. The per-row overhead of the Ray path is that window's time per row less the ideal's.
2. Scaling: a model-free test method spending ``--cpu-ms`` of CPU per row
   (:class:`methods.scripted.BusyMethod`) over ``--cpu-rows`` rows with 1 and with 2 actors, as
   rows per second after start-up (the same window).

Targets: Ray within 1.25x of the ideal; scaling from 1 to 2 actors >= 1.7x on 2 cores.
Nothing is asserted. The machine's load (``os.getloadavg``) is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path


def _load() -> str:
    return "load average " + ", ".join(f"{value:.2f}" for value in os.getloadavg())


def _timed(fn) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def _spin(go, seconds: float) -> None:  # type: ignore[no-untyped-def]
    go.wait()
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


def _machine_scaling(context, seconds: float) -> float:  # type: ignore[no-untyped-def]
    """What this machine gives two processes now: the same CPU work in one process, then split over two
    (the processes are started first; the clock runs from the signal to go to the last one's end)."""

    def wall(parts: int) -> float:
        go = context.Event()
        processes = [context.Process(target=_spin, args=(go, seconds / parts)) for _ in range(parts)]
        for process in processes:
            process.start()
        time.sleep(2.0)  # every process has imported and waits
        start = time.perf_counter()
        go.set()
        for process in processes:
            process.join()
        return time.perf_counter() - start

    return wall(1) / wall(2)


def _ray_run(run, out: Path, **kwargs) -> dict:  # type: ignore[no-untyped-def]
    """One timed Ray run: its wall time, when its workers were up, the rows written after that moment."""
    marks: list[tuple[float, int]] = []
    called = time.time()
    summary = run(out=out, on_progress=lambda done, total: marks.append((time.time(), done)), **kwargs)
    wall = time.time() - called
    engine = json.loads(out.with_suffix(".meta.json").read_text())["engine"]
    up = called + max(engine["worker_ready_s"])  # the last worker has built its method (start-up is over)
    after = [(t, done) for t, done in marks if t >= up]
    steady_rows = after[-1][1] - after[0][1] if len(after) > 1 else 0
    steady_s = after[-1][0] - after[0][0] if len(after) > 1 else 0.0
    return {"wall": wall, "up": up - called, "steady_rows": steady_rows, "steady_s": steady_s, "summary": summary}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--delay", type=float, default=0.05)
    parser.add_argument("--cpu-rows", type=int, default=200)
    parser.add_argument("--cpu-ms", type=float, default=20.0)
    args = parser.parse_args()

    import ray
    from _chat_server import chat_server
    from run_http import ANSWER, _data

    from methods import registry, run_method

    installed = registry.available  # this process only; workers get the class
    registry.available = lambda: {**installed(), "test-busy": "methods.scripted:BusyMethod"}
    print(f"machine: {os.cpu_count()} CPUs, {_load()}")
    context = multiprocessing.get_context("spawn")
    with chat_server(args.delay, ANSWER) as base_url:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            data = _data(folder / "bench.parquet", args.samples)

            def llm(concurrency: int) -> dict:
                section = {"backend": "openai", "base_url": base_url, "model": "bench", "concurrency": concurrency}
                return {"llm": section, "cache_dir": ""}

            run_method("llm-wrapper", data, folder / "warm.jsonl", {**llm(16), "limit": 64})
            local_s, local = _timed(lambda: run_method("llm-wrapper", data, folder / "local.jsonl", llm(16)))

            startup_s, _ = _timed(lambda: ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING"))
            try:
                ray_kwargs = {"engine": "ray", "workers": 2}
                run_method("llm-wrapper", data, folder / "ray-warm.jsonl", {**llm(8), "limit": 256}, **ray_kwargs)
                remote = _ray_run(
                    run_method, folder / "ray.jsonl", name="llm-wrapper", data=data, config=llm(8), **ray_kwargs
                )
                busy = {"options": {"cpu_ms": args.cpu_ms}, "limit": args.cpu_rows, "batch_size": 8}
                run_method("test-busy", data, folder / "busy-warm.jsonl", {**busy, "limit": 16}, **ray_kwargs)
                scaling = {
                    workers: _ray_run(
                        run_method,
                        folder / f"busy{workers}.jsonl",
                        name="test-busy",
                        data=data,
                        config=busy,
                        engine="ray",
                        workers=workers,
                    )
                    for workers in (1, 2)
                }
            finally:
                ray.shutdown()
            machine = _machine_scaling(context, args.cpu_rows * args.cpu_ms / 1000 / 2)

    calls = local.calls.get("llm", 0)  # type: ignore[attr-defined]
    per_call = args.delay / 16
    ideal = calls * per_call
    print(f"llm-wrapper: {args.samples} rows, {calls} calls, server delay {args.delay * 1000:.0f} ms")
    print(f"ideal calls x delay / 16 = {ideal:.3f} s")
    print(f"local engine, concurrency 16: {local_s:.3f} s, ratio {local_s / ideal:.3f}")
    print(
        f"Ray start-up: ray.init (a local Ray, 2 CPUs) {startup_s:.3f} s; the run's 2 actors up after {remote['up']:.3f} s"
    )
    print(f"Ray, 2 actors x 8 calls, whole run (actor start-up included): {remote['wall']:.3f} s")
    # The window starts at the first batch written after the last worker was up; batches the other worker
    # had under way then were partly done before it, so the window's rows are at most one batch too many.
    rows, window = remote["steady_rows"], remote["steady_s"]
    batch = 64
    low, high = window / (rows * per_call), window / ((rows - batch) * per_call)
    verdict = "met" if high <= 1.25 else "NOT met"
    print(
        f"Ray after start-up: {rows} rows in {window:.3f} s against an ideal of {rows * per_call:.3f} s: "
        f"ratio {low:.3f}-{high:.3f} (less one batch of {batch} rows; target <= 1.25: {verdict})"
    )
    overhead = (window / (rows - batch) - per_call) * 1000, (window / rows - per_call) * 1000
    print(
        f"  per-row overhead of the Ray path after start-up: {overhead[1]:.2f} to {overhead[0]:.2f} ms "
        f"(ideal {per_call * 1000:.3f} ms a row; calls {remote['summary'].calls})"
    )
    rates = {w: r["steady_rows"] / r["steady_s"] if r["steady_s"] else float("nan") for w, r in scaling.items()}
    print(f"test-busy, {args.cpu_rows} rows x {args.cpu_ms:g} ms CPU, batch 8, after start-up:")
    for workers, result in scaling.items():
        print(
            f"  {workers} actor(s): {rates[workers]:.1f} rows/s (whole run {result['wall']:.3f} s, up after {result['up']:.3f} s)"
        )
    speedup = rates[2] / rates[1]
    print(f"  scaling 1 -> 2 actors: {speedup:.2f}x (target >= 1.7: {'met' if speedup >= 1.7 else 'NOT met'})")
    print(f"  baseline, this machine now: the same CPU work in 2 plain processes instead of 1: {machine:.2f}x")
    print(f"machine after: {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
