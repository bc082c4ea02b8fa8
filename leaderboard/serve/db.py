"""The server's database: its tables (SQLAlchemy Core), the engine, and the migration check.

    engine = open_database("sqlite:///board/.serve/serve.db")   # refuses a database not at the head revision
    upgrade_database(url)                                        # Alembic: create or migrate to the head
    with begin(engine) as conn: conn.execute(teams.insert()...)  # a write transaction (SQLite: BEGIN IMMEDIATE)

SQLite runs in WAL mode (``synchronous=NORMAL``) with a busy timeout, and every write transaction (:func:`begin`) starts
with ``BEGIN IMMEDIATE``, so a read-then-write (a limit check, then the insert) is never
interleaved with another writer; reads share the WAL snapshot. PostgreSQL runs the same statements; where a row must be held (a team's quota,
a job's claim) the code adds ``FOR UPDATE`` (``SKIP LOCKED`` for claims).

Tables: ``teams``, ``tokens`` (sha256 of each token, never the token), ``submissions`` (one per
accepted upload: file, sha256, split, state, result), ``jobs`` (the queue: score, publish,
unpublish, with a lease), ``audit`` (who did what, when, from where).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from llmrg_data.errors import InputError

metadata = sa.MetaData()

teams = sa.Table(
    "teams",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("name", sa.String(100), nullable=False, unique=True),
    sa.Column("is_admin", sa.Boolean, nullable=False, default=False),
    sa.Column("daily_limit", sa.Integer, nullable=True),  # None: the server's --daily-limit
    sa.Column("created_at", sa.Float, nullable=False),
)

tokens = sa.Table(
    "tokens",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("team_id", sa.Integer, sa.ForeignKey("teams.id"), nullable=False),
    sa.Column("token_hash", sa.String(64), nullable=False, unique=True),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("revoked_at", sa.Float, nullable=True),
)

submissions = sa.Table(
    "submissions",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("team_id", sa.Integer, sa.ForeignKey("teams.id"), nullable=False),
    sa.Column("split", sa.String(80), nullable=False),
    sa.Column("method", sa.String(100), nullable=False),
    sa.Column("paper_url", sa.String(500), nullable=True),
    sa.Column("code_url", sa.String(500), nullable=True),
    sa.Column("original_name", sa.String(255), nullable=False),
    sa.Column("stored_name", sa.String(255), nullable=False),
    sa.Column("sha256", sa.String(64), nullable=False),
    sa.Column("size", sa.BigInteger, nullable=False),
    sa.Column("client", sa.String(100), nullable=True),
    sa.Column("state", sa.String(16), nullable=False),  # queued, scoring, done, failed
    sa.Column("result_json", sa.Text, nullable=True),  # the scorer's full report (never returned as is)
    sa.Column("error", sa.Text, nullable=True),  # the scorer's one line
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("scored_at", sa.Float, nullable=True),
    sa.Column("published", sa.Boolean, nullable=False, default=False),
    sa.Column("entry_id", sa.String(80), nullable=True),
    sa.Index("ix_submissions_team_split_created", "team_id", "split", "created_at"),
)

jobs = sa.Table(
    "jobs",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("kind", sa.String(16), nullable=False),  # score, publish, unpublish
    sa.Column("submission_id", sa.Integer, sa.ForeignKey("submissions.id"), nullable=False),
    sa.Column("team_id", sa.Integer, sa.ForeignKey("teams.id"), nullable=False),
    sa.Column("state", sa.String(16), nullable=False),  # queued, running, done, failed
    sa.Column("worker", sa.String(100), nullable=True),
    sa.Column("lease_until", sa.Float, nullable=True),
    sa.Column("attempts", sa.Integer, nullable=False, default=0),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("started_at", sa.Float, nullable=True),  # the latest claim
    sa.Column("finished_at", sa.Float, nullable=True),
    sa.Column("error", sa.Text, nullable=True),
    sa.Index("ix_jobs_state_id", "state", "id"),
)

audit = sa.Table(
    "audit",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("at", sa.Float, nullable=False),
    sa.Column("actor", sa.String(100), nullable=False),  # a team name, or "admin (cli)"
    sa.Column("action", sa.String(40), nullable=False),
    sa.Column("target", sa.String(200), nullable=False),
    sa.Column("client", sa.String(100), nullable=True),
    sa.Column("detail", sa.Text, nullable=True),
)

MIGRATIONS = Path(__file__).with_name("migrations")
IMMEDIATE = "llmrg_sqlite_immediate"  # the execution option that makes a SQLite transaction BEGIN IMMEDIATE


def _alembic_config(url: str) -> Any:
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def head_revision() -> str:
    """The newest migration's revision id."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(_alembic_config("sqlite://")).get_current_head()
    assert head is not None  # the package ships its migrations
    return head


def current_revision(engine: sa.Engine) -> str | None:
    """The database's revision (None: never migrated)."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade_database(url: str, revision: str = "head") -> str:
    """Create or migrate the database at ``url`` to ``revision`` (Alembic); returns the revision reached."""
    from alembic import command

    _check_url(url)
    _make_sqlite_folder(url)
    command.upgrade(_alembic_config(url), revision)
    engine = make_engine(url)
    try:
        reached = current_revision(engine)
    finally:
        engine.dispose()
    return reached or "base"


def _check_url(url: str) -> None:
    if not url.startswith(("sqlite:", "postgresql:", "postgresql+psycopg:")):
        raise InputError(None, f"--db {_shown(url)} must be sqlite:///PATH or postgresql://USER@HOST/DB")


def _shown(url: str) -> str:
    """The URL without its password (for messages)."""
    try:
        return sa.make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001  (an unparseable URL is shown by its scheme only)
        return url.split(":", 1)[0] + ":..."


def _make_sqlite_folder(url: str) -> None:
    parsed = sa.make_url(url)
    if parsed.drivername.startswith("sqlite") and parsed.database and parsed.database != ":memory:":
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)


def _driver_url(url: str) -> str:
    """``postgresql://`` runs on psycopg 3 (the [serve] extra), not SQLAlchemy's default psycopg2."""
    return "postgresql+psycopg:" + url[len("postgresql:") :] if url.startswith("postgresql:") else url


def make_engine(url: str) -> sa.Engine:
    """An engine for ``url``: SQLite in WAL mode with BEGIN IMMEDIATE transactions, or PostgreSQL."""
    _check_url(url)
    engine = sa.create_engine(_driver_url(url))
    if engine.dialect.name == "sqlite":

        @sa.event.listens_for(engine, "connect")
        def _connect(dbapi_connection: Any, _record: Any) -> None:
            dbapi_connection.isolation_level = None  # SQLAlchemy, not pysqlite, starts the transactions
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            # WAL + NORMAL: a commit is not fsynced; a killed process loses nothing, a power cut may lose
            # the last commits (never corrupts). FULL fsyncs each upload's commit (10 ms here: 2x fewer uploads/s).
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.close()

        @sa.event.listens_for(engine, "begin")
        def _begin(conn: sa.Connection) -> None:
            # writers (begin() below) take the write lock up front; readers share the WAL snapshot
            conn.exec_driver_sql("BEGIN IMMEDIATE" if conn.get_execution_options().get(IMMEDIATE) else "BEGIN")

    return engine


def is_postgresql(conn: sa.Connection | sa.Engine) -> bool:
    """Whether the database is PostgreSQL (row locks with FOR UPDATE) rather than SQLite."""
    return conn.dialect.name == "postgresql"


def open_database(url: str) -> sa.Engine:
    """The engine of a database at the head revision; a new, empty database is created at the head first.

    A database that holds tables but is not at the head (an older release's, or never migrated)
    raises :class:`InputError` saying to run ``llmrg-data serve --upgrade-db``.
    """
    _check_url(url)
    _make_sqlite_folder(url)
    engine = make_engine(url)
    try:
        revision = current_revision(engine)
        head = head_revision()
        if revision == head:
            return engine
        if revision is None and not sa.inspect(engine).get_table_names():
            engine.dispose()
            upgrade_database(url)
            return make_engine(url)
    except sa.exc.OperationalError as error:
        engine.dispose()
        reason = str(error.orig).strip().splitlines()[0] if error.orig else str(error).splitlines()[0]
        raise InputError(None, f"cannot open the database {_shown(url)}: {reason}") from None
    engine.dispose()
    raise InputError(
        None,
        f"the database {_shown(url)} is at revision {revision or 'none'}, not {head}: "
        f"run `llmrg-data serve --db URL --upgrade-db` first (back it up before, docs/serving.md)",
    )


@contextmanager
def begin(engine: sa.Engine) -> Iterator[sa.Connection]:
    """One write transaction (SQLite: ``BEGIN IMMEDIATE``): committed on success, rolled back on any exception."""
    with engine.connect() as conn:
        conn = conn.execution_options(**{IMMEDIATE: True})
        with conn.begin():
            yield conn
