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
among several. A file is read natively and checked at once by :func:`validate`; only when that
fails is it read record by record, each record checked by :meth:`Checker.add`, to name the first
bad one: an :class:`~llmrg_data.errors.InputError` naming the file, the line/row/key, the sample
id and what is wrong, followed by the count of further problems in the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

import evaluators.formats as formats  # (not `from evaluators import`: no lookup through the package)
from evaluators.formats import NUMBER_FIELDS, OPTIONAL_FIELDS, Record, describe
from llmrg_data.arrow import (
    box_values,
    float_list_array,
    float_view,
    numbers,
    one_array,
    optional_floats,
    string_array,
    valid_mask,
)
from llmrg_data.boxes import ABSURD_PX, BOX_FORMATS, valid_boxes
from llmrg_data.errors import InputError
from llmrg_data.fileio import JSONObject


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


def box_problem(box: Any, box_format: str = "xywh") -> str | None:
    """Why ``box`` is not a valid predicted box, or None. ``None`` itself is handled by the caller."""
    names = "[x, y, w, h]" if box_format == "xywh" else "[x1, y1, x2, y2]"
    if not isinstance(box, (list, tuple)):
        return f"box must be a list of 4 numbers {names}, got {describe(box)}"
    if len(box) != 4:
        return f"box must be exactly 4 numbers {names}, got {len(box)} values {_short(box)}"
    for index, value in enumerate(box):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return f"box[{index}] must be a number, got {describe(value)}"
        if isinstance(value, float) and not math.isfinite(value):
            return f"box[{index}] is {value} (must be finite)"
        if abs(value) > ABSURD_PX:  # (an integer too large for a float is shown by its first digits)
            shown = f"{value:g}" if abs(value) < 1e300 else f"{str(value)[:12]}..."
            return f"box[{index}] = {shown} is absurd (|value| > {ABSURD_PX:g} px; boxes are pixels, never rescaled)"
    x, y, a, b = (float(v) for v in box)
    if box_format == "xyxy":
        if a <= x or b <= y:
            return f"box {_short(box)} is empty: x2 must exceed x1 and y2 must exceed y1 (xyxy)"
    elif a <= 0 or b <= 0:
        return f"box {_short(box)} has w={a:g}, h={b:g}: width and height must be > 0"
    return None


def _field_problem(name: str, value: Any) -> str | None:
    if value is None:
        return None
    if name in NUMBER_FIELDS:
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return f"{name} must be a number or null, got {describe(value)}"
        return None if math.isfinite(value) else f"{name} is {value} (must be finite)"
    return None if isinstance(value, str) else f"{name} must be a string or null, got {describe(value)}"


def _record_problem(rec: Record, seen: dict[str, str], box_format: str) -> str | None:
    """The first problem of one record, in the order the rules are listed in the module docstring."""
    sid = rec.sample_id
    if rec.problem:
        return rec.problem
    if sid is None:
        return "has no sample_id"
    if not isinstance(sid, str):
        return f"sample_id must be a string, got {describe(sid)}"
    if not sid:
        return "sample_id is empty"
    if sid in seen:
        return f"duplicate sample_id (first at {seen[sid]})"
    for name in OPTIONAL_FIELDS:
        problem = _field_problem(name, rec.fields.get(name))
        if problem:
            return problem
    if rec.box is None:
        if rec.fields.get("error"):
            return None
        return 'box is null without an \'error\' (a null box must say why, e.g. "error": "parse_failure")'
    return box_problem(rec.box, box_format)


class Checker:
    """Checks records one by one, keeping the valid values, the first problem and a count."""

    def __init__(self, path: Path, box_format: str) -> None:
        self.path, self.box_format = path, box_format
        self.first: tuple[str, str] | None = None
        self.count = 0
        self.seen: dict[str, str] = {}
        self.boxes: list[Any] = []
        self.values: dict[str, list[Any]] = {name: [] for name in OPTIONAL_FIELDS}

    def add(self, rec: Record) -> None:
        """Check one record: keep it when valid, else count its problem."""
        problem = _record_problem(rec, self.seen, self.box_format)
        if problem:
            sid = rec.sample_id
            where = rec.label if not isinstance(sid, str) or not sid else f"{rec.label} (sample_id {sid})"
            self.count += 1
            self.first = self.first or (where, problem)
            return
        self.seen[rec.sample_id] = rec.label
        self.boxes.append(None if rec.box is None else [float(v) for v in rec.box])
        for name in OPTIONAL_FIELDS:
            self.values[name].append(rec.fields.get(name))

    def table(self, records: Iterable[Record], empty: str) -> tuple[pa.Table, list[str]]:
        """Check every record; raise the first problem (with the count of the others), else the
        valid records as a table and their labels. ``empty``: the message when there are none."""
        for record in records:
            self.add(record)
        if self.first is not None:
            where, message = self.first
            more = self.count - 1
            if more:
                message += f" (and {more:,} more problem{'s' if more > 1 else ''} in this file)"
            raise InputError(self.path, message, where)
        if not self.seen:
            raise InputError(self.path, empty)
        columns: dict[str, Any] = {"sample_id": string_array(list(self.seen)), "box": float_list_array(self.boxes)}
        for name in OPTIONAL_FIELDS:
            if any(v is not None for v in self.values[name]):
                columns[name] = (optional_floats if name in NUMBER_FIELDS else string_array)(self.values[name])
        return pa.table(columns), list(self.seen.values())


def validate(table: pa.Table, box_format: str) -> bool:
    """True when every record of a typed table passes every rule (vectorised; a NaN or an infinity
    fails the bounds)."""
    import pyarrow.compute as pc

    ids = one_array(table.column("sample_id"))
    if ids.null_count or table.num_rows == 0 or int(pc.min(pc.binary_length(ids)).as_py()) == 0:
        return False
    if len(pc.unique(ids)) != len(ids):
        return False
    for name in (n for n in NUMBER_FIELDS if n in table.column_names):
        if not np.isfinite(numbers(table.column(name), fill=0.0)).all():
            return False
    box = one_array(table.column("box"))
    valid = valid_mask(box)
    if box.null_count:
        if "error" not in table.column_names:
            return False
        has_error = numbers(pc.utf8_length(table.column("error")), fill=0.0) > 0
        if not has_error[~valid].all():
            return False
    if not np.all(numbers(pc.list_value_length(box), fill=4.0) == 4):
        return False
    flat = pc.list_flatten(box)
    values = float_view(flat)  # (read only here: no copy)
    return not flat.null_count and bool(valid_boxes(values.reshape(-1, 4), box_format).all())


def _read(path: Path, kind: str, data: bytes, box_format: str) -> tuple[pa.Table, list[str] | None, str]:
    """(table, labels or None for the default ones, format) of a text predictions file."""
    records = formats.talk2car_records(path, data) if kind == "json" else None
    if records is not None:
        boxes = [r.box for r in records]
        numbers_only = all(type(b) is list and len(b) == 4 and all(type(v) in (int, float) for v in b) for b in boxes)
        if numbers_only and all(abs(v) <= ABSURD_PX for b in boxes for v in b):  # then each is a float64
            table = pa.table(
                {"sample_id": string_array([r.sample_id for r in records]), "box": float_list_array(boxes)}
            )
            if validate(table, box_format):
                return table, [r.label for r in records], "talk2car-json"
        return (*Checker(path, box_format).table(records, "has no predictions"), "talk2car-json")
    if kind == "csv":
        text = formats.csv_text(path, data)
        table = formats.csv_table(data, text)
        if table is not None and validate(table, box_format):
            return table, None, "csv"
        return (
            *Checker(path, box_format).table(formats.csv_records(text), "has no predictions (only a header)"),
            "csv",
        )
    table = formats.jsonl_table(data)  # JSON Lines (or a .json file that holds them)
    if table is not None and validate(table, box_format):
        return table, None, "jsonl"
    return (*Checker(path, box_format).table(formats.jsonl_records(data), "has no predictions"), "jsonl")


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot be read ({error.strerror or error})") from None


def _read_sidecar(path: Path) -> dict[str, Any] | None:
    from llmrg_data.fileio import sidecar_path

    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        payload = json.loads(side.read_text(encoding="utf-8-sig"))
    except (OSError, ValueError, UnicodeDecodeError) as error:
        raise InputError(side, f"run metadata is not valid JSON ({error})") from None
    if not isinstance(payload, dict):
        raise InputError(side, f"run metadata must be a JSON object, got {describe(payload)}")
    return payload


def load_predictions(path: str | Path, box_format: str = "xywh") -> Predictions:
    """Read and validate a predictions file (see the module docstring); raise InputError on any problem."""
    from llmrg_data.fileio import sha256_file, sidecar_path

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
    meta_source = labels = None
    if kind == "parquet":
        table, meta, meta_source = formats.parquet_table(path, data if pipe else None)
        fmt = "parquet"
        if not validate(table, box_format):
            table, labels = Checker(path, box_format).table(formats.table_records(table), "has no predictions")
    else:
        table, labels, fmt = _read(path, kind, data, box_format)
    side = _read_sidecar(path)
    if side is not None:
        meta, meta_source = side, sidecar_path(path).name
    box = one_array(table.column("box"))
    boxes = box_values(box)
    has_box = valid_mask(box)
    if box_format == "xyxy":
        boxes[:, 2:] -= boxes[:, :2]
    fields = {n: one_array(table.column(n)) for n in OPTIONAL_FIELDS if n in table.column_names}
    default = {"jsonl": "line {}", "csv": "line {}"}.get(fmt, "row {}")
    first = {"jsonl": 1, "csv": 2}.get(fmt, 0)
    return Predictions(
        path=path,
        format=fmt,
        sample_ids=one_array(table.column("sample_id")),
        boxes=boxes,
        has_box=has_box,
        fields={n: a for n, a in fields.items() if a.null_count < len(a)},
        meta=meta,
        meta_source=meta_source,
        box_format=box_format,
        labels=(lambda i: labels[i]) if labels is not None else (lambda i: default.format(i + first)),
        sha256=hashlib.sha256(data).hexdigest() if data else sha256_file(path),
    )
