"""What every command shares: the error convention, the console, progress bars.

Commands raise :class:`~llmrg_data.errors.InputError` for bad input; :func:`main` in
``llmrg_data.cli.main`` prints it as one line on stderr and exits with status 2.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import TYPE_CHECKING

from typer.core import TyperCommand

if TYPE_CHECKING:
    from rich.console import Console, RenderableType
    from rich.progress import Progress, TaskID

_console: Console | None = None
_err_console: Console | None = None


def console() -> Console:
    """The stdout console (created on first use, so ``--help`` stays fast)."""
    global _console
    if _console is None:
        from rich.console import Console

        _console = Console()
    return _console


def err_console() -> Console:
    """The stderr console, for warnings, errors and progress bars."""
    global _err_console
    if _err_console is None:
        from rich.console import Console

        _err_console = Console(stderr=True)
    return _err_console


def warn(message: str) -> None:
    """Print one warning line on stderr."""
    from rich.markup import escape

    err_console().print(f"[yellow]warning:[/yellow] {escape(message)}", highlight=False, soft_wrap=True)


def _rate_column_class():
    from rich.progress import ProgressColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        """Items per second."""

        def render(self, task) -> Text:
            speed = task.finished_speed or task.speed
            return Text("" if speed is None else f"{speed:,.0f}/s", style="progress.data.speed")

    return RateColumn


def progress(transient: bool = True) -> Progress:
    """A rich progress bar on stderr with count, rate and ETA."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    TransferSpeedlessRateColumn = _rate_column_class()
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        TransferSpeedlessRateColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console(),
        transient=transient,
    )


@contextmanager
def progress_by_name(prefix: str = "", transient: bool = True) -> Iterator[Callable[[str, int, int], None]]:
    """A progress bar (:func:`progress`) for a block, as an ``on_progress(name, done, total)``
    callback that shows one task per name (described ``prefix + name``), added at that name's first
    call. The bar starts then, and at the end of the block it stops only if it started: nothing is
    drawn before the work has begun, and an error raised before it is the only line printed (rich's
    stop of a bar on a non-terminal prints a blank line)."""
    bar = progress(transient=transient)
    tasks: dict[str, TaskID] = {}

    def on_progress(name: str, done: int, total: int) -> None:
        if name not in tasks:
            bar.start()
            tasks[name] = bar.add_task(prefix + name, total=total)
        bar.update(tasks[name], completed=done)

    try:
        yield on_progress
    finally:
        if bar.live.is_started:
            bar.stop()


@contextmanager
def cli_flags(names: Mapping[str, str]) -> Iterator[None]:
    """Re-raise an :class:`InputError` from library code with its Python argument names as this command's flags.

    Library functions name their own arguments (``pass replace=True``), which is right in a
    notebook; a command maps them to its flags (``{"replace=True": "--replace"}``) so that
    its messages name what its user types.
    """
    from llmrg_data.errors import InputError

    try:
        yield
    except InputError as error:
        message = as_flags(error.message, names)
        if message == error.message:
            raise
        raise InputError(error.path, message, error.record) from None


def as_flags(message: str, names: Mapping[str, str]) -> str:
    """``message`` with the Python argument names in ``names`` as this command's flags (whole names only,
    the longest first): for the library's warnings, which a command prints itself."""
    for python_name, flag in sorted(names.items(), key=lambda item: -len(item[0])):
        guard = r"(?<![\w-])" if python_name[:1].isalnum() else ""  # a whole name, not the end of one
        message = re.sub(guard + re.escape(python_name), flag.replace("\\", r"\\"), message)  # (flag as is)
    return message


def examples(*commands: str) -> str:
    """A command's help epilog: its real examples, one per paragraph (rich help joins single newlines)."""
    from_markup = [command.replace("[", "\\[") for command in commands]
    return "Examples:\n\n" + "\n\n".join(f"  $ {command}" for command in from_markup)


class PlainUsageCommand(TyperCommand):
    """A command whose usage line names required arguments plainly (``run [OPTIONS] METHOD``).

    Typer writes a required argument as ``{METHOD}`` in the usage line, which reads like a
    literal to type; the conventional ``METHOD`` (optional ones stay ``[NAME]``) is what users know.
    """

    def collect_usage_pieces(self, ctx):
        """The usage pieces, without the braces around required arguments."""
        return [re.sub(r"^\{(.+)\}$", r"\1", piece) for piece in super().collect_usage_pieces(ctx)]


def fits(console: Console, renderable: RenderableType) -> bool:
    """Whether ``renderable`` (a rich Table) renders at the console's width with no cell wrapped or cut."""
    natural = console.measure(renderable, options=console.options.update_width(100_000)).maximum
    return natural <= console.width
