"""The pages: ``/`` (the board page the leaderboard renders) and ``/submit`` (a team's form and list).

The token is entered once on ``/submit`` and kept in an HttpOnly, SameSite=Strict cookie; every
form carries a CSRF token that must equal the (also HttpOnly, SameSite=Strict) ``llmrg_csrf``
cookie (double submit). Every text from a team (names, methods, file names, messages) goes
through :func:`leaderboard.escape.html_text`; the page sends a strict Content-Security-Policy
(no script at all) and refreshes itself while a submission is queued or scoring.
"""

from __future__ import annotations

import datetime as dt
import hmac
import secrets
from typing import Any

import sqlalchemy as sa
from fastapi import FastAPI, Request
from fastapi import Path as FastPath
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from leaderboard.escape import html_text as h
from leaderboard.escape import safe_url
from leaderboard.serve import submissions as subs
from leaderboard.serve.settings import ServeSettings
from leaderboard.serve.uploads import UploadError, receive_upload

TOKEN_COOKIE = "llmrg_token"
CSRF_COOKIE = "llmrg_csrf"
PAGE_CSP = (
    "default-src 'none'; style-src 'unsafe-inline'; img-src data:; form-action 'self'; "
    "base-uri 'none'; frame-ancestors 'none'"
)
BOARD_CSP_HEADER = "frame-ancestors 'none'"  # the page's own meta CSP stays as the leaderboard writes it
CSS = (
    "body{font:15px/1.45 system-ui,sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;color:#222}"
    "table{border-collapse:collapse;width:100%}td,th{border-bottom:1px solid #ddd;padding:.3rem .5rem;"
    "text-align:left;vertical-align:top}.failed{color:#a00}.done{color:#060}.msg{background:#fffbe6;"
    "padding:.5rem;border:1px solid #e6d97a}form.inline{display:inline}label{display:block;margin:.3rem 0}"
)


def _cookie(response: Response, key: str, value: str, secure: bool) -> None:
    response.set_cookie(key, value, httponly=True, samesite="strict", secure=secure, path="/")


def _html(body: str, refresh: bool = False) -> str:
    head = '<meta http-equiv="refresh" content="2">' if refresh else ""
    return (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>Submit</title>{head}'
        f'<link rel="icon" href="data:,"><style>{CSS}</style></head><body><main>{body}</main></body></html>'
    )


def _when(stamp: float | None) -> str:
    if stamp is None:
        return ""
    return dt.datetime.fromtimestamp(stamp, dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def _result_cell(sub: dict[str, Any]) -> str:
    if sub["state"] == "failed":
        return f'<span class="failed">{h(sub["error"] or "")}</span>'
    result = sub["result"]
    if not result:
        return ""
    ci = (result.get("ci95") or {}).get("acc@0.5") or [None, None]
    interval = "" if ci[0] is None else f" [{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]"
    return f"Acc@0.5 {100 * result['acc@0.5']:.2f} %{interval} (n={result['n']}, {h(result['rule'])})"


def render_submit(
    settings: ServeSettings, team: dict[str, Any], rows: list[dict[str, Any]], csrf: str, message: str
) -> str:
    """The form page of a signed-in team: the upload form and its submissions with their status."""
    from leaderboard.serve.submissions import known_splits

    hidden = set(settings.hidden)
    options = "".join(
        f'<option value="{h(s)}">{h(s)}{" (hidden labels)" if s in hidden else ""}</option>'
        for s in known_splits(settings.data)
    )
    field = f'<input type="hidden" name="csrf" value="{h(csrf)}">'
    parts = [
        f"<h1>Submissions of {h(team['name'])}</h1>",
        f'<p><a href="/">The board</a> · <form class="inline" method="post" action="/submit/logout">{field}'
        '<button type="submit">Sign out</button></form></p>',
    ]
    if message:
        parts.append(f'<p class="msg" id="message">{h(message)}</p>')
    parts.append(
        '<form method="post" action="/submit/upload" enctype="multipart/form-data" id="upload">'
        f"{field}<label>Predictions file (.jsonl, .json, .csv, .parquet) "
        '<input type="file" name="file" required></label>'
        '<label>Method name <input type="text" name="method" maxlength="100" required></label>'
        f'<label>Split <select name="split">{options}</select></label>'
        '<label>Paper URL (optional) <input type="url" name="paper_url"></label>'
        '<label>Code URL (optional) <input type="url" name="code_url"></label>'
        '<button type="submit">Upload</button></form>'
    )
    lines = []
    for sub in rows:
        action = ""
        if sub["state"] == "done" and not sub["published"] and not sub["publish_job"]:
            if settings.team_publish or team.get("is_admin"):
                action = (
                    f'<form class="inline" method="post" action="/submit/{sub["id"]}/publish">{field}'
                    f'<button type="submit" id="publish-{sub["id"]}">Publish</button></form>'
                )
        elif sub["published"]:
            action = "published"
        elif sub["publish_job"]:
            action = h(sub["publish_job"])
        links = " ".join(
            f'<a href="{h(url)}" rel="noopener noreferrer">{label}</a>'
            for label, url in (("paper", safe_url(sub["paper_url"])), ("code", safe_url(sub["code_url"])))
            if url
        )
        lines.append(
            f'<tr id="submission-{sub["id"]}"><td>{sub["id"]}</td><td>{h(sub["method"])} {links}</td>'
            f"<td>{h(sub['split'])}</td><td>{h(sub['file_name'])}</td><td>{_when(sub['created_at'])}</td>"
            f'<td class="state {h(sub["state"])}">{h(sub["state"])}</td><td>{_result_cell(sub)}</td><td>{action}</td></tr>'
        )
    parts.append(
        "<h2>Submissions</h2><table><thead><tr><th>id</th><th>method</th><th>split</th><th>file</th>"
        "<th>uploaded</th><th>status</th><th>result</th><th></th></tr></thead><tbody>"
        + "".join(lines)
        + "</tbody></table>"
    )
    pending = any(
        s["state"] in ("queued", "scoring") or (s["publish_job"] or "").endswith(("queued", "running")) for s in rows
    )
    return _html("".join(parts), refresh=pending)


def render_login(csrf: str, message: str) -> str:
    """The sign-in form (the token, once)."""
    note = f'<p class="msg" id="message">{h(message)}</p>' if message else ""
    return _html(
        f'<h1>Submit to the board</h1>{note}<form method="post" action="/submit/login" id="login">'
        f'<input type="hidden" name="csrf" value="{h(csrf)}">'
        '<label>Team token <input type="password" name="token" autocomplete="off" required></label>'
        '<button type="submit">Sign in</button></form><p><a href="/">The board</a></p>'
    )


def add_page_routes(app: FastAPI, settings: ServeSettings, engine: sa.Engine) -> None:
    """Add ``/`` and the ``/submit`` form routes (not part of the API schema)."""
    from starlette.concurrency import run_in_threadpool

    def page(html: str, status: int = 200, csrf: str | None = None, secure: bool = False) -> HTMLResponse:
        response = HTMLResponse(html, status_code=status, headers={"Content-Security-Policy": PAGE_CSP})
        if csrf is not None:
            _cookie(response, CSRF_COOKIE, csrf, secure)
        return response

    def back(message: str = "") -> RedirectResponse:
        from urllib.parse import quote

        return RedirectResponse("/submit" + (f"?message={quote(message)}" if message else ""), status_code=303)

    def csrf_ok(request: Request, presented: str | None) -> bool:
        held = request.cookies.get(CSRF_COOKIE) or ""
        return bool(held) and hmac.compare_digest(held.encode(), (presented or "").encode())

    def cookie_team(request: Request) -> dict[str, Any] | None:
        token = request.cookies.get(TOKEN_COOKIE)
        if not token:
            return None
        try:
            return dict(app.state.team_for(token, request.client.host if request.client else "unknown"))
        except subs.Refused:
            return None

    @app.get("/", include_in_schema=False)
    def board_page() -> Response:
        path = settings.site / "index.html"
        if not path.is_file():
            return page(_html("<p>The board page is not built yet.</p>"), 503)
        return HTMLResponse(path.read_text(encoding="utf-8"), headers={"Content-Security-Policy": BOARD_CSP_HEADER})

    @app.get("/submit", include_in_schema=False)
    def submit_page(request: Request, message: str = "") -> Response:
        csrf = request.cookies.get(CSRF_COOKIE) or secrets.token_urlsafe(24)
        secure = request.url.scheme == "https"
        team = cookie_team(request)
        if team is None:
            return page(render_login(csrf, message[:300]), csrf=csrf, secure=secure)
        rows = subs.views(engine, settings, team)
        return page(render_submit(settings, team, rows, csrf, message[:300]), csrf=csrf, secure=secure)

    @app.post("/submit/login", include_in_schema=False)
    async def login(request: Request) -> Response:
        form = await request.form(max_files=0, max_fields=4)
        if not csrf_ok(request, str(form.get("csrf") or "")):
            return back("the form expired (CSRF check failed): try again")
        token = str(form.get("token") or "").strip()
        try:
            await run_in_threadpool(app.state.team_for, token, request.client.host if request.client else "unknown")
        except subs.Refused as refused:
            return back(refused.message)
        response = back()
        _cookie(response, TOKEN_COOKIE, token, request.url.scheme == "https")
        return response

    @app.post("/submit/logout", include_in_schema=False)
    async def logout(request: Request) -> Response:
        form = await request.form(max_files=0, max_fields=4)
        response = back("signed out" if csrf_ok(request, str(form.get("csrf") or "")) else "")
        if csrf_ok(request, str(form.get("csrf") or "")):
            response.delete_cookie(TOKEN_COOKIE, path="/")
        return response

    @app.post("/submit/upload", include_in_schema=False)
    async def upload(request: Request) -> Response:
        team = await run_in_threadpool(cookie_team, request)
        if team is None:
            return back("sign in first")
        try:
            received = await receive_upload(request, settings.uploads, settings.max_upload_bytes)
        except UploadError as error:
            return back(error.message)
        if not csrf_ok(request, received.fields.get("csrf")):
            received.discard()
            return back("the form expired (CSRF check failed): try again")
        address = request.client.host if request.client else "unknown"
        try:
            sub_id = await run_in_threadpool(subs.accept, engine, settings, team, received, address)
        except subs.Refused as refused:
            return back(refused.message)
        return back(f"submission {sub_id} queued")

    @app.post("/submit/{submission_id}/publish", include_in_schema=False)
    async def publish(request: Request, submission_id: int = FastPath(ge=1, le=2**53)) -> Response:
        form = await request.form(max_files=0, max_fields=4)
        if not csrf_ok(request, str(form.get("csrf") or "")):
            return back("the form expired (CSRF check failed): try again")
        team = await run_in_threadpool(cookie_team, request)
        if team is None:
            return back("sign in first")
        address = request.client.host if request.client else "unknown"
        try:
            await run_in_threadpool(subs.request_publish, engine, settings, team, submission_id, address)
        except subs.Refused as refused:
            return back(refused.message)
        return back(f"submission {submission_id} queued for the board")
