"""Heap warm-up for the commands that read whole splits and predictions (``score``, ``compare``).

Scoring a million rows allocates ~400 MB of arrays, and on a 2-core machine about a third of its
CPU time went to the kernel faulting those pages in, one 4 KB page at a time, on the two threads
that read the files (~1.3 µs a page alone, several times that when both threads fault at once).
Before the first table is read, :func:`warm_heap` sets glibc's allocator to keep one heap
(one arena, no ``mmap`` per large block, nothing returned to the system before exit), has arrow
allocate from it too (``ARROW_DEFAULT_MEMORY_POOL=system`` instead of its mimalloc), and fills the
heap's first pages on a background thread with ``MADV_POPULATE_WRITE`` (~1 µs a page, in 1 MB
steps) while numpy and pyarrow are still being imported: the readers then find their pages
already mapped.

The heap is grown by an estimate of what scoring the inputs will use (:func:`heap_estimate`: six
times their size on disk plus 16 MB, at most a quarter of the memory and 1 GiB). It changes
nothing that is computed, only where the memory comes from. Linux with glibc only; elsewhere,
when ``ARROW_DEFAULT_MEMORY_POOL`` names another pool, or when ``LLMRG_HEAP_WARMUP=0``, nothing
is changed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

HEAP_PER_INPUT_BYTE = 6  # 1M rows: 53 MB of Parquet used ~400 MB of heap; 122 MB of JSONL + Parquet ~620 MB
# JSON Lines read by the compiled reader (evaluators/_jsonl.c): its columns take ~0.8x the file, and
# arrow's reader and its temporaries are not used (1M rows: max RSS 508 MB for JSONL + data, 501 MB
# for Parquet + data); 1.5x scored faster than 1x, 2.5x or 6x
HEAP_PER_JSONL_BYTE = 1.5
HEAP_EXTRA = 16 << 20
HEAP_MAX = 1 << 30
# bytes per madvise call: each holds the address-space lock for reading, and the imports' own
# mappings (dlopen) wait for it: with 8 MB steps the imports took ~45 ms longer, with 1 MB ~15 ms
POPULATE_STEP = 1 << 20

_M_TRIM_THRESHOLD, _M_MMAP_MAX, _M_ARENA_MAX = -1, -4, -8  # glibc mallopt parameters
_MADV_POPULATE_WRITE = 23  # Linux 5.14+
_started = False


def heap_estimate(paths: Iterable[Path | None], split: str | None = None) -> int:
    """Bytes of heap to prepare for scoring ``paths`` (files; a prepare output folder counts its
    ``split`` files): ``HEAP_PER_INPUT_BYTE`` x their size + ``HEAP_EXTRA``, capped."""
    total = 0
    for path in paths:
        if path is None:
            continue
        try:
            if path.is_file():
                factor = HEAP_PER_JSONL_BYTE if _compiled_jsonl(path) else HEAP_PER_INPUT_BYTE
                total += int(factor * path.stat().st_size)
            elif path.is_dir() and split:
                total += HEAP_PER_INPUT_BYTE * sum(
                    p.stat().st_size for p in [*path.glob(f"{split}.parquet"), *path.glob(f"*/{split}.parquet")]
                )
        except OSError:
            continue
    try:
        memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        memory = 4 * HEAP_MAX
    return int(min(total + HEAP_EXTRA, memory // 4, HEAP_MAX))


def _compiled_jsonl(path: Path) -> bool:
    """True for a JSON Lines file that the compiled reader will read (when it is built and on)."""
    if path.suffix.lower() not in (".jsonl", ".ndjson"):
        return False
    from evaluators.jsonl_fast import available  # (imports no pyarrow)

    return available()


def _glibc() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        return os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (OSError, ValueError):
        return False


def warm_heap(nbytes: int) -> threading.Thread | None:
    """Set up the one-heap allocator and start filling ``nbytes`` of it (see the module docstring).

    Returns the filling thread (a daemon), or None when nothing was changed (or when a previous
    call in this process already did). Call it before pyarrow is imported and before any thread
    that allocates starts.
    """
    global _started
    if _started:  # the console script warms up before the command line is parsed; the command again
        return None
    _started = True
    if os.environ.get("LLMRG_HEAP_WARMUP") == "0" or not _glibc() or "pyarrow" in sys.modules:
        return None
    if os.environ.get("ARROW_DEFAULT_MEMORY_POOL", "system") != "system":
        return None
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        mallopt, malloc, free, madvise = libc.mallopt, libc.malloc, libc.free, libc.madvise
    except (OSError, AttributeError):
        return None
    malloc.restype, malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    free.restype, free.argtypes = None, [ctypes.c_void_p]
    madvise.restype, madvise.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    if not (mallopt(_M_ARENA_MAX, 1) and mallopt(_M_MMAP_MAX, 0) and mallopt(_M_TRIM_THRESHOLD, 2**31 - 1)):
        return None
    os.environ["ARROW_DEFAULT_MEMORY_POOL"] = "system"
    if nbytes <= 0:
        return None
    block = malloc(nbytes)  # grows the heap by nbytes; freed at once, it stays the heap's top
    if not block:
        return None
    free(block)
    page = os.sysconf("SC_PAGE_SIZE")
    start = -(-block // page) * page
    end = (block + nbytes) // page * page

    def populate() -> None:
        for offset in range(start, end, POPULATE_STEP):
            if madvise(offset, min(POPULATE_STEP, end - offset), _MADV_POPULATE_WRITE) != 0:
                return  # an older kernel (EINVAL), or memory the heap gave back: the pages fault in as usual

    thread = threading.Thread(target=populate, name="llmrg-heap-warmup", daemon=True)
    thread.start()
    return thread


@contextlib.contextmanager
def reading_inputs(paths: Iterable[Path | None], split: str | None = None) -> Iterator[None]:
    """What ``score`` and ``compare`` start before numpy and pyarrow load: the warm heap for their
    inputs (unless the console script already started it) and the inputs' provenance hashes,
    dropped at the end of the block if nothing asked for them (:func:`~llmrg_data.fileio.hashing_ahead`)."""
    from llmrg_data.fileio import hashing_ahead

    paths = list(paths)
    if not _started:
        warm_heap(heap_estimate(paths, split))
    with hashing_ahead(paths):
        yield
