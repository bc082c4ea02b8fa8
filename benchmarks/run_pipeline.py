"""Benchmark: LLM-RG's four stages over 200 rows with fixed-latency fake models, against the ideal critical path.

    python benchmarks/run_pipeline.py [--rows 200] [--batch-size 64] [--stage-batch 16] [--concurrency 32]

The models (all fakes, no GPU):

- detector: ``methods.scripted.FixedLatencyDetector``, one device, 40 ms per image (a batch of k
  images holds it k x 40 ms), four boxes per image;
- VLM (captions) and LLM (extraction, reasoning): OpenAI-compatible servers in their own
  processes (asyncio, 127.0.0.1) that answer each request after 30 ms (VLM, one request per
  crop) and 200 ms (LLM, one request per call), reached through the project's HTTP backend
  with ``--concurrency`` requests in flight each (32, a vLLM default).

Every row is on its own frame, so nothing is cached. The ideal critical path is the busiest
model's total work (detector: rows x 40 ms; a server: its requests x latency / concurrency)
plus the one-row latency of the stages before it (fill) and after it (drain). The script times
the whole ``run_method`` call four times in one process: with the stage pipeline
(``stage_batch`` rows per chunk, one chunk per stage in flight) and without it (``stage_batch``
= the runner's batch: each batch's stages one after another), each with the runner keeping two
batches in flight (every backend thread-safe, as here) and one (a local transformers model is
not thread-safe, so the runner keeps one batch: the detector is marked so). Target: within
1.3x of the ideal. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

DETECTOR_S, VLM_S, LLM_S = 0.040, 0.030, 0.200
BOXES_PER_IMAGE = 4


CAPTION = "a white box truck parked facing left"
EXTRACTION = 'Reasoning: a truck.\n{"objects": [{"type": "truck", "attributes": []}]}'
SELECTION = 'Object 0 is the truck.\n{"reasoning": "the truck", "id": 0}'
ANSWERS = (("Describe it in one short phrase", CAPTION), ("List the objects the command names", EXTRACTION))


def ideal_seconds(rows: int, concurrency: int) -> tuple[float, str]:
    """The ideal critical path: the busiest model's total work, plus one row's fill before it and drain after it."""
    work = {
        "detector": rows * DETECTOR_S,
        "vlm": math.ceil(rows * BOXES_PER_IMAGE / concurrency) * VLM_S,
        "llm": math.ceil(2 * rows / concurrency) * LLM_S,
    }
    stages = [("llm", LLM_S), ("detector", DETECTOR_S), ("vlm", VLM_S), ("llm", LLM_S)]  # one row's latency per stage
    busiest = max(work, key=work.__getitem__)
    position = next(i for i, (model, _) in enumerate(stages) if model == busiest)
    fill = sum(s for _, s in stages[:position])
    drain = sum(s for _, s in stages[position + 1 :])
    return work[busiest] + fill + drain, f"{busiest} {work[busiest]:.2f} s + fill {fill:.2f} s + drain {drain:.2f} s"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--stage-batch", type=int, default=16)
    parser.add_argument("--concurrency", type=int, default=32)
    args = parser.parse_args()

    from _chat_server import serve

    from methods import run_method
    from methods.scripted import FixedLatencyDetector, write_test_data

    queue: multiprocessing.Queue = multiprocessing.Queue()  # type: ignore[type-arg]
    servers = []
    for delay in (VLM_S, LLM_S):
        process = multiprocessing.Process(target=serve, args=(queue, delay, SELECTION, ANSWERS), daemon=True)
        process.start()
        servers.append((process, queue.get(timeout=30)))
    try:
        with tempfile.TemporaryDirectory() as folder:
            data = write_test_data(Path(folder), n_rows=args.rows, images=True, frames=args.rows)
            vlm_url, llm_url = servers[0][1], servers[1][1]
            timings = {}
            variants = [  # (label, stage batch, may the runner keep two batches in flight?)
                ("pipelined, runner 2 batches", args.stage_batch, True),
                ("in turn, runner 2 batches", args.batch_size, True),
                ("pipelined, runner 1 batch", args.stage_batch, False),
                ("in turn, runner 1 batch", args.batch_size, False),
            ]
            for label, stage_batch, two_in_flight in variants:
                detector = FixedLatencyDetector(DETECTOR_S)
                detector.thread_safe = two_in_flight  # a local model (not thread-safe): the runner keeps one batch
                config = {
                    "batch_size": args.batch_size,
                    "cache_dir": "",
                    "options": {"candidates": "detector", "stage_batch": stage_batch},
                    "llm": {"backend": "openai", "base_url": llm_url, "model": "llm", "concurrency": args.concurrency},
                    "vlm": {"backend": "openai", "base_url": vlm_url, "model": "vlm", "concurrency": args.concurrency},
                }
                out = Path(folder) / f"run-{len(timings)}.jsonl"
                start = time.perf_counter()
                summary = run_method("llm-rg", data, out, config, backends={"detector": detector})
                timings[label] = time.perf_counter() - start
                if summary.errors or summary.rows != args.rows:
                    print(f"run failed: {summary.errors}", file=sys.stderr)
                    return 1
    finally:
        for process, _ in servers:
            process.terminate()
            process.join()
    ideal, how = ideal_seconds(args.rows, args.concurrency)
    print(
        f"llm-rg, {args.rows} rows, runner batch {args.batch_size}, stage batch {args.stage_batch}, "
        f"HTTP concurrency {args.concurrency}; detector {DETECTOR_S * 1000:.0f} ms/image, "
        f"VLM {VLM_S * 1000:.0f} ms/crop, LLM {LLM_S * 1000:.0f} ms/call"
    )
    print(f"ideal critical path: {ideal:.2f} s ({how})")
    for label, seconds in timings.items():
        print(f"{label:>28}: {seconds:6.2f} s  = {seconds / ideal:.2f}x the ideal")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
