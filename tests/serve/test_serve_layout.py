"""The server's place in the layers: only the CLI imports leaderboard.serve, only it imports the web and
database libraries, and ``llmrg-data --help`` loads none of them."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SERVER_LIBRARIES = {"fastapi", "starlette", "uvicorn", "sqlalchemy", "alembic", "psycopg", "python_multipart"}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


def _sources() -> list[Path]:
    return sorted(
        p for room in ("llmrg_data", "methods", "evaluators", "leaderboard") for p in (REPO / room).rglob("*.py")
    )


def test_only_the_cli_imports_the_server_and_only_the_server_imports_its_libraries() -> None:
    serve = REPO / "leaderboard" / "serve"
    cli = REPO / "llmrg_data" / "cli" / "serve.py"
    importers, library_users = set(), set()
    for path in _sources():
        names = _imports(path)
        inside = serve in path.parents
        if not inside and any(n == "leaderboard.serve" or n.startswith("leaderboard.serve.") for n in names):
            importers.add(str(path.relative_to(REPO)))
        if not inside and {n.split(".")[0] for n in names} & SERVER_LIBRARIES:
            library_users.add(str(path.relative_to(REPO)))
        if inside:
            assert not any(n.split(".")[0] == "methods" for n in names), path
    assert importers == {str(cli.relative_to(REPO))}
    assert library_users == set()


def test_the_cli_loads_no_server_library_at_start() -> None:
    code = (
        "import sys, llmrg_data.cli.main; "
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(SERVER_LIBRARIES)!r}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert out.strip() == "[]"
