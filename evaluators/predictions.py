"""Reading and strict validation of predictions files: the one place a predictions file is checked.

    preds = load_predictions("runs/llm-rg.jsonl")         # JSONL, .json (Talk2Car dict), .csv, .parquet
    preds = load_predictions("out.csv", box_format="xyxy")
    preds.sample_ids        # pyarrow string array, one per prediction, unique
    preds.boxes             # (n, 4) float64 xywh pixels; NaN rows where the box is null
    preds.has_box           # (n,) bool
    preds.fields            # optional per-row fields present in the file: score, object_id, raw_output, ...
    preds.meta              # run metadata: sidecar PRED.meta.json or Parquet key ``llmrg_run`` ({} if none)

Accepted formats (by extension, else by content; see :mod:`evaluators.formats`):

- JSON Lines (``.jsonl``/``.ndjson``): one object per line, ``{"sample_id": str, "box": [x, y, w, h] | null, ...}``;
  blank lines are skipped.
- The official Talk2Car dict (``.json``): ``{command_token: [x, y, w, h]}``.
- CSV (``.csv``): a header with ``sample_id,x,y,w,h`` and optional columns; empty x/y/w/h cells are a null box.
- Parquet (``.parquet``/``.pq``): columns ``sample_id`` (string, or dictionary-encoded strings as pandas
  writes ``category`` columns) and ``box`` (a list, large list or fixed-size list of numbers).

Optional per-row fields (kept and reported): ``score`` (finite number), ``object_id``, ``raw_output``,
``reasoning``, ``error``, ``fallback`` (strings). Other keys are ignored. A null box is allowed only
with a non-empty ``error``; it is scored as a miss.

Validation: every box must be exactly 4 finite numbers with ``w > 0`` and ``h > 0`` (for
``box_format="xyxy"``: ``x2 > x1`` and ``y2 > y1``) and no coordinate beyond ``ABSURD_PX``
pixels; sample ids must be non-empty strings and unique. Boxes are never rescaled and never chosen
among several. :mod:`evaluators.formats` reads a file into typed columns (natively, or record by
record where arrow refuses it, with the problems of the records it could not read); :func:`check`
then decides every rule in one vectorised pass, one boolean mask per rule, in this order for one
record: a problem of reading it, its sample_id (missing, not a string, empty), a duplicate of the
first earlier record that is valid, the optional fields (``score`` first), a null box without an
``error``, the box (not a list, not 4 values, then value by value: a number, finite, not absurd),
its size. The first bad record is the first row any mask marks, named with the first rule it
breaks: an :class:`~llmrg_data.errors.InputError` naming the file, the line/row/key, the sample id
and what is wrong, followed by the count of further problems in the file.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

import evaluators.formats as formats  # (not `from evaluators import`: no lookup through the package)
from evaluators.formats import NUMBER_FIELDS, OPTIONAL_FIELDS, Reading, Record, describe
from llmrg_data.arrow import bool_array, integers, numbers, one_array, valid_mask
from llmrg_data.boxes import ABSURD_PX, BOX_FORMATS, box_rule
from llmrg_data.errors import InputError
from llmrg_data.fileio import JSONObject

Rule = tuple[np.ndarray, Callable[[int, Record], str]]  # rows that break a rule; the message for (row, record)
NULL_BOX = 'box is null without an \'error\' (a null box must say why, e.g. "error": "parse_failure")'


@dataclass
class Predictions:
    """A validated predictions file: ids, xywh boxes, optional fields and run metadata."""

    path: Path
    format: str
    sample_ids: pa.Array
    boxes: np.ndarray
    has_box: np.ndarray
    fields: dict[str, pa.Array] = field(default_factory=dict)
    meta: JSONObject = field(default_factory=dict)  # the run metadata
    meta_source: str | None = None
    box_format: str = "xywh"
    labels: Callable[[int], str] | None = None
    sha256: str | None = None  # of the file's bytes

    def __len__(self) -> int:
        return len(self.sample_ids)

    def record(self, index: int) -> str:
        """``line 7 (sample_id ...)``-style label of prediction ``index``."""
        where = self.labels(index) if self.labels is not None else f"record {index}"
        return f"{where} (sample_id {self.sample_ids[index].as_py()})"


def _short(box: Any) -> str:
    text = json.dumps(box) if isinstance(box, (list, tuple)) else repr(box)
    return text if len(text) <= 80 else text[:77] + "..."


def _absurd(value: Any) -> str:
    """An absurd coordinate as written: an integer too large for ``:g`` by its first digits."""
    return f"{value:g}" if abs(value) < 1e300 else f"{str(value)[:12]}..."


def _box_values(box: pa.Array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lengths (n,), -1 where null; (n, 4) float64 values of the 4-value lists, NaN elsewhere;
    (n, 4) True where such a list holds a null) of a list<float64> array."""
    import pyarrow.compute as pc

    n = len(box)
    lengths = integers(pc.list_value_length(box))
    four = lengths == 4
    flat = box.values  # (the offsets point into the whole child array)
    if four.all() and box.offset == 0 and len(flat) == 4 * n and not flat.null_count:
        return lengths, numbers(flat).reshape(n, 4), np.zeros((n, 4), dtype=bool)
    values, missing = np.full((n, 4), np.nan), np.zeros((n, 4), dtype=bool)
    at = integers(box.offsets)[:-1][four][:, None] + np.arange(4)
    values[four], missing[four] = numbers(flat)[at], ~valid_mask(flat)[at]
    return lengths, values, missing


def _duplicates(ids: pa.Array, usable: np.ndarray, other_bad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows whose id (``usable``: a non-empty string) is that of an earlier row kept as valid (the
    first one with that id that breaks no other rule), and for each row that kept row (n where none)."""
    import pyarrow.compute as pc

    n = len(ids)
    kept = np.full(n, n)
    candidates = ids if usable.all() else ids.filter(bool_array(usable))
    if len(pc.unique(candidates)) == len(candidates):
        return np.zeros(n, dtype=bool), kept
    codes = integers(pc.dictionary_encode(ids).indices)  # -1 where null
    keep = np.flatnonzero(usable & ~other_bad)
    first = np.full(int(codes.max()) + 2, n)  # (the last slot answers code -1)
    present, at = np.unique(codes[keep], return_index=True)
    first[present] = keep[at]
    kept = first[codes]
    return usable & (kept < np.arange(n)), kept


def check(reading: Reading, path: Path, box_format: str) -> np.ndarray:
    """The one validation pass: a mask per rule, in the order of the module docstring, over the
    typed columns; raise an InputError naming the first bad record (the smallest row that breaks
    any rule, with the first rule it breaks) and the count of the others. Return the (n, 4) boxes
    as written (NaN rows where null)."""
    import pyarrow.compute as pc

    table, n, record = reading.table, reading.table.num_rows, reading.record
    if n == 0:
        raise InputError(path, reading.empty)
    none = np.zeros(n, dtype=bool)
    wrong = {name: reading.wrong_type.get(name, none) for name in ("sample_id", "box", *OPTIONAL_FIELDS)}
    unread = none.copy()
    unread[list(reading.problems)] = True
    ids = one_array(table.column("sample_id"))
    id_missing = ~valid_mask(ids) & ~wrong["sample_id"]
    id_empty = numbers(pc.binary_length(ids), fill=1.0) == 0
    rules: list[Rule] = [
        (unread, lambda r, rec: reading.problems[r]),
        (wrong["sample_id"], lambda r, rec: f"sample_id must be a string, got {describe(rec.sample_id)}"),
        (id_missing, lambda r, rec: "has no sample_id"),
        (id_empty, lambda r, rec: "sample_id is empty"),
    ]
    duplicate_at = len(rules)
    for name in OPTIONAL_FIELDS:
        kind = "a number" if name in NUMBER_FIELDS else "a string"
        rules += [
            (wrong[name], lambda r, rec, f=name, k=kind: f"{f} must be {k} or null, got {describe(rec.fields.get(f))}")
        ]
        if name in NUMBER_FIELDS and name in table.column_names:
            values = numbers(table.column(name), fill=0.0)
            rules += [(~np.isfinite(values), lambda r, rec, f=name, v=values: f"{f} is {float(v[r])} (must be finite)")]
    box = one_array(table.column("box"))
    has_error = none
    if "error" in table.column_names:
        has_error = numbers(pc.utf8_length(table.column("error")), fill=0.0) > 0
    names = "[x, y, w, h]" if box_format == "xywh" else "[x1, y1, x2, y2]"
    lengths, boxes, missing = _box_values(box)
    four = lengths == 4
    rules += [
        ((lengths < 0) & ~wrong["box"] & ~has_error, lambda r, rec: NULL_BOX),
        (wrong["box"], lambda r, rec: f"box must be a list of 4 numbers {names}, got {describe(rec.box)}"),
        (
            (lengths >= 0) & ~four,
            lambda r, rec: f"box must be exactly 4 numbers {names}, got {lengths[r]} values {_short(rec.box)}",
        ),
    ]
    finite, within, positive = box_rule(boxes, box_format)
    for i in range(4):  # each value: a number, finite, not absurd
        rules += [
            (missing[:, i], lambda r, rec, i=i: f"box[{i}] must be a number, got {describe(rec.box[i])}"),
            (four & ~missing[:, i] & ~finite[:, i], lambda r, rec, i=i: f"box[{i}] is {rec.box[i]} (must be finite)"),
            (
                finite[:, i] & ~within[:, i],
                lambda r, rec, i=i: (
                    f"box[{i}] = {_absurd(rec.box[i])} is absurd "
                    f"(|value| > {ABSURD_PX:g} px; boxes are pixels, never rescaled)"
                ),
            ),
        ]
    size = "has w={:g}, h={:g}: width and height must be > 0"
    size = "is empty: x2 must exceed x1 and y2 must exceed y1 (xyxy)" if box_format == "xyxy" else size
    rules += [
        (
            four & within.all(axis=1) & ~positive,
            lambda r, rec: f"box {_short(rec.box)} " + size.format(boxes[r, 2], boxes[r, 3]),
        )
    ]
    other_bad = np.logical_or.reduce([mask for mask, _ in rules])
    usable = ~wrong["sample_id"] & ~id_missing & ~id_empty & ~unread
    duplicate, kept = _duplicates(ids, usable, other_bad)
    rules.insert(
        duplicate_at, (duplicate, lambda r, rec: f"duplicate sample_id (first at {reading.label(int(kept[r]))})")
    )
    bad = other_bad | duplicate
    if not bad.any():
        return boxes
    row = int(np.argmax(bad))
    rec = record(row)
    message = next(problem(row, rec) for mask, problem in rules if mask[row])
    more = int(bad.sum()) - 1
    if more:
        message += f" (and {more:,} more problem{'s' if more > 1 else ''} in this file)"
    sid, where = rec.sample_id, reading.label(row)
    raise InputError(path, message, f"{where} (sample_id {sid})" if isinstance(sid, str) and sid else where)


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot be read ({error.strerror or error})") from None


def load_predictions(path: str | Path, box_format: str = "xywh") -> Predictions:
    """Read and validate a predictions file (see the module docstring); raise InputError on any problem."""
    from llmrg_data.fileio import read_sidecar, sha256_file, sidecar_path

    path = Path(path)
    if box_format not in BOX_FORMATS:
        raise InputError(None, f"unknown box format {box_format!r} (expected xywh or xyxy)")
    if not path.exists():
        raise InputError(path, "file not found")
    if path.is_dir():
        raise InputError(path, "is a directory, expected a predictions file (.jsonl, .json, .csv or .parquet)")
    pipe = not path.is_file()  # /dev/stdin, <(...): read once
    is_parquet = not pipe and path.suffix.lower() in (".parquet", ".pq")
    data = b"" if is_parquet else _read_bytes(path)
    text_at = None if is_parquet else re.search(rb"\S", data)  # (no copy of the bytes, unlike strip())
    if not is_parquet and text_at is None:
        raise InputError(path, "is empty")
    kind = "parquet" if text_at is None else formats.detect_format(path, data[text_at.start() : text_at.start() + 4096])
    meta: dict[str, Any] = {}
    meta_source = None
    if kind == "parquet":
        reading, meta, meta_source = formats.read_parquet(path, data if pipe else None)
    elif kind == "csv":
        reading = formats.read_csv(path, data)
    else:  # the Talk2Car dict, or JSON Lines (also in a .json file)
        reading = (formats.read_talk2car(path, data) if kind == "json" else None) or formats.read_jsonl(data)
    boxes = check(reading, path, box_format)
    table = reading.table
    side = read_sidecar(path)
    if side is not None:
        meta, meta_source = side, sidecar_path(path).name
    has_box = valid_mask(table.column("box"))
    if box_format == "xyxy":
        boxes[:, 2:] -= boxes[:, :2]
    fields = {n: one_array(table.column(n)) for n in OPTIONAL_FIELDS if n in table.column_names}
    return Predictions(
        path=path,
        format=reading.format,
        sample_ids=one_array(table.column("sample_id")),
        boxes=boxes,
        has_box=has_box,
        fields={n: a for n, a in fields.items() if a.null_count < len(a)},
        meta=meta,
        meta_source=meta_source,
        box_format=box_format,
        labels=reading.label,
        sha256=hashlib.sha256(data).hexdigest() if data else sha256_file(path),
    )
