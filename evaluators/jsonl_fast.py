"""The compiled JSON Lines reader (``evaluators/_jsonl.c``) as an arrow table.

It reads the rows the toolkit's method runner writes (``sample_id``, ``box`` and the optional
fields, nothing else) in about a quarter of the CPU time of arrow's JSON reader, with the GIL
released, and it is strict JSON: see the C source (or docs/scoring.md) for the exact shape.
Where a line falls outside that shape, where the extension was not built (an install without a
C compiler) or where ``LLMRG_JSONL_READER=arrow`` is set, :func:`read_table` returns None and
the caller reads the file with arrow, then record by record. Which reader read a file changes
nothing in what is scored, only the time. Importing this module does not import pyarrow (the
CLI asks :func:`available` before its heap warm-up).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pyarrow as pa

try:
    from evaluators import _jsonl
except ImportError:  # built without a C compiler: arrow reads every file
    _jsonl = None


def built() -> bool:
    """True when the compiled reader was built at install time."""
    return _jsonl is not None


def available() -> bool:
    """True when the compiled reader is built and not turned off by ``LLMRG_JSONL_READER=arrow``."""
    return _jsonl is not None and os.environ.get("LLMRG_JSONL_READER", "") != "arrow"


def read_table(data: Any) -> pa.Table | None:
    """The rows of JSON Lines ``data`` (bytes-like) as a table with ``sample_id``, ``box``
    (list of float64) and the optional columns that occur; None when the compiled reader does
    not take this file (it is then read the general way) or is not available."""
    if not available():
        return None
    import pyarrow as pa

    parsed = _jsonl.parse(data)
    if parsed is None:
        return None
    rows = parsed.pop("rows")
    columns: dict[str, pa.Array] = {}
    for name, (valid, nulls, offsets, values) in parsed.items():
        validity = None if valid is None else pa.py_buffer(valid)
        if name == "box":
            count = memoryview(values).nbytes // 8
            flat = pa.Array.from_buffers(pa.float64(), count, [None, pa.py_buffer(values)])
            columns[name] = pa.Array.from_buffers(
                pa.list_(pa.float64()), rows, [validity, pa.py_buffer(offsets)], nulls, children=[flat]
            )
        elif name == "score":
            columns[name] = pa.Array.from_buffers(pa.float64(), rows, [validity, pa.py_buffer(values)], nulls)
        else:
            columns[name] = pa.Array.from_buffers(
                pa.string(), rows, [validity, pa.py_buffer(offsets), pa.py_buffer(values)], nulls
            )
    return pa.table(columns)
