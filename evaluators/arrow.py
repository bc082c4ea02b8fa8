"""Arrow arrays from numpy and Python lists without ``pa.array``/``pa.scalar``.

pyarrow imports pandas (about 0.2 s) the first time ``pa.array``, ``pa.scalar`` or a compute
call with a Python scalar runs, and ``pq.read_table`` does too. The scorer's hot path builds
its arrays from buffers instead, so ``llmrg-data score`` never imports pandas; only
``Report.per_sample`` (a DataFrame) does.

    bool_array(mask)                      # numpy bool -> pa.BooleanArray
    float_view(array)                     # float64 arrow without nulls -> read-only numpy, no copy
    float_array(values, valid=None)       # numpy float -> pa.DoubleArray (nulls where ~valid)
    int_array(values, valid=None)         # numpy int -> pa.Int64Array
    string_array(["a", None, "b"])        # Python strings -> pa.StringArray
    box_array(boxes, valid)               # (n, 4) float -> list<float64>
    read_parquet(path, columns=None)      # pq.ParquetFile(path).read(): no pandas import
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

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


def float_list_array(rows: Sequence[Sequence[float] | None]) -> pa.Array:
    """Python lists of floats (or None) as list<float64>."""
    valid = np.fromiter((r is not None for r in rows), dtype=bool, count=len(rows))
    lengths = np.fromiter((0 if r is None else len(r) for r in rows), dtype=np.int64, count=len(rows))
    offsets = np.zeros(len(rows) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    flat = np.fromiter((v for r in rows if r is not None for v in r), dtype=np.float64, count=int(lengths.sum()))
    return pa.Array.from_buffers(
        pa.list_(pa.float64()),
        len(rows),
        [_validity(valid), pa.py_buffer(offsets)],
        null_count=_null_count(valid),
        children=[float_array(flat)],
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


def every_list_has(array: pa.Array | pa.ChunkedArray, length: int) -> bool:
    """True when a list array has no null and every list holds exactly ``length`` values."""
    import pyarrow.compute as pc

    array = _one(array)
    if array.null_count:
        return False
    low_high = pc.min_max(pc.list_value_length(array)).as_py()
    return len(array) == 0 or (low_high["min"] == length and low_high["max"] == length)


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


def bools(array: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A boolean arrow array as numpy bool (null -> False)."""
    return numbers(array, fill=0.0) > 0


def read_parquet(path: str | Path | pa.NativeFile, columns: Sequence[str] | None = None) -> pa.Table:
    """Read a Parquet file, or a file object (``pq.read_table`` imports pandas; ``ParquetFile.read`` does not)."""
    import pyarrow.parquet as pq

    with pq.ParquetFile(path, memory_map=True) as handle:
        return handle.read(columns=list(columns) if columns is not None else None)


# --------------------------------------------------------------------------------------------
# fixed-width string ids (Talk2Car command tokens, nuScenes tokens: 32 hex characters)

_MIX = np.uint64(0x9E3779B97F4A7C15)


def fixed_width_words(array: pa.Array | pa.ChunkedArray) -> np.ndarray | None:
    """The bytes of a null-free string array whose values all have one byte length, as an
    ``(n, words)`` uint64 array (zero-padded to 8 bytes); None for any other array."""
    array = _one(array)
    n = len(array)
    if n == 0 or array.null_count or not (pa.types.is_string(array.type) or pa.types.is_large_string(array.type)):
        return None
    kind = np.int32 if pa.types.is_string(array.type) else np.int64
    offsets = np.frombuffer(array.buffers()[1], dtype=kind, count=array.offset + n + 1)[array.offset :]
    width = int(offsets[1] - offsets[0])
    if width == 0 or int(offsets[-1] - offsets[0]) != n * width or not np.all(np.diff(offsets) == width):
        return None
    start = int(offsets[0])
    raw = np.frombuffer(array.buffers()[2], dtype=np.uint8, count=start + n * width)[start:].reshape(n, width)
    padded = -(-width // 8) * 8
    if padded != width or start % 8:
        out = np.zeros((n, padded), dtype=np.uint8)
        out[:, :width] = raw
        raw = out
    return raw.view(np.uint64)


def hash_words(words: np.ndarray, chunk: int = 1 << 14) -> np.ndarray:
    """A 64-bit hash per row of :func:`fixed_width_words` (equal rows, equal hashes).

    ``sum_j (word_j + 1) * odd_j`` modulo 2**64 with one final mix, computed in blocks of rows
    that stay in cache.
    """
    n, width = words.shape
    hashed = np.empty(n, dtype=np.uint64)
    odd = [np.uint64((0x9E3779B97F4A7C15 + 2 * 0x632BE59BD9B4E019 * j) % 2**64 | 1) for j in range(width)]
    scratch = np.empty(min(chunk, n), dtype=np.uint64)
    shift = np.uint64(31)
    for start in range(0, n, chunk):
        block = words[start : start + chunk]
        out = hashed[start : start + len(block)]
        tmp = scratch[: len(block)]
        np.multiply(block[:, 0], odd[0], out=out)
        for j in range(1, width):
            np.multiply(block[:, j], odd[j], out=tmp)
            out += tmp
        np.right_shift(out, shift, out=tmp)
        out ^= tmp
        out *= _MIX
    return hashed


def all_distinct(array: pa.Array | pa.ChunkedArray) -> bool:
    """True when a null-free string array holds no value twice.

    Fixed-width ids are hashed with numpy and the hashes sorted (about 6x faster than
    arrow's hash table); only when two hashes are equal does arrow decide exactly.
    """
    import pyarrow.compute as pc

    array = _one(array)
    words = fixed_width_words(array)
    if words is not None:
        hashed = np.sort(hash_words(words))
        if not np.any(hashed[1:] == hashed[:-1]):
            return True  # distinct hashes: distinct values
    return len(pc.unique(array)) == len(array)


def cluster_codes(array: pa.Array | pa.ChunkedArray) -> tuple[np.ndarray, int]:
    """(code per row, number of distinct values) of a null-free string array, codes numbered by
    first appearance: what ``pc.dictionary_encode`` gives.

    When the rows of each value are contiguous (a prepared split lists a frame's expressions
    together) the codes are the runs: one comparison of neighbours, and a check that no value
    starts two runs.
    """
    import pyarrow.compute as pc

    array = _one(array)
    n = len(array)
    if n > 1 and not array.null_count:
        same = bools(pc.equal(array.slice(1), array.slice(0, n - 1)))
        starts = np.concatenate([[True], ~same])
        heads = np.flatnonzero(starts)
        if all_distinct(array if len(heads) == n else array.take(int_array(heads))):
            return np.cumsum(starts, dtype=np.int64) - 1, len(heads)
    encoded = pc.dictionary_encode(array)
    return integers(encoded.indices), len(encoded.dictionary)


@dataclass
class IdIndex:
    """The sorted 64-bit hashes of a fixed-width id array with no value twice (see :func:`id_index`)."""

    words: np.ndarray
    width: int
    order: np.ndarray  # positions of the ids in hash order
    sorted_hashes: np.ndarray


def id_index(value_set: pa.Array | pa.ChunkedArray) -> IdIndex | None:
    """An :class:`IdIndex` of null-free strings of one byte length with distinct hashes (so
    distinct values), or None (another kind of array, a value twice, or a hash collision)."""
    value_set = _one(value_set)
    words = fixed_width_words(value_set)
    if words is None:
        return None
    hashes = hash_words(words)
    order = np.argsort(hashes)
    sorted_hashes = hashes[order]
    if np.any(sorted_hashes[1:] == sorted_hashes[:-1]):
        return None
    return IdIndex(words, _byte_width(value_set), order, sorted_hashes)


def fixed_width_index(
    values: pa.Array | pa.ChunkedArray, value_set: pa.Array | pa.ChunkedArray, index: IdIndex | None = None
) -> np.ndarray | None:
    """For each of ``values``, the position of the equal value in ``value_set`` (-1 where absent),
    as ``pc.index_in`` gives, when both hold null-free strings of one and the same byte length and
    ``value_set`` has no value twice; None otherwise (then nothing is decided here).

    Hashes, sorts and a binary search; every match is confirmed byte for byte. ``index``: the
    :func:`id_index` of ``value_set``, when already built.
    """
    values = _one(values)
    index = index or id_index(value_set)
    words = fixed_width_words(values)
    if index is None or words is None or words.shape[1] != index.words.shape[1]:
        return None
    if _byte_width(values) != index.width:
        return None
    hashes = hash_words(words)
    query_order = np.argsort(hashes)  # sorted queries: the binary searches walk memory in order
    position = np.empty(len(hashes), dtype=np.int64)
    position[query_order] = np.searchsorted(index.sorted_hashes, hashes[query_order])
    np.minimum(position, len(index.sorted_hashes) - 1, out=position)
    candidate = index.order[position]
    found = index.sorted_hashes[position] == hashes
    if not np.array_equal(found, found & np.all(words == index.words[candidate], axis=1)):
        return None  # equal hashes of different values
    return np.where(found, candidate, -1).astype(np.int64)


def _byte_width(array: pa.Array) -> int:
    """The byte length of the first value (all are equal when :func:`fixed_width_words` succeeded)."""
    kind = np.int32 if pa.types.is_string(array.type) else np.int64
    offsets = np.frombuffer(array.buffers()[1], dtype=kind, count=array.offset + 2)[array.offset :]
    return int(offsets[1] - offsets[0])
