"""The ``llmrg-data`` command line; the console script is :func:`main`.

Each command group lives in its own module under ``llmrg_data.cli`` with a ``register(app)``
function; the modules import only typer at import time and load library code inside the
command bodies, so ``llmrg-data --help`` stays fast and never imports torch or transformers.
"""

from __future__ import annotations

import importlib
import sys
import warnings

import typer

from llmrg_data import __version__
from llmrg_data.errors import EXIT_BAD_INPUT, InputError, ScoreWarning

app = typer.Typer(
    name="llmrg-data",
    help="Referring-expression grounding for driving scenes: prepare data, run methods, score, publish.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
    epilog="Examples:\n\n  $ llmrg-data demo\n\n  $ llmrg-data score runs/cm-val.jsonl --data prepared/talk2car/val.parquet",
)

# Command modules, in the order their commands appear in --help.
COMMAND_MODULES = ["prepare", "demo", "methods", "runs", "cache", "score", "leaderboard", "serve", "figures", "export"]


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"llmrg-data {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Show the version."
    ),
) -> None:
    """Referring-expression grounding for driving scenes."""
    # The library raises a result's warnings with warnings.warn for notebooks; commands print them as their own lines.
    warnings.simplefilter("ignore", ScoreWarning)


for _name in COMMAND_MODULES:
    importlib.import_module(f"llmrg_data.cli.{_name}").register(app)


def main() -> None:
    """Run the CLI; bad input becomes one line on stderr and exit status 2."""
    try:
        app()
    except InputError as error:
        from rich.markup import escape

        from llmrg_data.cli.common import err_console

        err_console().print(f"[bold red]error:[/bold red] {escape(error.line())}", highlight=False, soft_wrap=True)
        sys.exit(EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        sys.exit(130)


if __name__ == "__main__":
    main()
