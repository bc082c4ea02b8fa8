"""The ``llmrg-data`` console script's first step, before typer and the command modules load.

For ``score`` and ``compare`` the heap warm-up (:mod:`llmrg_data.cli.heap`) and the provenance
hashes (:func:`llmrg_data.fileio.start_sha256`) start here, on the files the command line names,
so that they run beside every import (typer's ~30 ms included) instead of after some of them; the
command then asks for both again, which changes nothing. Then :func:`llmrg_data.cli.main.run`.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

EARLY_COMMANDS = ("score", "compare")
OUTPUT_OPTIONS = ("--json", "--per-sample", "--label")  # values that are not inputs


def named_inputs(args: list[str]) -> tuple[list[Path], str | None]:
    """The existing files and folders among ``args`` (a command's arguments, without the command),
    leaving out the values of :data:`OUTPUT_OPTIONS`, and the ``--split`` value if any."""
    paths: list[Path] = []
    split = None
    skip = False
    for i, arg in enumerate(args):
        if skip:
            skip = False
            continue
        if arg in OUTPUT_OPTIONS:
            skip = True
        elif arg == "--split" and i + 1 < len(args):
            split = args[i + 1]
            skip = True
        elif arg.startswith("--split="):
            split = arg.split("=", 1)[1]
        elif not arg.startswith("-") and os.path.exists(arg):
            paths.append(Path(arg))
    return paths, split


def run() -> None:
    """The console script: start the warm-up for the scoring commands, then run the CLI."""
    if len(sys.argv) > 1 and sys.argv[1] in EARLY_COMMANDS:
        from llmrg_data.cli.heap import heap_estimate, warm_heap
        from llmrg_data.fileio import start_sha256

        paths, split = named_inputs(sys.argv[2:])
        warm_heap(heap_estimate(paths, split))
        start_sha256(path for path in paths if path.is_file())
    from llmrg_data.cli.main import run as run_cli

    run_cli()
