"""``llmrg-data runs show OUT``: the report of a run (identity, sessions, parses, errors, tokens, failure replies).

llmrg-data runs show runs/llm-rg.jsonl            # at the terminal's width (80 columns reads whole)
llmrg-data runs show runs/llm-rg.jsonl --json     # the same as JSON
"""

from __future__ import annotations

from pathlib import Path

import typer

from llmrg_data.cli.common import PlainUsageCommand, examples

runs_app = typer.Typer(
    help="Look at the runs written by llmrg-data run.",
    no_args_is_help=True,
    epilog=examples("llmrg-data runs show runs/llm-rg.jsonl", "llmrg-data runs show runs/llm-rg.jsonl --json"),
)


def register(app: typer.Typer) -> None:
    """Add the ``runs`` group to the main app."""
    app.add_typer(runs_app, name="runs", rich_help_panel="Methods")


@runs_app.command(
    "show",
    cls=PlainUsageCommand,
    no_args_is_help=True,
    epilog=examples("llmrg-data runs show runs/llm-rg.jsonl --json"),
)
def show_command(
    out: Path = typer.Argument(
        ..., metavar="OUT", help="A predictions file written by llmrg-data run (meta.json beside it)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """The run's identity, sessions, counts by parse and by error, tokens and most common failure replies."""
    import json

    from llmrg_data.cli.common import console, warn
    from methods.run_report import partial_line_note, print_report, run_report

    report = run_report(out)
    if as_json:
        typer.echo(json.dumps(report.to_dict(), indent=2, ensure_ascii=False))
        if report.partial_lines:  # stdout stays JSON; the terminal report prints this line itself
            warn(partial_line_note(report.partial_lines))
    else:
        print_report(console(), report)
