"""The job queue on the ``jobs`` table: enqueue, claim with a lease, finish once.

    enqueue(conn, "score", submission_id, team_id)
    job = claim(engine, worker="host:1234", lease=120)    # None when nothing is ready
    finish(conn, job)                                      # False: the lease was lost, the result is dropped

A claim takes the oldest queued job (or one whose lease ran out: a killed worker's) of a team
that has fewer than ``team_jobs`` jobs running, and stamps it with the worker and a lease. On
PostgreSQL the candidate row is locked with ``FOR UPDATE SKIP LOCKED``; on SQLite the whole
claim is one ``BEGIN IMMEDIATE`` transaction. A job is finished only by the worker and attempt
that hold it, so a job taken again after its lease ran out is stored exactly once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import sqlalchemy as sa

from leaderboard.serve.db import begin, is_postgresql, jobs

KINDS = ("score", "publish", "unpublish")


@dataclass(frozen=True)
class Job:
    """A claimed job: which one, for what, and the attempt that holds it."""

    id: int
    kind: str
    submission_id: int
    team_id: int
    worker: str
    attempt: int


def enqueue(conn: sa.Connection, kind: str, submission_id: int, team_id: int) -> int:
    """Add a queued job; returns its id."""
    if kind not in KINDS:
        raise ValueError(f"unknown job kind {kind!r}")
    result = conn.execute(
        jobs.insert().values(
            kind=kind,
            submission_id=submission_id,
            team_id=team_id,
            state="queued",
            attempts=0,
            created_at=time.time(),
        )
    )
    assert result.inserted_primary_key is not None
    return int(result.inserted_primary_key[0])


def _ready(now: float, team_jobs: int) -> sa.ColumnElement[bool]:
    """Queued or lease-expired jobs of teams below their running-jobs limit."""
    running = jobs.alias("running")
    busy = (
        sa.select(running.c.team_id)
        .where(running.c.state == "running", running.c.lease_until >= now, running.c.kind == "score")
        .group_by(running.c.team_id)
        .having(sa.func.count() >= team_jobs)
    )
    takeable = sa.or_(jobs.c.state == "queued", sa.and_(jobs.c.state == "running", jobs.c.lease_until < now))
    # publishing is never held back by a team's scoring
    return sa.and_(takeable, sa.or_(jobs.c.kind != "score", jobs.c.team_id.not_in(busy)))


def claim(engine: sa.Engine, worker: str, lease: float, team_jobs: int = 1) -> Job | None:
    """Take the next ready job for ``lease`` seconds, or None."""
    now = time.time()
    with begin(engine) as conn:
        candidate = sa.select(jobs.c.id).where(_ready(now, team_jobs)).order_by(jobs.c.id).limit(1)
        if is_postgresql(conn):
            candidate = candidate.with_for_update(skip_locked=True, of=jobs)
        job_id = conn.execute(candidate).scalar()
        if job_id is None:
            return None
        row = conn.execute(
            jobs.update()
            .where(jobs.c.id == job_id)
            .values(
                state="running", worker=worker, lease_until=now + lease, started_at=now, attempts=jobs.c.attempts + 1
            )
            .returning(jobs.c.id, jobs.c.kind, jobs.c.submission_id, jobs.c.team_id, jobs.c.attempts)
        ).one()
    return Job(row.id, row.kind, row.submission_id, row.team_id, worker, row.attempts)


def _held(job: Job) -> sa.ColumnElement[bool]:
    return sa.and_(
        jobs.c.id == job.id, jobs.c.state == "running", jobs.c.worker == job.worker, jobs.c.attempts == job.attempt
    )


def finish(conn: sa.Connection, job: Job, error: str | None = None) -> bool:
    """Mark the job done (or failed with ``error``) if this worker's attempt still holds it."""
    result = conn.execute(
        jobs.update()
        .where(_held(job))
        .values(state="failed" if error else "done", finished_at=time.time(), error=error, lease_until=None)
    )
    return result.rowcount == 1


def still_held(conn: sa.Connection, job: Job) -> bool:
    """Whether this attempt still holds the job (for a transaction that stores its result first)."""
    query = sa.select(jobs.c.id).where(_held(job))
    if is_postgresql(conn):
        query = query.with_for_update()
    return conn.execute(query).first() is not None
