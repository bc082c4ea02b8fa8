"""What the benchmarks share: the best-of-N wall time of a call, and up-to-date bytecode.

The benchmarks run as scripts (``python benchmarks/NAME.py``), so this folder is on ``sys.path``
and they import ``from _timing import best``; ``best(lambda: work(), repeat=5)`` is in seconds.
Benchmarks that time fresh processes call :func:`compile_packages` first.
"""

from __future__ import annotations

import compileall
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

PACKAGES = ("llmrg_data", "methods", "evaluators", "leaderboard")


def best(fn: Callable[[], Any], repeat: int = 3) -> float:
    """The shortest of ``repeat`` wall-clock timings of ``fn()``, in seconds."""
    return min(timings(fn, repeat))


def timings(fn: Callable[[], Any], repeat: int = 4) -> list[float]:
    """Every one of ``repeat`` wall-clock timings of ``fn()``, in seconds, in order (the first of a
    fresh process after a large free is the slow one on this project's VMs: print it beside the best)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def compile_packages() -> None:
    """Byte-compile the project's packages, as ``pip install`` does, so that no timed process
    recompiles an edited module (with ``PYTHONDONTWRITEBYTECODE`` set, Python never writes the
    cache itself and every process compiled each stale module again: 20-30 ms per run)."""
    root = Path(__file__).resolve().parents[1]
    for package in PACKAGES:
        compileall.compile_dir(root / package, quiet=1)
