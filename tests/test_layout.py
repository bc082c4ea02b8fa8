"""The rooms' dependency rules, checked on the source: llmrg_data never imports the other rooms
(outside the CLI and the demo orchestrator), methods and evaluators never import each other."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def _room(room: str) -> list[Path]:
    return sorted((REPO / room).rglob("*.py"))


def test_llmrg_data_imports_no_other_room() -> None:
    allowed = {REPO / "llmrg_data" / "demo" / "pipeline.py"}
    offenders = {
        str(path.relative_to(REPO)): sorted(_imports(path) & {"methods", "evaluators", "leaderboard"})
        for path in _room("llmrg_data")
        if "cli" not in path.relative_to(REPO).parts and path not in allowed
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_methods_and_evaluators_meet_only_through_files() -> None:
    for room, forbidden in (
        ("methods", {"evaluators", "leaderboard"}),
        ("evaluators", {"methods", "leaderboard", "torch", "transformers"}),
    ):
        offenders = {str(p.relative_to(REPO)): sorted(_imports(p) & forbidden) for p in _room(room)}
        assert {k: v for k, v in offenders.items() if v} == {}, room


def test_leaderboard_never_imports_methods() -> None:
    offenders = {
        str(p.relative_to(REPO)): sorted(_imports(p) & {"methods", "torch", "transformers"})
        for p in _room("leaderboard")
    }
    assert {k: v for k, v in offenders.items() if v} == {}
