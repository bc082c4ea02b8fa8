"""What the benchmarks share: the best-of-N wall time of a call.

The benchmarks run as scripts (``python benchmarks/NAME.py``), so this folder is on ``sys.path``
and they import ``from _timing import best``; ``best(lambda: work(), repeat=5)`` is in seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def best(fn: Callable[[], Any], repeat: int = 3) -> float:
    """The shortest of ``repeat`` wall-clock timings of ``fn()``, in seconds."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)
