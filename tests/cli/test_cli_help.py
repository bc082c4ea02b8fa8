"""Every command's --help ends with real examples of that command, and usage lines name arguments in capitals."""

from __future__ import annotations

import re
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from llmrg_data.cli.main import app


def _is_group(command: Any) -> bool:
    return hasattr(command, "list_commands")  # (typer vendors its own click: no isinstance check)


def _commands() -> list[tuple[list[str], Any]]:
    root = typer.main.get_command(app)
    found: list[tuple[list[str], Any]] = []

    def walk(path: list[str], command: Any) -> None:
        found.append((path, command))
        if _is_group(command):
            context = command.context_class(command)
            for name in sorted(command.list_commands(context)):
                walk([*path, name], command.get_command(context, name))

    walk([], root)
    return found


COMMANDS = _commands()


def test_the_command_tree_is_complete() -> None:
    names = {" ".join(path) for path, _ in COMMANDS}
    assert {"score", "compare", "run", "prepare talk2car", "leaderboard add", "leaderboard talk2car"} <= names
    assert {"export coco", "figures", "gallery", "demo", "merge", "methods", "prepare robot"} <= names


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=[" ".join(p) or "llmrg-data" for p, _ in COMMANDS])
def test_help_ends_with_examples_and_capital_metavars(path: list[str]) -> None:
    result = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "80", "TERM": "dumb"})
    assert result.exit_code == 0, result.output
    text = result.output
    usage = next(line for line in text.splitlines() if "Usage:" in line)
    assert "{" not in usage and "<" not in usage, usage  # METHOD, not {method}
    for argument in re.findall(r"\b[A-Z_]{3,}\b", usage.split("[OPTIONS]", 1)[-1]):
        assert argument.isupper()
    lines = [line.strip() for line in text.rstrip().splitlines() if line.strip()]
    examples_at = max(i for i, line in enumerate(lines) if line == "Examples:")
    shown = lines[examples_at + 1 :]
    assert 1 <= len([line for line in shown if line.startswith("$ ")]) <= 2, shown
    prefix = " ".join(["llmrg-data", *path])
    first = " ".join(shown)  # an example may wrap at 80 columns
    starts = [chunk.strip() for chunk in first.split("$ ") if chunk.strip()]
    if path and not _is_group(dict(COMMANDS_BY_PATH)[tuple(path)]):
        assert all(chunk.startswith(prefix + " ") or chunk == prefix for chunk in starts), (prefix, starts)
    else:  # a group's examples use its subcommands
        assert all(chunk.startswith(prefix) for chunk in starts), (prefix, starts)
    assert all(len(line) <= 80 for line in text.splitlines()), "help wider than 80 columns"


COMMANDS_BY_PATH = [(tuple(p), c) for p, c in COMMANDS]


def test_examples_run_against_the_real_parser() -> None:
    """Each example's options exist on its command (a typo'd flag in an example fails here)."""
    by_path = dict(COMMANDS_BY_PATH)
    for _path, command in COMMANDS_BY_PATH:
        epilog = command.epilog or ""
        for example in re.findall(r"\$ (llmrg-data[^\n]*)", epilog):
            words = example.replace("\\[", "[").split()[1:]
            sub = ()
            while words and tuple([*sub, words[0]]) in by_path:
                sub = (*sub, words.pop(0))
            target = by_path[sub]
            flags = {opt for param in target.params for opt in param.opts + param.secondary_opts}
            for word in words:
                if word.startswith("-"):
                    assert word in flags, (example, word)
