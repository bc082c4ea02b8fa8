"""The worker: takes jobs from the queue and scores (or publishes) them, one at a time.

    run_worker(settings, engine, worker="host:1234")     # until stopped; once=True: until the queue is empty
    handle(settings, engine, job)                        # one claimed job

A score job runs :func:`leaderboard.evaluator_calls.score` (``evaluators.score_predictions`` under the
board's rule, bootstrap and seed: exactly what ``leaderboard add`` runs) on the upload and the
prepared split, which only this process reads. The result (or the scorer's one line, with the
server's paths replaced) is stored in the same transaction that marks the job done, and only if
this attempt still holds the job: a worker killed mid-job leaves it to the next claim after the
lease, and a late finish of a lost lease is dropped. A publish job adds the submission to the
board as ``leaderboard add`` does (entry id ``METHOD-sID``, replaced if present, so a repeated
publish never makes two entries) and rebuilds the page, under a lock on the board.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import json
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import sqlalchemy as sa

from leaderboard.serve import audit_log
from leaderboard.serve.db import begin, submissions, teams
from leaderboard.serve.hidden import scrub
from leaderboard.serve.queue import Job, claim, finish, still_held
from leaderboard.serve.settings import ServeSettings

INTERNAL = "the worker stopped on an internal error (the server's log has the details)"
Say = Callable[[str], None]


def default_worker_id() -> str:
    """``HOST:PID``."""
    return f"{socket.gethostname()}:{os.getpid()}"


@contextlib.contextmanager
def board_lock(settings: ServeSettings) -> Iterator[None]:
    """Hold an exclusive lock on the board (every writer of the board and its page takes it)."""
    settings.store.mkdir(parents=True, exist_ok=True)
    with open(settings.store / "board.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def build_page(settings: ServeSettings) -> None:
    """Rebuild the board's page and tables into ``STORE/site`` (what ``leaderboard build`` writes)."""
    from leaderboard.site import build

    build(settings.board, settings.site)


def _submission(engine: sa.Engine, sub_id: int) -> Any:
    with engine.connect() as conn:
        return conn.execute(
            sa.select(submissions, teams.c.name.label("team_name"))
            .join(teams, teams.c.id == submissions.c.team_id)
            .where(submissions.c.id == sub_id)
        ).one()


def server_paths(settings: ServeSettings, row: Any) -> dict[str, str]:
    """The server's paths a message may hold -> what a team may read: its file's name, data file names."""
    return {
        str(settings.uploads / row.stored_name): row.original_name,
        str(settings.data) + os.sep: "",
        str(settings.data): "the data folder",
        str(settings.board) + os.sep: "",
        str(settings.store) + os.sep: "",
    }


def _score(settings: ServeSettings, row: Any) -> tuple[dict[str, Any] | None, str | None]:
    """(report, None) or (None, the scorer's line with the server's paths replaced)."""
    from leaderboard.board import read_config
    from leaderboard.evaluator_calls import score
    from leaderboard.records import BOARD_FILE
    from leaderboard.serve.submissions import Refused, data_file
    from llmrg_data.errors import InputError

    upload = settings.uploads / row.stored_name
    names = server_paths(settings, row)
    try:
        data = data_file(settings, row.split)
        return score(upload, data, read_config(settings.board / BOARD_FILE)), None
    except Refused as refused:
        return None, refused.message
    except InputError as error:
        return None, scrub(error.line(), names)


def _score_job(settings: ServeSettings, engine: sa.Engine, job: Job) -> str:
    row = _submission(engine, job.submission_id)
    with begin(engine) as conn:
        if not still_held(conn, job):
            return "lease lost before scoring"
        conn.execute(submissions.update().where(submissions.c.id == row.id).values(state="scoring"))
    report, error = _score(settings, row)
    with begin(engine) as conn:
        if not still_held(conn, job):  # the lease ran out and another worker took the job: drop this result
            return "lease lost: result dropped"
        values: dict[str, Any] = {"scored_at": time.time()}
        if report is not None:
            values.update(state="done", result_json=json.dumps(report, allow_nan=False), error=None)
        else:
            values.update(state="failed", error=error)
        conn.execute(submissions.update().where(submissions.c.id == row.id).values(**values))
        finish(conn, job)
        audit_log.record(conn, "worker", "scored", f"submission {row.id}", job.worker, values["state"])
    return str(values["state"])


def entry_id_of(row: Any) -> str:
    """The board entry id of a submission: its method's slug and its id (``llm-rg-s12``)."""
    from leaderboard.board import slugify

    return f"{slugify(row.method)[:60].strip('-')}-s{row.id}"


def _publish_job(settings: ServeSettings, engine: sa.Engine, job: Job) -> str:
    from leaderboard.registry import add, remove
    from leaderboard.serve.submissions import data_file
    from llmrg_data.errors import InputError

    row = _submission(engine, job.submission_id)
    entry_id = row.entry_id or entry_id_of(row)
    upload = settings.uploads / row.stored_name
    names = server_paths(settings, row)
    error = None
    try:
        with board_lock(settings):
            if job.kind == "publish":
                add(
                    settings.board,
                    upload,
                    [data_file(settings, row.split)],
                    row.method,
                    entry_id=entry_id,
                    team=row.team_name,
                    paper_url=row.paper_url,
                    code_url=row.code_url,
                    date=dt.datetime.fromtimestamp(row.created_at, dt.timezone.utc).date().isoformat(),
                    replace=True,
                )
            elif (settings.board / "entries" / entry_id).is_dir():
                remove(settings.board, entry_id)
            build_page(settings)
    except InputError as failure:
        error = scrub(failure.line(), names)
    with begin(engine) as conn:
        if not still_held(conn, job):
            return "lease lost"
        if error is None:
            conn.execute(
                submissions.update()
                .where(submissions.c.id == row.id)
                .values(published=job.kind == "publish", entry_id=entry_id if job.kind == "publish" else None)
            )
        finish(conn, job, error)
        audit_log.record(
            conn, "worker", f"{job.kind}ed" if error is None else f"{job.kind} failed", entry_id, job.worker
        )
    return "failed: " + error if error else "done"


def handle(settings: ServeSettings, engine: sa.Engine, job: Job) -> str:
    """Run one claimed job; returns what became of it. A bug fails the job with one line (traceback on stderr)."""
    try:
        if job.kind == "score":
            return _score_job(settings, engine, job)
        return _publish_job(settings, engine, job)
    except Exception:  # noqa: BLE001  (a bug must not stop the worker nor leave the job running forever)
        traceback.print_exc(file=sys.stderr)
        with begin(engine) as conn:
            if still_held(conn, job):
                if job.kind == "score":
                    conn.execute(
                        submissions.update()
                        .where(submissions.c.id == job.submission_id)
                        .values(state="failed", error=INTERNAL, scored_at=time.time())
                    )
                finish(conn, job, INTERNAL)
        return "failed: internal error"


def run_worker(
    settings: ServeSettings,
    engine: sa.Engine,
    worker: str | None = None,
    once: bool = False,
    poll_seconds: float = 0.1,
    say: Say | None = None,
) -> int:
    """Take and run jobs until stopped (``once``: until none is ready); returns how many were run."""
    worker = worker or default_worker_id()
    done = 0
    while True:
        job = claim(engine, worker, settings.lease_seconds, settings.team_jobs)
        if job is None:
            if once:
                return done
            time.sleep(poll_seconds)
            continue
        outcome = handle(settings, engine, job)
        done += 1
        if say is not None:
            say(f"job {job.id} ({job.kind} submission {job.submission_id}, attempt {job.attempt}): {outcome}")
