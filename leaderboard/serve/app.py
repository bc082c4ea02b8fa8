"""The ASGI application: the JSON API (documented at ``/openapi.json``), the board page and the form.

    app = create_app(settings)          # an engine opened on settings.db_url (refused if not migrated)
    uvicorn.run(app, host="127.0.0.1", port=8000)

Routes: ``GET /`` (the board page the leaderboard renders), ``GET /api/leaderboard`` (its
``leaderboard.json``), ``POST /api/submissions`` (multipart: ``file``, ``method``, ``split``,
``paper_url``, ``code_url``), ``GET /api/submissions``, ``GET /api/submissions/{id}``,
``POST /api/submissions/{id}/publish``; the form pages are :mod:`leaderboard.serve.page`.
Every refusal is ``{"detail": "one line"}``; a wrong, missing, malformed or revoked token is
the same 401.
"""

from __future__ import annotations

import time
from typing import Any

import sqlalchemy as sa
from fastapi import Depends, FastAPI, HTTPException, Request
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool

from leaderboard.serve import submissions as subs
from leaderboard.serve.db import open_database
from leaderboard.serve.limits import AuthFailures
from leaderboard.serve.settings import ServeSettings
from leaderboard.serve.tokens import authenticate, bearer
from leaderboard.serve.uploads import UploadError, receive_upload, remove_stale_parts

SUBMISSION_ID = PathParam(ge=1, le=2**53, description="The submission's id.")  # a database integer, never overflowing
UNAUTHORIZED = "missing, malformed, revoked or unknown token"
SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}


class ErrorOut(BaseModel):
    """Every refusal: one line."""

    detail: str


class SubmissionOut(BaseModel):
    """A submission as its team sees it; ``result`` is the scorer's report (a hidden split: aggregates only)."""

    id: int
    team: str
    method: str
    split: str
    paper_url: str | None
    code_url: str | None
    file_name: str
    sha256: str
    size: int
    state: str
    created_at: float
    scored_at: float | None
    published: bool
    entry_id: str | None
    publish_job: str | None
    error: str | None
    result: dict[str, Any] | None


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    return {code: {"model": ErrorOut} for code in codes}


UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file", "method", "split"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "method": {"type": "string", "maxLength": subs.MAX_METHOD},
                        "split": {"type": "string"},
                        "paper_url": {"type": "string"},
                        "code_url": {"type": "string"},
                    },
                }
            }
        },
    }
}


def client_address(request: Request) -> str:
    """The client's address (behind a trusted proxy: uvicorn's --forwarded-allow-ips sets it from X-Forwarded-For)."""
    return request.client.host if request.client else "unknown"


def create_app(settings: ServeSettings, engine: sa.Engine | None = None) -> FastAPI:
    """The application for ``settings`` (the board is created if absent; its page is built)."""
    from leaderboard.registry import init_board
    from leaderboard.serve.page import add_page_routes
    from leaderboard.serve.worker import board_lock, build_page

    engine = engine or open_database(settings.db_url)
    settings.uploads.mkdir(parents=True, exist_ok=True)
    stale_parts = remove_stale_parts(settings.uploads)
    with board_lock(settings):
        if not (settings.board / "board.json").exists():
            init_board(settings.board)
        build_page(settings)  # the board as it is now (an admin may have changed it while the server was down)
    failures = AuthFailures(settings.auth_failures, settings.auth_window_seconds)
    app = FastAPI(
        title="llmrg-data evaluation server",
        version="1",
        description="Upload predictions, get them scored against hidden labels, publish to the board.",
        docs_url=None,  # FastAPI's docs pages load scripts from a CDN; the schema is at /openapi.json
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.stale_parts = stale_parts

    @app.exception_handler(subs.Refused)
    async def _refused(_request: Request, error: subs.Refused) -> JSONResponse:
        return JSONResponse({"detail": error.message}, status_code=error.status, headers=error.headers)

    @app.exception_handler(UploadError)
    async def _upload_error(_request: Request, error: UploadError) -> JSONResponse:
        return JSONResponse({"detail": error.message}, status_code=error.status)

    @app.middleware("http")
    async def _headers(request: Request, call_next: Any) -> Response:
        response: Response = await call_next(request)
        for key, value in SECURITY_HEADERS.items():
            response.headers.setdefault(key, value)
        return response

    def team_for(token: str, address: str) -> dict[str, Any]:
        """The authenticated team, or 401 (429 once the address failed too often)."""
        now = time.time()
        retry = failures.retry_after(address, now)
        if retry is not None:
            raise subs.Refused(
                429, f"too many failed authentications from {address}: retry in {retry} s", {"Retry-After": str(retry)}
            )
        with engine.connect() as conn:
            team = authenticate(conn, token)
        if team is None:
            failures.record(address, now)
            raise subs.Refused(401, UNAUTHORIZED, {"WWW-Authenticate": "Bearer"})
        return team

    def api_team(request: Request) -> dict[str, Any]:
        return team_for(bearer(request.headers.get("authorization")), client_address(request))

    app.state.team_for = team_for

    @app.get("/api/leaderboard", responses=_errors(503), summary="The published entries (leaderboard.json)")
    def leaderboard() -> dict[str, Any]:
        """The numbers of the board's tables, the same keys as the built ``leaderboard.json``."""
        import json

        path = settings.site / "leaderboard.json"
        if not path.is_file():
            raise HTTPException(503, "the board page is not built yet")
        return dict(json.loads(path.read_text(encoding="utf-8")))

    @app.post(
        "/api/submissions",
        status_code=202,
        response_model=SubmissionOut,
        responses=_errors(400, 401, 413, 415, 429),
        openapi_extra=UPLOAD_BODY,
        summary="Upload a predictions file to be scored",
    )
    async def upload(request: Request) -> dict[str, Any]:
        """Stream the file to disk (size limit), record it with its sha256 and queue it for scoring."""
        team = await run_in_threadpool(api_team, request)
        received = await receive_upload(request, settings.uploads, settings.max_upload_bytes)
        sub_id = await run_in_threadpool(subs.accept, engine, settings, team, received, client_address(request))
        return await run_in_threadpool(subs.view, engine, settings, team, sub_id)

    @app.get(
        "/api/submissions",
        response_model=list[SubmissionOut],
        responses=_errors(401, 429),
        summary="The team's own submissions",
    )
    def list_submissions(team: dict[str, Any] = Depends(api_team)) -> list[dict[str, Any]]:
        """The team's submissions, newest first (an admin token: everyone's)."""
        return subs.views(engine, settings, team)

    @app.get(
        "/api/submissions/{submission_id}",
        response_model=SubmissionOut,
        responses=_errors(401, 404, 429),
        summary="One submission: queued, scoring, done (with its result) or failed (with the scorer's line)",
    )
    def get_submission(submission_id: int = SUBMISSION_ID, team: dict[str, Any] = Depends(api_team)) -> dict[str, Any]:
        """One of the team's submissions."""
        return subs.view(engine, settings, team, submission_id)

    @app.post(
        "/api/submissions/{submission_id}/publish",
        status_code=202,
        response_model=SubmissionOut,
        responses=_errors(401, 403, 404, 409, 429),
        summary="Publish a scored submission on the board",
    )
    def publish(
        request: Request, submission_id: int = SUBMISSION_ID, team: dict[str, Any] = Depends(api_team)
    ) -> dict[str, Any]:
        """Queue the submission for the board (the worker adds it and rebuilds the page)."""
        return subs.request_publish(engine, settings, team, submission_id, client_address(request))

    add_page_routes(app, settings, engine)
    return app
