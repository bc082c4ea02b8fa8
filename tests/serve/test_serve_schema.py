"""schemathesis against the server's OpenAPI schema (/openapi.json): no 5xx, no response that breaks the schema.

Generated requests (a bounded number per operation) go to the app in-process with a team's token;
the checks are: no server error, the status code is one the schema lists, the content type and
the body match the schema of that status.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("fastapi", reason="the [serve] extra is not installed")
schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is not installed")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis import checks  # noqa: E402
from serve_support import make_board, prepare_splits  # noqa: E402

CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_schema_conformance,
]
STATE: dict[str, Any] = {}


def _app() -> Any:
    import tempfile

    from leaderboard.serve.admin import create_team
    from leaderboard.serve.app import create_app
    from leaderboard.serve.db import open_database

    root = Path(tempfile.mkdtemp(prefix="llmrg-schemathesis-"))
    board = make_board(root, f"sqlite:///{root / 'serve.db'}", prepare_splits(root / "talk2car"), daily_limit=1000)
    engine = open_database(board.settings.db_url)
    STATE["token"] = create_team(engine, "Schema team")
    STATE["root"] = root
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return create_app(board.settings, engine)


schema = schemathesis.openapi.from_asgi("/openapi.json", _app())


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck), database=None)
def test_the_api_keeps_to_its_schema(case: Any) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case.call_and_validate(headers={"Authorization": f"Bearer {STATE['token']}"}, checks=CHECKS)


def test_the_schema_lists_every_api_route() -> None:
    paths = set(schema.raw_schema["paths"])
    assert paths == {
        "/api/leaderboard",
        "/api/submissions",
        "/api/submissions/{submission_id}",
        "/api/submissions/{submission_id}/publish",
    }
