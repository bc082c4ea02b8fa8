"""Submissions: accepting an upload under the limits, a team's view of its own, asking to publish.

    sub_id = accept(engine, settings, team, upload, client="10.0.0.5")   # Refused(429/400) or the new id
    views(engine, settings, team)                                        # the team's submissions, newest first
    view(engine, settings, team, sub_id)                                 # Refused(404) for another team's id
    request_publish(engine, settings, team, sub_id, client, publish=True)

A submission row and its score job are written in one transaction together with the quota
check (SQLite: ``BEGIN IMMEDIATE``; PostgreSQL: the team's row held ``FOR UPDATE``), so
concurrent uploads of one team are counted one after the other.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from leaderboard.serve import audit_log
from leaderboard.serve.db import begin, is_postgresql, jobs, submissions, teams
from leaderboard.serve.hidden import public_result
from leaderboard.serve.limits import seconds_to_midnight, submissions_today
from leaderboard.serve.queue import enqueue
from leaderboard.serve.settings import ServeSettings
from leaderboard.serve.uploads import Upload

MAX_METHOD = 100


class Refused(Exception):
    """A request the server refuses: an HTTP status, one line, and headers (Retry-After)."""

    def __init__(self, status: int, message: str, headers: Mapping[str, str] | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.headers = dict(headers or {})


def known_splits(data: Path) -> list[str]:
    """The split names of the prepared files under ``data`` (a prepared file's stem; ``data`` may be a file)."""
    if data.is_file():
        return [data.stem]
    return sorted({p.stem for p in [*data.glob("*.parquet"), *data.glob("*/*.parquet")]})


def check_split(settings: ServeSettings, split: str) -> None:
    """Refused 400 naming the splits this server scores, unless ``split`` is one (the path is never said)."""
    splits = known_splits(settings.data)
    if split not in splits:
        raise Refused(400, f"unknown split {split!r} (this server scores: {', '.join(splits) or 'none'})")


def data_file(settings: ServeSettings, split: str) -> Path:
    """The prepared file of ``split`` (Refused 400 for an unknown split or one the data folder cannot resolve)."""
    from llmrg_data.api import resolve_split_path
    from llmrg_data.errors import InputError

    check_split(settings, split)
    try:
        return resolve_split_path(settings.data, split, None)
    except InputError as error:
        raise Refused(400, f"split {split!r}: {error.message.replace(str(settings.data), 'the data folder')}") from None


def _text(fields: Mapping[str, str], key: str) -> str:
    return " ".join((fields.get(key) or "").split())


def check_fields(settings: ServeSettings, fields: Mapping[str, str]) -> dict[str, Any]:
    """The submission's method, split and links from the form fields (Refused 400 naming the bad one)."""
    from leaderboard.escape import safe_url

    method = _text(fields, "method")
    if not method:
        raise Refused(400, "the form field 'method' (the method name shown on the board) is missing or empty")
    if len(method) > MAX_METHOD:
        raise Refused(400, f"the method name is longer than {MAX_METHOD} characters")
    split = _text(fields, "split")
    if not split:
        raise Refused(400, "the form field 'split' (the split the predictions are for) is missing or empty")
    check_split(settings, split)  # (the worker resolves its file, and fails the job with a line if it cannot)
    out: dict[str, Any] = {"method": method, "split": split}
    for key in ("paper_url", "code_url"):
        value = _text(fields, key)
        if value and (len(value) > 500 or safe_url(value) is None):
            raise Refused(400, f"{key} must be an absolute http(s) URL of at most 500 characters")
        out[key] = value or None
    return out


def accept(engine: sa.Engine, settings: ServeSettings, team: Mapping[str, Any], upload: Upload, client: str) -> int:
    """Record an upload as a submission with its score job (the part file kept), or Refused (file removed)."""
    stored: str | None = None
    try:
        described = check_fields(settings, upload.fields)
        if upload.size == 0:
            raise Refused(400, f"{upload.file_name} is empty")
        now = time.time()
        with begin(engine) as conn:
            if is_postgresql(conn):
                conn.execute(sa.select(teams.c.id).where(teams.c.id == team["id"]).with_for_update())
            limit = team["daily_limit"] if team["daily_limit"] is not None else settings.daily_limit
            used = submissions_today(conn, team["id"], described["split"], now)
            if used >= limit:
                retry = seconds_to_midnight(now)
                raise Refused(
                    429,
                    f"team {team['name']!r} has used its {limit} submission(s) on {described['split']} today "
                    f"(UTC): try again in {retry} s",
                    {"Retry-After": str(retry)},
                )
            stored = upload.keep(settings.uploads)
            result = conn.execute(
                submissions.insert().values(
                    team_id=team["id"],
                    original_name=upload.file_name,
                    stored_name=stored,
                    sha256=upload.sha256,
                    size=upload.size,
                    client=client,
                    state="queued",
                    created_at=now,
                    published=False,
                    **described,
                )
            )
            assert result.inserted_primary_key is not None
            sub_id = int(result.inserted_primary_key[0])
            enqueue(conn, "score", sub_id, team["id"])
            audit_log.record(
                conn, team["name"], "submit", f"submission {sub_id}", client, f"{described['split']} {upload.sha256}"
            )
    except BaseException:
        if stored is not None:  # renamed, but the transaction (or its commit) failed: no row names it
            (settings.uploads / stored).unlink(missing_ok=True)
        raise
    finally:
        upload.discard()
    return sub_id


def _pending_publish(conn: sa.Connection, ids: list[int]) -> dict[int, str]:
    if not ids:
        return {}
    rows = conn.execute(
        sa.select(jobs.c.submission_id, jobs.c.kind, jobs.c.state, jobs.c.error)
        .where(jobs.c.submission_id.in_(ids), jobs.c.kind != "score")
        .order_by(jobs.c.id)
    ).all()
    out: dict[int, str] = {}
    for row in rows:  # the newest publish/unpublish job of each submission says where it stands
        out[row.submission_id] = f"{row.kind} {row.state}" + (f": {row.error}" if row.error else "")
    return out


def _view(row: Any, team_name: str, settings: ServeSettings, publish_job: str | None) -> dict[str, Any]:
    result = None
    if row.state == "done" and row.result_json:
        names = {str(settings.uploads / row.stored_name): row.original_name}
        result = public_result(json.loads(row.result_json), row.split in settings.hidden, settings.min_bucket, names)
    return {
        "id": row.id,
        "team": team_name,
        "method": row.method,
        "split": row.split,
        "paper_url": row.paper_url,
        "code_url": row.code_url,
        "file_name": row.original_name,
        "sha256": row.sha256,
        "size": row.size,
        "state": row.state,
        "created_at": row.created_at,
        "scored_at": row.scored_at,
        "published": bool(row.published),
        "entry_id": row.entry_id,
        "publish_job": publish_job,
        "error": row.error,
        "result": result,
    }


def _select(team: Mapping[str, Any]) -> sa.Select[Any]:
    query = sa.select(submissions, teams.c.name.label("team_name")).join(teams, teams.c.id == submissions.c.team_id)
    return query if team.get("is_admin") else query.where(submissions.c.team_id == team["id"])


def views(
    engine: sa.Engine, settings: ServeSettings, team: Mapping[str, Any], limit: int = 200
) -> list[dict[str, Any]]:
    """The team's submissions (an admin: everyone's), newest first."""
    with engine.connect() as conn:
        rows = conn.execute(_select(team).order_by(submissions.c.id.desc()).limit(limit)).all()
        pending = _pending_publish(conn, [row.id for row in rows])
    return [_view(row, row.team_name, settings, pending.get(row.id)) for row in rows]


def view(engine: sa.Engine, settings: ServeSettings, team: Mapping[str, Any], sub_id: int) -> dict[str, Any]:
    """One of the team's submissions; another team's id is the same 404 as an unknown one."""
    with engine.connect() as conn:
        row = conn.execute(_select(team).where(submissions.c.id == sub_id)).first()
        if row is None:
            raise Refused(404, f"no submission {sub_id} of this team")
        pending = _pending_publish(conn, [row.id])
    return _view(row, row.team_name, settings, pending.get(row.id))


def request_publish(
    engine: sa.Engine,
    settings: ServeSettings,
    team: Mapping[str, Any],
    sub_id: int,
    client: str | None,
    publish: bool = True,
) -> dict[str, Any]:
    """Queue a publish (or unpublish) job for a done submission; a repeated request queues nothing new."""
    kind = "publish" if publish else "unpublish"
    with begin(engine) as conn:
        row = conn.execute(_select(team).where(submissions.c.id == sub_id)).first()
        if row is None:
            raise Refused(404, f"no submission {sub_id} of this team")
        if not team.get("is_admin") and not settings.team_publish:
            raise Refused(403, "on this board only the admin publishes")
        if row.state != "done":
            raise Refused(409, f"submission {sub_id} is {row.state}: only a scored submission can be {kind}ed")
        open_job = conn.execute(
            sa.select(jobs.c.kind)
            .where(jobs.c.submission_id == sub_id, jobs.c.kind != "score", jobs.c.state.in_(("queued", "running")))
            .order_by(jobs.c.id.desc())
        ).first()
        if (open_job is None and bool(row.published) != publish) or (open_job is not None and open_job.kind != kind):
            enqueue(conn, kind, sub_id, row.team_id)
            audit_log.record(conn, str(team["name"]), kind, f"submission {sub_id}", client)
    return view(engine, settings, team, sub_id)
