"""The ``llmrg-data`` command line (the console script, :mod:`llmrg_data.cli.launch`, ends in :func:`run`).

Each command group lives in its own module under ``llmrg_data.cli`` with a ``register(app)``
function; the modules import only typer at import time and load library code inside the
command bodies, so ``llmrg-data --help`` stays fast and never imports torch or transformers.
"""

from __future__ import annotations

import importlib
import os
import sys

import typer

from llmrg_data import __version__
from llmrg_data.errors import EXIT_BAD_INPUT, InputError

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
COMMAND_MODULES = ["prepare", "demo", "methods", "score", "leaderboard", "figures", "export"]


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


# Commands whose own numeric work is element-wise numpy and arrow: numpy's BLAS gets one thread
# there. OpenBLAS otherwise starts a worker per core at ``import numpy`` that spins for about 0.1 s
# of CPU, on a 2-core machine the other core's share of the work (``llmrg-data score``). ``run``
# (model inference) keeps the library default; an OPENBLAS_NUM_THREADS already set always wins.
_ONE_BLAS_THREAD = {"prepare", "score", "compare", "merge", "leaderboard", "export", "figures", "gallery"}

# Commands that read whole splits and predictions with arrow, whose allocator (mimalloc) then
# returns freed memory to the system at once instead of after 1 s. Kept, a freed buffer is handed
# out again with pages the kernel mapped to its shared zero page (arrow copies a growing buffer's
# whole capacity, written or not), and the first write to each such page is a copy-on-write fault
# that flushes the TLB on both cores: ~20 us, against ~1 us for a fresh page. Scoring a million
# rows took ~4,000 of them (75 ms of CPU). A MIMALLOC_PURGE_DELAY already set always wins.
_RETURN_FREED_MEMORY = {"score", "compare", "leaderboard"}


GC_FIRST_GENERATION = 50_000


def exit_status(code: object) -> int:
    """The process exit status of ``SystemExit(code)``: None is 0, an int itself, anything else 1."""
    if code is None:
        return 0
    return code if isinstance(code, int) else 1


def run() -> None:
    """The console script's last step: :func:`main`, then exit without the interpreter's teardown.

    Everything the command writes is complete when it returns (outputs are renamed into place,
    consoles flushed here, ``atexit`` handlers run); what is skipped is the final garbage
    collection and module teardown of a large heap (60-100 ms after scoring a million rows).
    Tests and notebooks call :func:`main`, which exits normally.
    """
    import gc

    if len(sys.argv) > 1 and sys.argv[1] in _ONE_BLAS_THREAD and "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if len(sys.argv) > 1 and sys.argv[1] in _RETURN_FREED_MEMORY and "pyarrow" not in sys.modules:
        os.environ.setdefault("MIMALLOC_PURGE_DELAY", "0")
    # The first generation is collected every 700 new objects by default: importing numpy,
    # pyarrow and rich alone triggers hundreds of collections and a full one or two (25-35 ms of a
    # 1 s score). Cyclic garbage is still collected, 70x less often.
    gc.set_threshold(GC_FIRST_GENERATION, 10, 10)
    status = 0
    try:
        main()
    except SystemExit as exit_:
        status = exit_status(exit_.code)
        if exit_.code is not None and not isinstance(exit_.code, int) and sys.stderr is not None:
            sys.stderr.write(f"{exit_.code}\n")  # as the interpreter prints a SystemExit message
    _exit_now(status)


def _exit_now(status: int) -> None:
    import atexit

    for stream in (sys.stdout, sys.stderr):
        if stream is None:  # started with the descriptor closed (``llmrg-data ... >&-``)
            continue
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (``llmrg-data score ... | head``)
            status = status or 1
    atexit._run_exitfuncs()  # (CPython's own hook for this; handlers run once, as at a normal exit)
    os._exit(status)


if __name__ == "__main__":
    run()
