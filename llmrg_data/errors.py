"""One error type for bad input, rendered as one line: file, record, what is wrong.

Every loader, validator and scorer raises :class:`InputError` for problems in the user's
files; the CLI prints ``error: <file>: <record>: <message>`` and exits with status 2.
:class:`ScoreWarning` is what the scorer's public functions raise with :func:`warnings.warn` for
each of a result's warnings, so that a notebook shows them; the CLI prints them as its own lines.
"""

from __future__ import annotations

from pathlib import Path

EXIT_BAD_INPUT = 2


class InputError(Exception):
    """A problem with the user's input, reported as one line.

    ``path`` names the file (or folder), ``record`` the row/line/key inside it (optional),
    ``message`` says what is wrong.
    """

    def __init__(self, path: str | Path | None, message: str, record: str | None = None) -> None:
        self.path = None if path is None else str(path)
        self.record = record
        self.message = message
        super().__init__(self.line())

    def line(self) -> str:
        """The one-line rendering: ``file: record: message``."""
        parts = [p for p in (self.path, self.record) if p]
        return ": ".join([*parts, self.message])


class ScoreWarning(UserWarning):
    """A warning of a scored result (ids ignored, boxes that look normalised, rough intervals, ...)."""
