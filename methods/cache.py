"""A disk cache for captions and detections, keyed by every input that changes the output.

    cache = DiskCache(".llmrg-cache")                       # one SQLite file in that folder
    model = ctx.identity("vlm")                             # methods.identity.role_identity: weights sha256 ...
    key = cache.key(image_sha, box, model, prompt_sha)
    value = cache.get("captions", key)                      # None on a miss
    cache.put("captions", key, "a silver sedan facing left", role="vlm", identity=model)
    cache.stats()                                           # {"captions": {"hits": 3, "misses": 5}}

    cache_listing(".llmrg-cache")     # entries by role and identity: count, bytes, last used (``cache ls``)
    prune_cache(".llmrg-cache", role="detector", older_than_days=30)    # ``cache prune``

The SQLite file is created on first use. Values are JSON. SQLite commits each write, so a run killed at any point leaves a usable cache;
several processes may share one folder. ``DiskCache(None)`` keeps nothing (every get misses) but
still counts, so the summary reports the calls a cache would have saved.

Each entry records the role that wrote it and the short key of the model identity in its cache
key (:func:`methods.identity.identity_key`); the ``identities`` table keeps each identity's record,
so the cache can be listed and pruned by model. A cache written before entries carried their
identity (table ``cache``, keyed by the detector's name alone) is never read: ``cache ls`` counts
it and ``cache prune --all`` removes it.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from methods.identity import identity_key

DB_NAME = "cache.sqlite"
BUSY_SECONDS = 30  # how long an open or a write waits for another process's lock
OLD_TABLE = "cache"  # entries keyed without the model identity (before identity records): never read
SCHEMA = (
    "CREATE TABLE IF NOT EXISTS entries (kind TEXT, key TEXT, value TEXT, role TEXT, identity TEXT, "
    "size INTEGER, created REAL, last_used REAL, PRIMARY KEY (kind, key))",
    "CREATE TABLE IF NOT EXISTS identities (identity TEXT PRIMARY KEY, role TEXT, record TEXT)",
)


class DiskCache:
    """Thread-safe JSON values in SQLite, with hit/miss counts per kind."""

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)
        self._lock = threading.Lock()
        self._counts: dict[str, dict[str, int]] = {}
        self._db: sqlite3.Connection | None = None
        self._known_identities: set[str] = set()
        self._touched: set[tuple[str, str]] = set()  # hits whose last_used is not yet written

    def _connect(self) -> sqlite3.Connection | None:
        """The database, opened (and the folder created) on first use, so unused caches leave no trace."""
        if self._db is None and self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._db = _open(self.folder / DB_NAME)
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
                row = db.execute("SELECT value FROM entries WHERE kind = ? AND key = ?", (kind, key)).fetchone()
            self._count(kind, row is not None)
            if row is None:
                return None
            self._touched.add((kind, key))
            return json.loads(row[0])

    def put(
        self, kind: str, key: str, value: Any, *, role: str | None = None, identity: Mapping[str, Any] | None = None
    ) -> None:
        """Store ``value`` (JSON-serialisable), noting the ``role`` and model ``identity`` it came from, and commit."""
        if self.folder is None:
            return
        text = json.dumps(value)
        ident = None if identity is None else identity_key(identity)
        with self._lock:
            db = self._connect()
            if db is None:  # pragma: no cover - folder is set, so _connect opened it
                return
            stamp = time.time()
            if ident is not None and ident not in self._known_identities:
                db.execute(
                    "INSERT OR IGNORE INTO identities (identity, role, record) VALUES (?, ?, ?)",
                    (ident, role, json.dumps(dict(identity or {}), sort_keys=True, default=str)),
                )
                self._known_identities.add(ident)
            db.execute(
                "INSERT OR REPLACE INTO entries (kind, key, value, role, identity, size, created, last_used) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (kind, key, text, role, ident, len(text.encode()), stamp, stamp),
            )
            self._write_touched(db, stamp)
            db.commit()

    def _write_touched(self, db: sqlite3.Connection, stamp: float) -> None:
        """Write the hits' ``last_used`` (with the next commit: one write per batch, not per hit)."""
        if self._touched:
            db.executemany(
                "UPDATE entries SET last_used = ? WHERE kind = ? AND key = ?",
                [(stamp, kind, key) for kind, key in self._touched],
            )
            self._touched.clear()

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
        """Write the hits' last-used times and close the database."""
        with self._lock:
            if self._db is not None:
                if self._touched:
                    self._write_touched(self._db, time.time())
                    self._db.commit()
                self._db.close()
                self._db = None


def _open(path: Path) -> sqlite3.Connection:
    db = sqlite3.connect(path, check_same_thread=False, timeout=BUSY_SECONDS)
    _use_wal(db)
    for statement in SCHEMA:
        db.execute(statement)
    db.commit()
    return db


def _use_wal(db: sqlite3.Connection) -> None:
    """Put the database in WAL mode (it stays so in the file), waiting as long as for any other lock.

    SQLite does not wait on the busy timeout for this change when another process is opening the
    same new file at that moment: it answers "database is locked" at once (Ray workers sharing a cache
    folder: 11 of 480 simultaneous opens by 8 processes). The change is asked again until it is made
    or ``BUSY_SECONDS`` have passed."""
    deadline = time.monotonic() + BUSY_SECONDS
    while True:
        try:
            db.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as error:
            if "locked" not in str(error) or time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def _existing(folder: str | Path) -> sqlite3.Connection:
    """The cache database of ``folder`` (one line if there is none)."""
    path = Path(folder) / DB_NAME
    if not path.is_file():
        raise InputError(folder, f"no cache here ({DB_NAME} not found): give the folder with --cache-dir")
    try:
        return _open(path)
    except sqlite3.DatabaseError as error:
        raise InputError(path, f"not a cache database ({error})") from None


def _old_entries(db: sqlite3.Connection) -> int:
    found = db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (OLD_TABLE,)).fetchone()
    return 0 if found is None else int(db.execute(f"SELECT COUNT(*) FROM {OLD_TABLE}").fetchone()[0])


def cache_listing(folder: str | Path) -> dict[str, Any]:
    """The entries of the cache in ``folder``, one group per (role, kind, identity): ``{"groups": [{"role",
    "kind", "identity", "model" (the identity record), "entries", "bytes", "last_used" (ISO UTC)}, ...],
    "old_format_entries": n}`` (entries of a cache written before entries carried their identity)."""
    db = _existing(folder)
    try:
        records = {ident: (role, record) for ident, role, record in db.execute("SELECT * FROM identities")}
        rows = db.execute(
            "SELECT role, kind, identity, COUNT(*), SUM(size), MAX(last_used) FROM entries "
            "GROUP BY role, kind, identity ORDER BY role, kind, MAX(last_used) DESC"
        ).fetchall()
        old = _old_entries(db)
    finally:
        db.close()
    groups = []
    for role, kind, ident, count, size, last_used in rows:
        record = records.get(ident, (None, None))[1]
        groups.append(
            {
                "role": role,
                "kind": kind,
                "identity": ident,
                "model": None if record is None else json.loads(record),
                "entries": int(count),
                "bytes": int(size or 0),
                "last_used": _iso(last_used),
            }
        )
    return {"folder": str(folder), "groups": groups, "old_format_entries": old}


def prune_cache(
    folder: str | Path,
    *,
    role: str | None = None,
    older_than_days: float | None = None,
    identity: str | None = None,
    everything: bool = False,
) -> dict[str, int]:
    """Delete the entries that match every filter given (``role``, last used more than
    ``older_than_days`` ago, ``identity`` key), or all of them (and the old-format table) with
    ``everything=True``. Returns ``{"entries": removed, "bytes": their size}``."""
    if everything == any(value is not None for value in (role, older_than_days, identity)):
        raise InputError(None, "cache prune: give --all, or at least one of --role, --older-than, --identity")
    if older_than_days is not None and older_than_days < 0:
        raise InputError(None, f"cache prune: --older-than must be >= 0 days, got {older_than_days:g}")
    where: list[str] = []
    params: list[str | float] = []
    if role is not None:
        where.append("role = ?")
        params.append(role)
    if identity is not None:
        where.append("identity = ?")
        params.append(identity)
    if older_than_days is not None:
        where.append("last_used < ?")
        params.append(time.time() - older_than_days * 86400.0)
    condition = " WHERE " + " AND ".join(where) if where else ""
    db = _existing(folder)
    try:
        count, size = db.execute(f"SELECT COUNT(*), SUM(size) FROM entries{condition}", params).fetchone()  # noqa: S608
        old = _old_entries(db) if everything else 0
        db.execute(f"DELETE FROM entries{condition}", params)  # noqa: S608 - the conditions are fixed strings
        db.execute("DELETE FROM identities WHERE identity NOT IN (SELECT DISTINCT identity FROM entries)")
        if everything:
            db.execute(f"DROP TABLE IF EXISTS {OLD_TABLE}")
        db.commit()
        db.execute("VACUUM")
    finally:
        db.close()
    return {"entries": int(count) + old, "bytes": int(size or 0)}


def _iso(stamp: float | None) -> str | None:
    if stamp is None:
        return None
    import datetime as _dt

    return _dt.datetime.fromtimestamp(float(stamp), _dt.timezone.utc).isoformat(timespec="seconds")


def identity_summary(record: Mapping[str, Any] | None) -> str:
    """A model identity on a few words: its name and what tells it apart (weights sha256 prefix,
    served model and fingerprint), for ``cache ls``."""
    if not record:
        return "unknown"
    parts = [str(record.get("name"))]
    if record.get("weights_sha256"):
        parts.append(f"weights {str(record['weights_sha256'])[:12]}")
    if record.get("served_model"):
        parts.append(f"served {record['served_model']}")
    if record.get("system_fingerprint"):
        parts.append(f"fingerprint {record['system_fingerprint']}")
    return ", ".join(parts)
