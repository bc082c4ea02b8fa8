"""Reading JSON inputs with errors that name the file, and the check of a JSON number."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError


def read_json(path: Path) -> Any:
    """Parse a JSON file; missing, directory, unreadable or invalid JSON become :class:`InputError`."""
    if not path.exists():
        raise InputError(path, "file not found")
    if path.is_dir():
        raise InputError(path, "is a directory, expected a JSON file")
    try:
        text = path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot read ({error.strerror})") from None
    if not text.strip():
        raise InputError(path, "is empty")
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        where = f"line {error.lineno} column {error.colno}" if isinstance(error, json.JSONDecodeError) else "encoding"
        raise InputError(path, f"not valid JSON ({where})") from None


def finite_number(value: Any) -> bool:
    """A JSON number that float64 holds as a finite value: not a boolean, not NaN or an infinity, and
    not an integer beyond float64 (JSON allows any number of digits; ``math.isfinite`` raises on it)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False
