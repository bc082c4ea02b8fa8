"""``llmrg-data leaderboard ...``: a board of submissions -> an HTML page, LaTeX and Markdown tables.

llmrg-data leaderboard init --board board/ --title "Talk2Car" --rule official
llmrg-data leaderboard add runs/llm-rg.jsonl --board board/ --data val.parquet --data test.parquet --name LLM-RG
llmrg-data leaderboard add-reported --board board/ --name MAC --dataset talk2car --result test=50.51 --rule official
llmrg-data leaderboard rescore --board board/ --data val.parquet --data test.parquet
llmrg-data leaderboard build --board board/ --out site/
llmrg-data leaderboard talk2car --out site/talk2car --shared-data ../shared/data
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from llmrg_data.cli.common import PlainUsageCommand, examples

leaderboard_app = typer.Typer(
    help="Record submissions on a board; build its HTML page and LaTeX/Markdown tables.",
    no_args_is_help=True,
    epilog=examples(
        "llmrg-data leaderboard add runs/cm.jsonl --board board/ --data prepared/talk2car/val.parquet "
        '--name "Category match"',
        "llmrg-data leaderboard build --board board/ --out site/",
    ),
)

BOARD = typer.Option(..., "--board", help="The board folder (board.json, entries/, comparisons/).")
# The library's argument names -> this group's flags, for the messages of its errors.
FLAGS = {
    "replace=True": "--replace",
    "entry_id=": "--id",
    "name=": "--name",
    "paper_url=": "--paper-url",
    "code_url=": "--code-url",
    "date=": "--date",
    "data=": "--data",
    "copy_predictions=True": "--copy-predictions",
    "ci=": "--ci ",
    "latex_layout=": "--latex-layout ",
    ": pass exists_ok=True to keep it": "",
}
CI = typer.Option(
    None,
    "--ci",
    metavar="STYLE",
    help="Intervals in the LaTeX and Markdown tables: pm (value ±half-width) or brackets (value \\[lo, hi]).",
)
LATEX_LAYOUT = typer.Option(
    "single",
    "--latex-layout",
    metavar="LAYOUT",
    help="LaTeX tables: single (each fits one column of a two-column paper) or double (table* across both).",
)
COPY = typer.Option(
    False,
    "--copy-predictions",
    help="Copy the predictions file into the board (default: keep its sha256 and path only; "
    "Talk2Car predictions are licensed data).",
)

# Options add and add-reported share.
ENTRY_ID = typer.Option(None, "--id", help="Entry id (folder name); default: from the name.")
AUTHORS = typer.Option(None, "--authors", help="Authors.")
TEAM = typer.Option(None, "--team", help="Team or lab.")
PAPER_URL = typer.Option(None, "--paper-url", help="Link to the paper (http/https).")
CODE_URL = typer.Option(None, "--code-url", help="Link to the code (http/https).")
DESCRIPTION = typer.Option(None, "--description", help="One or two sentences.")
BASELINE = typer.Option(False, "--baseline", help="Mark the entry as a baseline.")
REPLACE = typer.Option(False, "--replace", help="Replace an entry with the same id.")


def register(app: typer.Typer) -> None:
    """Add the ``leaderboard`` group to the main app."""
    app.add_typer(leaderboard_app, name="leaderboard", rich_help_panel="Publishing")


def _models(values: Optional[list[str]]) -> dict[str, str]:
    from llmrg_data.errors import InputError

    models: dict[str, str] = {}
    for value in values or []:
        role, sep, model = value.partition("=")
        if not sep or not role.strip() or not model.strip():
            raise InputError(None, f"--model {value!r} must be ROLE=MODEL (e.g. vlm=Qwen2-VL-7B)")
        models[role.strip()] = model.strip()
    return models


def _say(message: str) -> None:
    from llmrg_data.cli.common import err_console

    err_console().print(message, style="dim", highlight=False, markup=False, soft_wrap=True)


def _print(message: str) -> None:
    """One plain line on stdout (no markup, no highlighting, never wrapped)."""
    from llmrg_data.cli.common import console

    console().print(message, highlight=False, markup=False, soft_wrap=True)


@leaderboard_app.command(
    "init", epilog=examples('llmrg-data leaderboard init --board board/ --title "Talk2Car" --rule official')
)
def init_command(
    board: Path = BOARD,
    title: str = typer.Option("Leaderboard", "--title", help="Title of the page."),
    description: str = typer.Option("", "--description", help="One paragraph under the title."),
    rule: str = typer.Option(
        "paper", "--rule", help="How re-scored entries count a hit: paper (IoU >= t) or official (IoU > t)."
    ),
    n_boot: int = typer.Option(1000, "--n-boot", help="Bootstrap resamples for CIs and paired tests."),
    seed: int = typer.Option(0, "--seed", min=0, help="Bootstrap seed."),
) -> None:
    """Create an empty board."""
    from leaderboard.registry import init_board
    from llmrg_data.cli.common import cli_flags

    with cli_flags(FLAGS):
        path = init_board(board, title=title, description=description, rule=rule, n_boot=n_boot, seed=seed)
    _print(f"created {path}")


@leaderboard_app.command(
    "add",
    cls=PlainUsageCommand,
    epilog=examples(
        "llmrg-data leaderboard add runs/cm.jsonl --board board/ --data prepared/talk2car/val.parquet "
        '--data prepared/talk2car/test.parquet --name "Category match"',
        "llmrg-data leaderboard add runs/cm.jsonl --board board/ --data prepared/talk2car/val.parquet "
        '--name "Category match" --replace',
    ),
)
def add_command(
    predictions: Path = typer.Argument(
        ..., metavar="PREDICTIONS", help="Predictions file (JSON Lines, Talk2Car JSON dict, CSV or Parquet)."
    ),
    board: Path = BOARD,
    data: list[Path] = typer.Option(..., "--data", help="Prepared split to score on (repeatable: val and test)."),
    name: str = typer.Option(..., "--name", help="Method name as shown on the board."),
    entry_id: Optional[str] = ENTRY_ID,
    authors: Optional[str] = AUTHORS,
    team: Optional[str] = TEAM,
    paper_url: Optional[str] = PAPER_URL,
    code_url: Optional[str] = CODE_URL,
    date: Optional[str] = typer.Option(None, "--date", help="Date of the submission (default: from the run metadata)."),
    description: Optional[str] = DESCRIPTION,
    baseline: bool = BASELINE,
    model: Optional[list[str]] = typer.Option(None, "--model", help="ROLE=MODEL (repeatable; default: run metadata)."),
    replace: bool = REPLACE,
    copy_predictions: bool = COPY,
) -> None:
    """Score a predictions file on each --data split and record it as an entry (the board is created if absent)."""
    from evaluators.intervals import names_of, stored_interval_method
    from leaderboard.registry import add
    from llmrg_data.cli.common import cli_flags, warn

    with cli_flags(FLAGS):
        entry = add(
            board,
            predictions,
            data,
            name,
            entry_id=entry_id,
            authors=authors,
            team=team,
            paper_url=paper_url,
            code_url=code_url,
            date=date,
            description=description,
            baseline=baseline,
            models=_models(model),
            replace=replace,
            progress=_say,
            copy_predictions=copy_predictions,
        )
    if entry.replaced:
        _print(f"replaced {entry.replaced}")
    for line in entry.warnings:
        warn(line)
    for (dataset, split), result in entry.results.items():
        for line in result.get("warnings") or []:
            warn(f"{dataset} {split}: {line}")
        ci = (result.get("ci95") or {}).get("acc@0.5") or [None, None]
        interval = "" if ci[0] is None else f" [{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]"
        _print(f"{entry.id}: {dataset} {split}: Acc@0.5 {100 * result['acc@0.5']:.2f}{interval} (n={result['n']})")
    if any(((r.get("ci95") or {}).get("acc@0.5") or [None])[0] is not None for r in entry.results.values()):
        _print(f"95 % CI: {names_of(stored_interval_method(r) for r in entry.results.values())}")


@leaderboard_app.command(
    "add-reported",
    epilog=examples(
        "llmrg-data leaderboard add-reported --board board/ --name MAC --dataset talk2car --result test=50.51 "
        '--rule official --source "Talk2Car leaderboard"',
        "llmrg-data leaderboard add-reported --board board/ --name LLM-RG --dataset talk2car "
        "--result val=64.72 --result test=67.91 --rule paper",
    ),
)
def add_reported_command(
    board: Path = BOARD,
    name: str = typer.Option(..., "--name", help="Method name as published."),
    dataset: str = typer.Option(..., "--dataset", help="Dataset the numbers are on (e.g. talk2car)."),
    result: list[str] = typer.Option(..., "--result", help="SPLIT=PERCENT as published, e.g. test=63.1 (repeatable)."),
    rule: str = typer.Option(
        ..., "--rule", help="How the source counted a hit: official (IoU > t), paper (IoU >= t), or your own words."
    ),
    metric: str = typer.Option("acc@0.5", "--metric", help="Metric of the numbers (acc@0.5, acc@0.25, ...)."),
    source: str = typer.Option("", "--source", help="Where the numbers come from (paper table, leaderboard)."),
    note: str = typer.Option("", "--note", help="A remark shown with the numbers, e.g. 'published as AP50'."),
    entry_id: Optional[str] = ENTRY_ID,
    authors: Optional[str] = AUTHORS,
    team: Optional[str] = TEAM,
    paper_url: Optional[str] = PAPER_URL,
    code_url: Optional[str] = CODE_URL,
    date: Optional[str] = typer.Option(None, "--date", help="Publication date."),
    description: Optional[str] = DESCRIPTION,
    baseline: bool = BASELINE,
    model: Optional[list[str]] = typer.Option(None, "--model", help="ROLE=MODEL (repeatable)."),
    replace: bool = REPLACE,
) -> None:
    """Record a paper's published numbers (no predictions: shown apart, no CI, no significance)."""
    from leaderboard.reported import add_reported, parse_reported
    from llmrg_data.cli.common import cli_flags

    results = parse_reported(dataset, result, rule, metric=metric, source=source, note=note)
    with cli_flags(FLAGS):
        entry = add_reported(
            board,
            name,
            results,
            entry_id=entry_id,
            authors=authors,
            team=team,
            paper_url=paper_url,
            code_url=code_url,
            date=date,
            description=description,
            baseline=baseline,
            models=_models(model),
            replace=replace,
        )
    if entry.replaced:
        _print(f"replaced {entry.replaced}")
    values = ", ".join(f"{r.split} {r.value:g}" for r in entry.reported)
    _print(f"{entry.id}: reported {values} ({results[0].rule})")


@leaderboard_app.command(
    "rescore",
    epilog=examples(
        "llmrg-data leaderboard rescore --board board/",
        "llmrg-data leaderboard rescore --board board/ --data prepared/talk2car/val.parquet "
        "--data prepared/talk2car/test.parquet",
    ),
)
def rescore_command(
    board: Path = BOARD,
    data: Optional[list[Path]] = typer.Option(
        None, "--data", help="Prepared split files (repeatable); default: the files recorded in the results."
    ),
) -> None:
    """Re-score every entry from its predictions with the installed scorer and taxonomy."""
    from leaderboard.rescore import rescore
    from llmrg_data.cli.common import cli_flags

    with cli_flags(FLAGS):
        summary = rescore(board, data=data, progress=_say)
    for line in summary.changed:
        _print(f"changed: {line}")
    _print(
        f"re-scored {len(summary.scored)} result(s), {len(summary.comparisons)} paired comparison(s); "
        f"{len(summary.changed)} changed"
    )


@leaderboard_app.command(
    "build",
    epilog=examples(
        "llmrg-data leaderboard build --board board/ --out site/",
        "llmrg-data leaderboard build --board board/ --out site/ --ci pm --fail-on-stale",
    ),
)
def build_command(
    board: Path = BOARD,
    out: Path = typer.Option(..., "--out", help="Output folder: index.html, tables.tex, leaderboard.md, ..."),
    fail_on_stale: bool = typer.Option(False, "--fail-on-stale", help="Exit 2 when a stored result is stale."),
    gallery_images: Optional[Path] = typer.Option(
        None,
        "--gallery-images",
        help="Image root: also build an error gallery per entry and split, linked from the page.",
    ),
    data: Optional[list[Path]] = typer.Option(None, "--data", help="Prepared split for the galleries (repeatable)."),
    ci: Optional[str] = CI,
    latex_layout: str = LATEX_LAYOUT,
) -> None:
    """Build the HTML page, LaTeX and Markdown tables; say which stored results are stale."""
    from leaderboard.site import build
    from llmrg_data.cli.common import cli_flags, warn

    with cli_flags(FLAGS):
        result = build(
            board,
            out,
            fail_on_stale=fail_on_stale,
            gallery_images=gallery_images,
            gallery_data=data or [],
            ci=ci,
            latex_layout=latex_layout,
        )
    for line in result.stale:
        warn(f"stale: {line}")
    if result.stale:
        warn(f"{len(result.stale)} stale result(s): run `llmrg-data leaderboard rescore --board {board}`")
    _print(
        f"built {result.index} ({result.entries} re-scored, {result.reported} reported); "
        f"also {', '.join(p.name for k, p in result.files.items() if k != 'index.html')}"
    )


@leaderboard_app.command(
    "remove", cls=PlainUsageCommand, epilog=examples("llmrg-data leaderboard remove category-match --board board/")
)
def remove_command(
    entry_id: str = typer.Argument(..., metavar="ENTRY_ID", help="Id of the entry to delete."),
    board: Path = BOARD,
) -> None:
    """Delete an entry (and recompute the paired comparisons of its splits)."""
    from leaderboard.registry import remove

    remove(board, entry_id)
    _print(f"removed {entry_id}")


@leaderboard_app.command(
    "talk2car",
    epilog=examples(
        "llmrg-data leaderboard talk2car --out /tmp/talk2car-site --shared-data ../shared/data",
        "llmrg-data leaderboard talk2car --out /tmp/talk2car-site --ci pm --copy-predictions",
    ),
)
def talk2car_command(
    out: Path = typer.Option(
        ...,
        "--out",
        help="Output folder: the site, the board (OUT/board) and the prepared splits (OUT/prepared, licensed "
        "commands: keep it outside a git clone).",
    ),
    shared_data: Path = typer.Option(
        Path("../shared/data"), "--shared-data", help="Folder with talk2car/{val,test}_commands.json and predictions/."
    ),
    n_boot: Optional[int] = typer.Option(None, "--n-boot", help="Bootstrap resamples (default: the board's 1000)."),
    copy_predictions: bool = COPY,
    ci: Optional[str] = CI,
    latex_layout: str = LATEX_LAYOUT,
) -> None:
    """Build the real Talk2Car board: C4AV baseline re-scored on val and test, plus the published rows."""
    from leaderboard.talk2car import build_talk2car, unignored_in_clone
    from llmrg_data.cli.common import cli_flags, warn

    with cli_flags(FLAGS):
        result = build_talk2car(
            out,
            shared_data=shared_data,
            n_boot=n_boot,
            progress=_say,
            copy_predictions=copy_predictions,
            ci=ci,
            latex_layout=latex_layout,
        )
    for line in result.stale:
        warn(f"stale: {line}")
    clone = unignored_in_clone(out)
    if clone is not None:
        warn(
            f"{out} is inside the git clone {clone} and not ignored: {out}/prepared holds the licensed Talk2Car "
            "commands; write the board outside the clone or add the folder to .gitignore"
        )
    _print(f"built {result.index} ({result.entries} re-scored, {result.reported} reported)")
