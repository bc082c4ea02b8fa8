"""Benchmark: how many of the project's named functions and files ``llmrg-data score`` passes through.

    python benchmarks/score_calls.py [--list]

Builds the demo's synthetic Talk2Car (as ``llmrg-data demo`` does: generate, ``prepare talk2car``
with its proposals, the model-free ``category-match`` method on val), then runs ``llmrg-data score
RUN --data prepared/talk2car/val.parquet`` in this process under :func:`sys.setprofile` and counts
the distinct functions and methods of ``llmrg_data``, ``methods``, ``evaluators`` and ``leaderboard``
that were entered: named ones only (not module bodies, lambdas, comprehensions or generator
expressions; the body of a class that a lazy import defines during the command counts, as it
did in the baseline), each counted once however often it runs, and the files they live in.
``--list`` prints them. Only the score command is profiled; building the demo data is not counted.

A measure of how far the way between the rooms winds, not of speed. Figures (demo val split, 40
expressions): before issue 27 (commit 777f12f) 159 functions in 26 files; the current count is
in benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from types import FrameType
from typing import Any

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("llmrg_data", "methods", "evaluators", "leaderboard")
UNNAMED = {"<module>", "<lambda>", "<listcomp>", "<dictcomp>", "<setcomp>", "<genexpr>"}


def _project_file(filename: str) -> str | None:
    """The file's path relative to the repository when it is one of the project's modules."""
    try:
        relative = Path(filename).resolve().relative_to(REPO)
    except ValueError:
        return None
    return str(relative) if relative.parts and relative.parts[0] in PACKAGES else None


def demo_val(root: Path) -> tuple[Path, Path]:
    """(predictions, data) of the demo's val split: generated, prepared, run with category-match."""
    from llmrg_data.demo.synthetic import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car
    from methods import run_method

    source = generate_demo_talk2car(root / "source" / "talk2car", n_frames=30, seed=0)
    prepared = prepare_talk2car(source, root / "prepared", proposals=source / "talk2car_w_rpn_no_duplicates.json")
    data = prepared.paths["val"]
    predictions = root / "runs" / "val" / "category-match.jsonl"
    run_method("category-match", data, predictions)
    return predictions, data


def functions_entered(argv: list[str]) -> set[tuple[str, int, str]]:
    """(file, first line, name) of every project function entered while ``llmrg-data ARGV`` runs."""
    seen: set[tuple[str, int, str]] = set()
    files: dict[str, str | None] = {}

    def profile(frame: FrameType, event: str, arg: Any) -> None:
        if event != "call":
            return
        code = frame.f_code
        if code.co_name in UNNAMED:
            return
        where = files.get(code.co_filename)
        if where is None and code.co_filename not in files:
            where = files[code.co_filename] = _project_file(code.co_filename)
        if where is not None:
            seen.add((where, code.co_firstlineno, code.co_qualname if hasattr(code, "co_qualname") else code.co_name))

    from llmrg_data.cli.main import main  # (its import registers the commands: not part of scoring)

    saved_argv = sys.argv
    sys.argv = ["llmrg-data", *argv]
    sys.setprofile(profile)
    try:
        main()
    except SystemExit as stop:
        if stop.code not in (0, None):
            raise
    finally:
        sys.setprofile(None)
        sys.argv = saved_argv
    return seen


def main() -> None:
    """Build the demo's val split, profile one ``llmrg-data score`` of it, print the counts."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="print every function entered, by file")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="score-calls-") as tmp:
        predictions, data = demo_val(Path(tmp))
        seen = functions_entered(["score", str(predictions), "--data", str(data)])
    files = sorted({where for where, _, _ in seen})
    if args.list:
        for where in files:
            names = sorted((line, name) for file, line, name in seen if file == where)
            print(f"{where} ({len(names)})")
            for line, name in names:
                print(f"    {line:5d} {name}")
    print(f"llmrg-data score on the demo val split: {len(seen)} project functions entered, in {len(files)} files")


if __name__ == "__main__":
    main()
