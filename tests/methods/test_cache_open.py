"""Opening one new cache database from several processes at once (Ray workers sharing ``--cache-dir``).

SQLite answers "database is locked" at once, without waiting on the busy timeout, to a change of
journal mode that races another process opening the same new file; before ``methods.cache`` asked
again, about 1 open in 40 failed so (CI: test_llm_rg_with_images_and_the_shared_caption_cache).
"""

from __future__ import annotations

import multiprocessing
import sqlite3
from pathlib import Path
from typing import Any

from methods.cache import _open  # (imported here: the forked processes start with it)

PROCESSES = 6
ROUNDS = 25


def _open_at_once(path: str, barrier: Any, results: Any) -> None:
    barrier.wait()
    try:
        _open(Path(path)).close()
        results.put("ok")
    except sqlite3.Error as error:
        results.put(f"{type(error).__name__}: {error}")


def test_processes_opening_one_new_cache_at_once_all_get_it(tmp_path: Path) -> None:
    context = multiprocessing.get_context("fork")
    failures = []
    for round_ in range(ROUNDS):
        path = tmp_path / f"round{round_}" / "cache.sqlite"
        path.parent.mkdir()
        barrier, results = context.Barrier(PROCESSES), context.Queue()
        workers = [context.Process(target=_open_at_once, args=(str(path), barrier, results)) for _ in range(PROCESSES)]
        for worker in workers:
            worker.start()
        outcomes = [results.get(timeout=60) for _ in workers]
        for worker in workers:
            worker.join(timeout=60)
        failures += [outcome for outcome in outcomes if outcome != "ok"]
        with sqlite3.connect(path) as db:
            assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert not failures, f"{len(failures)} of {ROUNDS * PROCESSES} opens failed: {failures[:3]}"
