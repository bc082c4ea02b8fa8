"""Benchmark: the HTTP backend's concurrency against a server that answers after a fixed 50 ms.

    python benchmarks/run_http.py [--samples 1000] [--concurrency 16] [--delay 0.05]

Runs ``llm-wrapper`` (one LLM call per row) over ``--samples`` synthetic rows through
``llmrg-data``'s OpenAI-compatible backend against a local test server (its own process, on
127.0.0.1: a small asyncio HTTP/1.1 server that answers every request after exactly
``--delay``), and prints the wall time of the whole ``run_method`` call (reading and validating
the data, writing the predictions and the metadata included) against the ideal
``calls x delay / concurrency``. The target is a ratio within 1.10. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ANSWER = '{"reasoning": "benchmark", "id": 0}'  # every call's reply


def _data(path: Path, samples: int) -> Path:
    from llmrg_data.schema import provenance, rows_to_table, write_table

    rows = []
    for i in range(samples):
        candidates = [
            {
                "id": str(k),
                "category": "vehicle.car",
                "box": [100.0 * k + 10, 400.0, 80.0, 60.0],
                "score": 0.9 - 0.1 * k,
            }
            for k in range(5)
        ]
        rows.append(
            {
                "sample_id": f"s{i:05d}",
                "dataset": "bench",
                "split": "val",
                "expression": f"park behind car number {i % 5}",
                "frame_id": f"f{i // 2}",
                "image_width": 1600,
                "image_height": 900,
                "target_box": [10.0, 400.0, 80.0, 60.0],
                "candidates": candidates,
            }
        )
    write_table(rows_to_table(rows), path, provenance("bench", "val", []))
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--concurrency", type=int, default=16)
    parser.add_argument("--delay", type=float, default=0.05)
    args = parser.parse_args()

    from _chat_server import chat_server

    from methods import run_method

    with chat_server(args.delay, ANSWER) as base_url:
        with tempfile.TemporaryDirectory() as tmp:
            data = _data(Path(tmp) / "bench.parquet", args.samples)
            config = {
                "llm": {"backend": "openai", "base_url": base_url, "model": "bench", "concurrency": args.concurrency},
                "cache_dir": "",
            }
            # Warm-up: imports, connection pool (not timed).
            run_method("llm-wrapper", data, Path(tmp) / "warm.jsonl", {**config, "limit": args.concurrency})
            start = time.perf_counter()
            summary = run_method("llm-wrapper", data, Path(tmp) / "run.jsonl", config)
            elapsed = time.perf_counter() - start
            # The backend alone, same calls: what the HTTP layer itself costs over the ideal.
            from methods.backends.openai import OpenAIChatBackend

            backend = OpenAIChatBackend(base_url, "bench", concurrency=args.concurrency)
            conversations = [[{"role": "user", "content": f"bench {i}"}] for i in range(summary.calls.get("llm", 0))]
            backend.chat_many(conversations[: args.concurrency])
            start = time.perf_counter()
            backend.chat_many(conversations)
            backend_elapsed = time.perf_counter() - start
            backend.close()
    calls = summary.calls.get("llm", 0)
    ideal = calls * args.delay / args.concurrency
    ratio = elapsed / ideal
    print(
        f"samples {args.samples}, calls {calls}, concurrency {args.concurrency}, server delay {args.delay * 1000:.0f} ms"
    )
    print(f"ideal calls x delay / concurrency = {ideal:.3f} s")
    print(
        f"backend alone (chat_many over the same calls): {backend_elapsed:.3f} s, ratio {backend_elapsed / ideal:.3f}"
    )
    print(f"whole run (load + validate data, prompts, parse, fsync, metadata): {elapsed:.3f} s")
    print(f"ratio {ratio:.3f} (target <= 1.10: {'met' if ratio <= 1.10 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
