"""Fixtures of the server tests that hold a database and prepared splits (test_serve.py, test_serve_processes.py).

They need neither FastAPI nor uvicorn; the test modules that use them skip without the [serve] extra.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from serve_support import fresh_database, prepare_splits


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh empty database, once on SQLite and once on PostgreSQL."""
    yield from fresh_database(request.param, tmp_path)


@pytest.fixture(scope="module")
def prepared(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Synthetic prepared Talk2Car val and test splits, made once per test module."""
    return prepare_splits(tmp_path_factory.mktemp("talk2car"))
