"""Arrow arrays to and from numpy through their buffers.

pyarrow imports pandas (0.32 s on the 2-core CI machine, most of what ``llmrg-data score``'s
0.5 s may take) the first time ``pa.array``, ``Array.to_numpy``, ``pa.scalar`` or a compute call
with a Python scalar runs, and ``pq.read_table`` does too. The scorer builds and reads its arrays
from buffers instead, so ``llmrg-data score`` never imports pandas; only ``Report.per_sample``
(a DataFrame) does.

    bool_array(mask)                      # numpy bool -> pa.BooleanArray
    float_view(array)                     # float64 arrow without nulls -> read-only numpy, no copy
    float_array(values, valid=None)       # numpy float -> pa.DoubleArray (nulls where ~valid)
    int_array(values, valid=None)         # numpy int -> pa.Int64Array
    string_array(["a", None, "b"])        # Python strings -> pa.StringArray
    box_array(boxes, valid)               # (n, 4) float -> list<float64>
    numbers(array), integers(array)       # arrow -> numpy float64 (NaN where null) / int64 (-1 where null)
    box_values(array)                     # list<number> of 4-boxes -> (n, 4) float64 (NaN rows where null)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa


def _validity(valid: np.ndarray | None) -> pa.Buffer | None:
    if valid is None or bool(np.all(valid)):
        return None
    return pa.py_buffer(np.packbits(np.asarray(valid, dtype=bool), bitorder="little"))


def _null_count(valid: np.ndarray | None) -> int:
    return 0 if valid is None else int((~np.asarray(valid, dtype=bool)).sum())


def bool_array(mask: np.ndarray, valid: np.ndarray | None = None) -> pa.Array:
    """A numpy bool array as an arrow BooleanArray."""
    mask = np.asarray(mask, dtype=bool)
    data = pa.py_buffer(np.packbits(mask, bitorder="little"))
    return pa.Array.from_buffers(pa.bool_(), len(mask), [_validity(valid), data], null_count=_null_count(valid))


def float_array(values: np.ndarray, valid: np.ndarray | None = None) -> pa.Array:
    """A numpy float array as an arrow DoubleArray (null where ``valid`` is False)."""
    data = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(
        pa.float64(), len(data), [_validity(valid), pa.py_buffer(data)], null_count=_null_count(valid)
    )


def int_array(values: np.ndarray, valid: np.ndarray | None = None) -> pa.Array:
    """A numpy integer array as an arrow Int64Array (null where ``valid`` is False)."""
    data = np.ascontiguousarray(values, dtype=np.int64)
    return pa.Array.from_buffers(
        pa.int64(), len(data), [_validity(valid), pa.py_buffer(data)], null_count=_null_count(valid)
    )


def string_array(values: Sequence[str | None]) -> pa.Array:
    """Python strings (or None) as an arrow StringArray."""
    encoded = [b"" if v is None else v.encode("utf-8") for v in values]
    valid = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    lengths = np.fromiter((len(b) for b in encoded), dtype=np.int64, count=len(encoded))
    offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    kind = pa.string() if offsets[-1] < 2**31 else pa.large_string()
    offsets_buffer = pa.py_buffer(offsets.astype(np.int32) if kind == pa.string() else offsets)
    return pa.Array.from_buffers(
        kind,
        len(encoded),
        [_validity(valid), offsets_buffer, pa.py_buffer(b"".join(encoded))],
        null_count=_null_count(valid),
    )


def box_array(boxes: np.ndarray, valid: np.ndarray | None = None) -> pa.Array:
    """(n, 4) float boxes as list<float64> (null rows where ``valid`` is False)."""
    n = len(boxes)
    values = float_array(np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1))
    offsets = pa.py_buffer(np.arange(0, 4 * n + 1, 4, dtype=np.int32))
    return pa.Array.from_buffers(
        pa.list_(pa.float64()), n, [_validity(valid), offsets], null_count=_null_count(valid), children=[values]
    )


def float_list_array(rows: Sequence[Sequence[float | None] | None]) -> pa.Array:
    """Python lists of floats (or None: a null list, or a null value in a list) as list<float64>."""
    valid = np.fromiter((r is not None for r in rows), dtype=bool, count=len(rows))
    lengths = np.fromiter((0 if r is None else len(r) for r in rows), dtype=np.int64, count=len(rows))
    offsets = np.zeros(len(rows) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    values = [v for r in rows if r is not None for v in r]
    flat = np.fromiter((np.nan if v is None else v for v in values), dtype=np.float64, count=len(values))
    present = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    return pa.Array.from_buffers(
        pa.list_(pa.float64()),
        len(rows),
        [_validity(valid), pa.py_buffer(offsets)],
        null_count=_null_count(valid),
        children=[float_array(flat, present)],
    )


def optional_floats(values: Sequence[float | None]) -> pa.Array:
    """Python floats (or None) as a DoubleArray."""
    valid = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    data = np.fromiter((0.0 if v is None else float(v) for v in values), dtype=np.float64, count=len(values))
    return float_array(data, valid)


def _bits(buffer: pa.Buffer, offset: int, length: int) -> np.ndarray:
    raw = np.frombuffer(buffer, dtype=np.uint8)
    return np.unpackbits(raw, bitorder="little")[offset : offset + length].astype(bool)


def one_array(array: pa.Array | pa.ChunkedArray) -> pa.Array:
    """One contiguous array: the only chunk itself (``combine_chunks`` would copy it), else the
    chunks concatenated."""
    if isinstance(array, pa.ChunkedArray):
        return array.combine_chunks() if array.num_chunks != 1 else array.chunk(0)
    return array


_one = one_array


def valid_mask(array: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """True where ``array`` is not null, as numpy."""
    array = _one(array)
    if array.null_count == 0:
        return np.ones(len(array), dtype=bool)
    if pa.types.is_null(array.type):
        return np.zeros(len(array), dtype=bool)
    return _bits(array.buffers()[0], array.offset, len(array))


_NUMPY = {
    pa.float64(): np.float64,
    pa.float32(): np.float32,
    pa.int64(): np.int64,
    pa.int32(): np.int32,
    pa.int16(): np.int16,
    pa.int8(): np.int8,
    pa.uint64(): np.uint64,
    pa.uint32(): np.uint32,
    pa.uint16(): np.uint16,
    pa.uint8(): np.uint8,
}


def numbers(array: pa.Array | pa.ChunkedArray, fill: float = np.nan) -> np.ndarray:
    """A numeric or boolean arrow array as a float64 numpy array, ``fill`` where null.

    Reads the buffers directly (``Array.to_numpy`` imports pandas).
    """
    array = _one(array)
    n = len(array)
    if pa.types.is_null(array.type):
        return np.full(n, fill, dtype=np.float64)
    if pa.types.is_boolean(array.type):
        values = _bits(array.buffers()[1], array.offset, n).astype(np.float64)
    elif pa.types.is_dictionary(array.type):
        return numbers(array.indices, fill)
    else:
        dtype = _NUMPY.get(array.type)
        if dtype is None:
            raise TypeError(f"not a numeric arrow array: {array.type}")
        values = np.frombuffer(array.buffers()[1], dtype=dtype, count=array.offset + n)[array.offset :]
        values = values.astype(np.float64)
    if array.null_count:
        values[~valid_mask(array)] = fill
    return values


def float_view(array: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A float64 arrow array without nulls as a read-only numpy view (no copy); else :func:`numbers`."""
    array = _one(array)
    if array.type == pa.float64() and array.null_count == 0:
        return np.frombuffer(array.buffers()[1], dtype=np.float64, count=array.offset + len(array))[array.offset :]
    return numbers(array)


def integers(array: pa.Array | pa.ChunkedArray, fill: int = -1) -> np.ndarray:
    """An integer arrow array as int64 numpy, ``fill`` where null (buffers, no pandas)."""
    array = _one(array)
    n = len(array)
    dtype = _NUMPY.get(array.type)
    if dtype is None or not pa.types.is_integer(array.type):
        raise TypeError(f"not an integer arrow array: {array.type}")
    values = np.frombuffer(array.buffers()[1], dtype=dtype, count=array.offset + n)[array.offset :].astype(np.int64)
    if array.null_count:
        values[~valid_mask(array)] = fill
    return values


def box_values(array: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A list array of 4-boxes (every non-null list holds 4 numbers) as (n, 4) float64, NaN rows where null."""
    import pyarrow.compute as pc

    array = _one(array)
    flat = numbers(pc.list_flatten(array)).reshape(-1, 4)  # the non-null rows
    if not array.null_count:
        return flat
    boxes = np.full((len(array), 4), np.nan)
    boxes[valid_mask(array)] = flat
    return boxes
