"""A disk cache for captions and detections, keyed by every input that changes the output.

    cache = DiskCache(".llmrg-cache")                       # one SQLite file in that folder
    model = model_identity(vlm, max_tokens=48)              # name, weights sha256, dtype, ... + settings
    key = cache.key(image_sha, box, model, prompt_sha)
    value = cache.get("caption", key)                       # None on a miss
    cache.put("caption", key, "a silver sedan facing left")
    cache.stats()                                           # {"caption": {"hits": 3, "misses": 5}}

The SQLite file is created on first use. Values are JSON. SQLite commits each write, so a run killed at any point leaves a usable cache;
several processes may share one folder. ``DiskCache(None)`` keeps nothing (every get misses) but
still counts, so the summary reports the calls a cache would have saved.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def model_identity(backend: Any, **settings: Any) -> dict[str, Any]:
    """What a cache key must hold about a model: its ``identity()`` (name, weights sha256, dtype,
    chat template, image encoding, ...) or just its name, plus the call's ``settings`` (max tokens).

    Two checkpoints in folders of the same name differ in their weights hash, so they never share
    cache entries; nor do two runs with another token limit or image encoding.
    """
    describe = getattr(backend, "identity", None)
    identity = (
        dict(describe()) if callable(describe) else {"name": str(getattr(backend, "name", type(backend).__name__))}
    )
    return {**identity, **settings}


class DiskCache:
    """Thread-safe JSON values in SQLite, with hit/miss counts per kind."""

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)
        self._lock = threading.Lock()
        self._counts: dict[str, dict[str, int]] = {}
        self._db: sqlite3.Connection | None = None

    def _connect(self) -> sqlite3.Connection | None:
        """The database, opened (and the folder created) on first use, so unused caches leave no trace."""
        if self._db is None and self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(self.folder / "cache.sqlite", check_same_thread=False, timeout=30)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("CREATE TABLE IF NOT EXISTS cache (kind TEXT, key TEXT, value TEXT, PRIMARY KEY (kind, key))")
            db.commit()
            self._db = db
        return self._db

    @staticmethod
    def key(*parts: Any) -> str:
        """A sha256 over the JSON of ``parts`` (boxes rounded to 0.01 px by the caller)."""
        return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()

    @staticmethod
    def box_key(box: Sequence[float]) -> list[float]:
        """A box rounded to 0.01 px, so float noise does not split cache entries."""
        return [round(float(v), 2) for v in box]

    def _count(self, kind: str, hit: bool) -> None:
        counts = self._counts.setdefault(kind, {"hits": 0, "misses": 0})
        counts["hits" if hit else "misses"] += 1

    def count_hit(self, kind: str) -> None:
        """Count a hit served from memory (the same key twice in one batch)."""
        with self._lock:
            self._count(kind, True)

    def get(self, kind: str, key: str) -> Any | None:
        """The stored value, or None (counted as a miss)."""
        with self._lock:
            row = None
            db = self._connect()
            if db is not None:
                row = db.execute("SELECT value FROM cache WHERE kind = ? AND key = ?", (kind, key)).fetchone()
            self._count(kind, row is not None)
            return None if row is None else json.loads(row[0])

    def put(self, kind: str, key: str, value: Any) -> None:
        """Store ``value`` (JSON-serialisable) and commit."""
        if self.folder is None:
            return
        with self._lock:
            db = self._connect()
            if db is None:  # pragma: no cover - folder is set, so _connect opened it
                return
            db.execute(
                "INSERT OR REPLACE INTO cache (kind, key, value) VALUES (?, ?, ?)", (kind, key, json.dumps(value))
            )
            db.commit()

    def stats(self) -> dict[str, dict[str, int]]:
        """``{kind: {"hits": n, "misses": m}}`` for this process."""
        with self._lock:
            return {kind: dict(counts) for kind, counts in sorted(self._counts.items())}

    def add_counts(self, stats: dict[str, dict[str, int]]) -> None:
        """Add hit/miss counts made elsewhere (``stats()`` of another process's cache, e.g. a Ray worker's)."""
        with self._lock:
            for kind, counts in stats.items():
                mine = self._counts.setdefault(kind, {"hits": 0, "misses": 0})
                mine["hits"] += int(counts.get("hits", 0))
                mine["misses"] += int(counts.get("misses", 0))

    def close(self) -> None:
        """Close the database."""
        with self._lock:
            if self._db is not None:
                self._db.close()
                self._db = None
