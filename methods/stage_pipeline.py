"""A pipeline of stages over chunks of rows: each stage on its own thread, one chunk per stage in flight.

    results = run_stages(chunks, [extract, detect, caption, select])   # in chunk order

Stage ``s`` of chunk ``k + 1`` runs while stage ``s + 1`` of chunk ``k`` does, so the detector
works on the next images while the VLM captions the last ones and the LLM reasons about the
ones before. Each stage is a function of the previous stage's result; stages run one chunk at a
time, in order, so a stage needs no lock of its own. Model calls are I/O-bound (a GPU or a
server does the work, the thread waits), which is why threads help here; ``benchmarks/
run_pipeline.py`` measures it. An exception in any stage propagates from ``run_stages``.

Two stages that call the same backend (LLM-RG's extraction and selection both call the LLM)
may call it at once; :class:`~methods.context.MethodContext` serialises the calls of a backend
that is not ``thread_safe`` (a local transformers model).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")
Stage = Callable[[Any], Any]


def _after(previous: Future[Any], stage: Stage) -> Any:
    return stage(previous.result())


def run_stages(chunks: Sequence[T], stages: Sequence[Stage]) -> list[Any]:
    """Each chunk through every stage in turn, stages overlapping across chunks; the last results, in order."""
    if len(chunks) <= 1 or len(stages) <= 1:
        results = []
        for chunk in chunks:
            value: Any = chunk
            for stage in stages:
                value = stage(value)
            results.append(value)
        return results
    pools = [ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"llmrg-stage{i}") for i in range(len(stages))]
    try:
        futures = []
        for chunk in chunks:
            future = pools[0].submit(stages[0], chunk)
            for pool, stage in zip(pools[1:], stages[1:]):
                future = pool.submit(_after, future, stage)
            futures.append(future)
        return [future.result() for future in futures]
    finally:
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)
