"""The client of ``llmrg-data submit``: upload a predictions file, optionally wait for its result.

    sub = submit_file("runs/cm-test.jsonl", "http://127.0.0.1:8000", token, method="CM", split="test")
    sub = wait_for(server, token, sub["id"])      # until done or failed (a failed one raises InputError)

A refusal of the server (400, 401, 413, 429, ...) raises :class:`InputError` with the server's
one line, so the CLI prints it and exits 2.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import httpx

from llmrg_data.errors import InputError

FINAL = ("done", "failed")


def _headers(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def _answer(response: httpx.Response, path: Path | None) -> dict[str, Any]:
    try:
        payload = response.json()
    except ValueError:
        payload = None
    if response.status_code >= 400:
        detail = payload.get("detail") if isinstance(payload, dict) else None
        if not isinstance(detail, str):
            detail = response.text.strip().splitlines()[0][:300] if response.text.strip() else response.reason_phrase
        retry = response.headers.get("retry-after")
        extra = f" (retry after {retry} s)" if retry and response.status_code == 429 else ""
        raise InputError(path, f"the server refused it ({response.status_code}): {detail}{extra}")
    if not isinstance(payload, dict):
        raise InputError(path, f"the server's answer is not a JSON object (HTTP {response.status_code})")
    return payload


def _request(method: str, url: str, path: Path | None, **kwargs: Any) -> dict[str, Any]:
    try:
        response = httpx.request(method, url, timeout=httpx.Timeout(60.0, connect=10.0), **kwargs)
    except httpx.HTTPError as error:
        raise InputError(None, f"cannot reach the server {url}: {error or type(error).__name__}") from None
    return _answer(response, path)


def submit_file(
    predictions: str | Path,
    server: str,
    token: str,
    method: str,
    split: str,
    paper_url: str | None = None,
    code_url: str | None = None,
) -> dict[str, Any]:
    """Upload ``predictions``; returns the new submission (state ``queued``)."""
    path = Path(predictions)
    if not path.is_file():
        raise InputError(path, "predictions file not found" if not path.exists() else "is not a file")
    fields = {"method": method, "split": split}
    fields.update({k: v for k, v in (("paper_url", paper_url), ("code_url", code_url)) if v})
    with open(path, "rb") as handle:
        return _request(
            "POST",
            f"{server.rstrip('/')}/api/submissions",
            path,
            headers=_headers(token),
            data=fields,
            files={"file": (path.name, handle, "application/octet-stream")},
        )


def get_submission(server: str, token: str, sub_id: int) -> dict[str, Any]:
    """The submission as the server reports it."""
    return _request("GET", f"{server.rstrip('/')}/api/submissions/{sub_id}", None, headers=_headers(token))


def wait_for(
    server: str, token: str, sub_id: int, path: Path | None = None, timeout: float = 3600, poll: float = 0.5
) -> dict[str, Any]:
    """Poll until the submission is done (returned) or failed (:class:`InputError` with the scorer's line)."""
    deadline = time.monotonic() + timeout
    while True:
        sub = get_submission(server, token, sub_id)
        if sub.get("state") == "failed":
            raise InputError(path, f"submission {sub_id} failed: {sub.get('error')}")
        if sub.get("state") == "done":
            return sub
        if time.monotonic() > deadline:
            raise InputError(path, f"submission {sub_id} is still {sub.get('state')} after {timeout:g} s")
        time.sleep(poll)
