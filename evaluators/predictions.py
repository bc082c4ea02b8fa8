"""Reading and strict validation of predictions files.

    preds = load_predictions("runs/llm-rg.jsonl")         # JSONL, .json (Talk2Car dict), .csv, .parquet
    preds = load_predictions("out.csv", box_format="xyxy")
    preds.sample_ids        # pyarrow string array, one per prediction, unique
    preds.boxes             # (n, 4) float64 xywh pixels; NaN rows where the box is null (may be a read-only view)
    preds.has_box           # (n,) bool
    preds.fields            # optional per-row fields present in the file: score, object_id, raw_output, ...
    preds.meta              # run metadata: sidecar PRED.meta.json or Parquet key ``llmrg_run`` ({} if none)
    preds.record(i)         # "line 7 (sample_id ab12...)" for messages

Accepted formats (by extension, else by content):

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
``box_format="xyxy"``: ``x2 > x1`` and ``y2 > y1``) and no coordinate beyond
``ABSURD_PX`` pixels; sample ids must be non-empty strings and unique. Boxes are never rescaled
and never chosen among several. Any problem raises :class:`~llmrg_data.errors.InputError` naming
the file, the line/row/key, the sample id and what is wrong, followed by the count of further
problems in the file.

Large files are parsed natively (JSON Lines by the compiled reader of :mod:`evaluators.jsonl_fast`
where it takes the file, else by pyarrow) and checked with vectorised numpy; only when that finds
(or cannot rule out) a problem is the file re-read record by record to name the first bad one.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from evaluators.arrow import one_array
from llmrg_data.errors import InputError

ABSURD_PX = 1e5  # no camera image is 100,000 px wide: a larger coordinate is a unit or scale bug
STRING_FIELDS = ("object_id", "raw_output", "reasoning", "error", "fallback")
NUMBER_FIELDS = ("score",)
OPTIONAL_FIELDS = NUMBER_FIELDS + STRING_FIELDS
BOX_FORMATS = ("xywh", "xyxy")
FORMATS = ("jsonl", "talk2car-json", "csv", "parquet")
RUN_METADATA_KEY = b"llmrg_run"
MAX_LISTED = 5

_FAST_SCHEMA = pa.schema(
    [("sample_id", pa.string()), ("box", pa.list_(pa.float64()))]
    + [(name, pa.float64()) for name in NUMBER_FIELDS]
    + [(name, pa.string()) for name in STRING_FIELDS]
)


@dataclass
class Predictions:
    """A validated predictions file: ids, xywh boxes, optional fields and run metadata."""

    path: Path
    format: str
    sample_ids: pa.Array
    boxes: np.ndarray  # a read-only view of the arrow buffer when no box is null (copy before writing)
    has_box: np.ndarray
    fields: dict[str, pa.Array] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    meta_source: str | None = None
    box_format: str = "xywh"
    labels: Callable[[int], str] | None = None
    sha256: str | None = None  # of the file's bytes, when they were read whole
    unique_checked: bool = True  # False: loaded with check_unique=False and not checked since
    id_index: Any = None  # evaluators.arrow.IdIndex of sample_ids, when built ahead of the join

    def __len__(self) -> int:
        return len(self.sample_ids)

    def record(self, index: int) -> str:
        """``line 7 (sample_id ...)``-style label of prediction ``index``."""
        where = self.labels(index) if self.labels is not None else f"record {index}"
        return f"{where} (sample_id {self.sample_ids[index].as_py()})"


# --------------------------------------------------------------------------------------------
# per-record checks (the precise path; the vectorised checks below must agree with these)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"a boolean ({json.dumps(value)})"
    if isinstance(value, str):
        return f"a string ({value[:40]!r})"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} value{'' if len(value) == 1 else 's'}"
    return repr(value)


def box_problem(box: Any, box_format: str = "xywh") -> str | None:
    """Why ``box`` is not a valid predicted box, or None. ``None`` itself is handled by the caller."""
    names = "[x, y, w, h]" if box_format == "xywh" else "[x1, y1, x2, y2]"
    if not isinstance(box, (list, tuple)):
        return f"box must be a list of 4 numbers {names}, got {_describe(box)}"
    if len(box) != 4:
        return f"box must be exactly 4 numbers {names}, got {len(box)} values {_short(box)}"
    for index, value in enumerate(box):
        if not _is_number(value):
            return f"box[{index}] must be a number, got {_describe(value)}"
        if not math.isfinite(value):
            return f"box[{index}] is {value} (must be finite)"
        if abs(value) > ABSURD_PX:
            return f"box[{index}] = {value:g} is absurd (|value| > {ABSURD_PX:g} px; boxes are pixels, never rescaled)"
    x, y, a, b = (float(v) for v in box)
    if box_format == "xyxy":
        if a <= x or b <= y:
            return f"box {_short(box)} is empty: x2 must exceed x1 and y2 must exceed y1 (xyxy)"
    elif a <= 0 or b <= 0:
        return f"box {_short(box)} has w={a:g}, h={b:g}: width and height must be > 0"
    return None


def _short(box: Any) -> str:
    text = json.dumps(box) if isinstance(box, (list, tuple)) else repr(box)
    return text if len(text) <= 80 else text[:77] + "..."


def _sample_id_problem(sample_id: Any) -> str | None:
    if sample_id is None:
        return "has no sample_id"
    if not isinstance(sample_id, str):
        return f"sample_id must be a string, got {_describe(sample_id)}"
    if not sample_id:
        return "sample_id is empty"
    return None


def _field_problem(name: str, value: Any) -> str | None:
    if value is None:
        return None
    if name in NUMBER_FIELDS:
        if not _is_number(value):
            return f"{name} must be a number or null, got {_describe(value)}"
        if not math.isfinite(value):
            return f"{name} is {value} (must be finite)"
        return None
    if not isinstance(value, str):
        return f"{name} must be a string or null, got {_describe(value)}"
    return None


@dataclass
class _Record:
    label: str
    sample_id: Any = None
    box: Any = None
    fields: dict[str, Any] = field(default_factory=dict)
    problem: str | None = None  # a parse problem found while reading the record


class _Collector:
    """Checks records one by one; keeps the valid values and the first problem."""

    def __init__(self, path: Path, box_format: str) -> None:
        self.path = path
        self.box_format = box_format
        self.first: tuple[str, str] | None = None
        self.count = 0
        self.seen: dict[str, str] = {}
        self.ids: list[str] = []
        self.boxes: list[Any] = []
        self.labels: list[str] = []
        self.values: dict[str, list[Any]] = {name: [] for name in OPTIONAL_FIELDS}

    def _fail(self, record: str, message: str) -> None:
        self.count += 1
        if self.first is None:
            self.first = (record, message)

    def add(self, rec: _Record) -> None:
        sid = rec.sample_id
        where = rec.label if not isinstance(sid, str) or not sid else f"{rec.label} (sample_id {sid})"
        if rec.problem:
            self._fail(where, rec.problem)
            return
        problem = _sample_id_problem(sid)
        if problem is None and sid in self.seen:
            problem = f"duplicate sample_id (first at {self.seen[sid]})"
        if problem is None:
            for name in OPTIONAL_FIELDS:
                problem = _field_problem(name, rec.fields.get(name))
                if problem:
                    break
        if problem is None:
            if rec.box is None:
                if not rec.fields.get("error"):
                    problem = (
                        'box is null without an \'error\' (a null box must say why, e.g. "error": "parse_failure")'
                    )
            else:
                problem = box_problem(rec.box, self.box_format)
        if problem:
            self._fail(where, problem)
            return
        self.seen[sid] = rec.label
        self.ids.append(sid)
        self.boxes.append(None if rec.box is None else [float(v) for v in rec.box])
        self.labels.append(rec.label)
        for name in OPTIONAL_FIELDS:
            self.values[name].append(rec.fields.get(name))

    def raise_first(self) -> None:
        if self.first is None:
            return
        record, message = self.first
        more = self.count - 1
        if more:
            message += f" (and {more:,} more problem{'s' if more > 1 else ''} in this file)"
        raise InputError(self.path, message, record)

    def table(self) -> tuple[pa.Table, list[str]]:
        from evaluators.arrow import float_list_array, optional_floats, string_array

        columns: dict[str, Any] = {"sample_id": string_array(self.ids), "box": float_list_array(self.boxes)}
        for name in OPTIONAL_FIELDS:
            if any(v is not None for v in self.values[name]):
                maker = optional_floats if name in NUMBER_FIELDS else string_array
                columns[name] = maker(self.values[name])
        return pa.table(columns), self.labels


# --------------------------------------------------------------------------------------------
# the record-by-record readers (precise messages)


def _pairs_no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


class _DuplicateKey(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _json_error(error: Exception) -> str:
    if isinstance(error, _DuplicateKey):
        return f"key {error.key!r} appears twice in one object"
    if isinstance(error, json.JSONDecodeError):
        return f"not valid JSON ({error.msg} at column {error.colno})"
    if isinstance(error, UnicodeDecodeError):
        return "not valid UTF-8 text"
    return f"not valid JSON ({error})"


def _jsonl_records(data: bytes) -> Iterator[_Record]:
    for number, raw in enumerate(data.split(b"\n"), start=1):
        if not raw.strip():
            continue
        label = f"line {number}"
        try:
            obj = json.loads(raw.decode("utf-8"), object_pairs_hook=_pairs_no_duplicates)
        except (ValueError, UnicodeDecodeError) as error:
            yield _Record(label, problem=_json_error(error))
            continue
        if not isinstance(obj, dict):
            kind = "an array" if isinstance(obj, list) else _describe(obj)
            yield _Record(label, problem=f'expected an object {{"sample_id": ..., "box": [x, y, w, h]}}, got {kind}')
            continue
        if "box" not in obj:
            yield _Record(label, sample_id=obj.get("sample_id"), problem="has no 'box' key")
            continue
        fields = {name: obj.get(name) for name in OPTIONAL_FIELDS}
        yield _Record(label, obj.get("sample_id"), obj["box"], fields)


def _csv_records(text: str, path: Path) -> Iterator[_Record]:
    import csv
    import io

    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader)
    columns = {name.strip(): index for index, name in enumerate(header)}
    width = len(header)
    for row in reader:
        label = f"line {reader.line_num}"
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(row) != width:
            yield _Record(label, problem=f"has {len(row)} fields, the header has {width}")
            continue
        sid = row[columns["sample_id"]]
        cells = [row[columns[name]].strip() for name in ("x", "y", "w", "h")]
        fields: dict[str, Any] = {}
        problem = None
        for name in OPTIONAL_FIELDS:
            if name in columns:
                cell = row[columns[name]]
                if name in NUMBER_FIELDS:
                    if cell.strip() == "":
                        fields[name] = None
                    else:
                        try:
                            fields[name] = float(cell)
                        except ValueError:
                            problem = problem or f"{name} must be a number, got {cell!r}"
                else:
                    fields[name] = cell if cell != "" else None
        box: Any
        if all(c == "" for c in cells):
            box = None
        else:
            box = []
            for name, cell in zip(("x", "y", "w", "h"), cells):
                if cell == "":
                    problem = problem or f"{name} is empty (a box needs all 4 of x, y, w, h, or none)"
                    break
                try:
                    box.append(float(cell))
                except ValueError:
                    problem = problem or f"{name} must be a number, got {cell!r}"
                    break
        yield _Record(label, sid, box, fields, problem)


def _parquet_records(table: pa.Table) -> Iterator[_Record]:
    names = [n for n in OPTIONAL_FIELDS if n in table.column_names]
    ids = table.column("sample_id").to_pylist()
    boxes = table.column("box").to_pylist()
    extra = {n: table.column(n).to_pylist() for n in names}
    for index in range(table.num_rows):
        fields = {n: extra[n][index] for n in names}
        yield _Record(f"row {index}", ids[index], boxes[index], fields)


# --------------------------------------------------------------------------------------------
# the vectorised checks


def _fast_ok(table: pa.Table, box_format: str, unique: bool = True) -> bool:
    """True when every check of :class:`_Collector` passes, computed with arrow/numpy.

    ``unique=False`` leaves the duplicate-id check to the caller (see :func:`ensure_unique_ids`).
    Bounds are checked with two reductions (a NaN or an infinity fails them too), so no
    temporary array as large as the boxes is made.
    """
    import pyarrow.compute as pc

    from evaluators.arrow import all_distinct, every_list_has, float_view, numbers, valid_mask

    n = table.num_rows
    ids = one_array(table.column("sample_id"))
    if ids.null_count or n == 0:
        return False
    if int(pc.min(pc.binary_length(ids)).as_py()) == 0:
        return False
    if unique and not all_distinct(ids):
        return False
    for name in NUMBER_FIELDS:
        if name in table.column_names and not np.isfinite(numbers(table.column(name), fill=0.0)).all():
            return False
    box = one_array(table.column("box"))
    if box.null_count:
        valid = valid_mask(box)
        if "error" not in table.column_names:
            return False
        has_error = numbers(pc.utf8_length(table.column("error")), fill=0.0) > 0
        if not has_error[~valid].all():
            return False
        lengths = numbers(pc.list_value_length(box), fill=4.0)
        if not np.all(lengths[valid] == 4):
            return False
    elif not every_list_has(box, 4):
        return False
    flat = pc.list_flatten(box)
    if flat.null_count:
        return False
    values = float_view(flat)
    if len(values) and not (values.min() >= -ABSURD_PX and values.max() <= ABSURD_PX):
        return False  # also False for NaN and infinities
    boxes = values.reshape(-1, 4)
    if box_format == "xyxy":
        return bool(((boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])).all())
    return bool(len(boxes) == 0 or (boxes[:, 2].min() > 0 and boxes[:, 3].min() > 0))


# --------------------------------------------------------------------------------------------
# format detection and readers


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot be read ({error.strerror or error})") from None


def _map_file(path: Path) -> pa.Buffer:
    """The file's bytes, memory-mapped: no copy into the process (``read_bytes`` of 90 MB of JSON
    Lines took ~80 ms of copying and page faults)."""
    try:
        with pa.memory_map(str(path)) as mapped:
            return mapped.read_buffer()  # the buffer keeps the mapping alive
    except (OSError, pa.ArrowException) as error:
        raise InputError(path, f"cannot be read ({getattr(error, 'strerror', None) or error})") from None


def _line_count(data: bytes | pa.Buffer, block: int = 1 << 22) -> int:
    """Lines of ``data`` (a last line without its newline counts), counted by numpy in
    cache-sized blocks: 2-3x faster than ``bytes.count``, which also holds the GIL."""
    view = np.frombuffer(data, dtype=np.uint8)
    if not len(view):
        return 0
    newlines = sum(int(np.count_nonzero(view[i : i + block] == 10)) for i in range(0, len(view), block))
    return newlines + (0 if view[-1] == 10 else 1)


def detect_format(path: Path, head: bytes) -> str:
    """The predictions format of ``path``: by extension, else by its first bytes."""
    suffix = path.suffix.lower()
    if suffix in (".jsonl", ".ndjson"):
        return "jsonl"
    if suffix == ".json":
        return "json"
    if suffix == ".csv":
        return "csv"
    if suffix in (".parquet", ".pq"):
        return "parquet"
    if head.startswith(b"PAR1"):
        return "parquet"
    stripped = head.lstrip()
    if stripped.startswith(b"{"):
        return "json"
    first_line = stripped.split(b"\n", 1)[0]
    if b"sample_id" in first_line and b"," in first_line:
        return "csv"
    raise InputError(
        path,
        'unknown predictions format: use .jsonl (one {"sample_id", "box"} per line), .json '
        "({command_token: [x, y, w, h]}), .csv (sample_id,x,y,w,h) or .parquet",
    )


def _read_jsonl(
    path: Path, data: bytes | pa.Buffer, box_format: str, unique: bool = True
) -> tuple[pa.Table, list[str] | None]:
    """JSON Lines: the compiled reader (:mod:`evaluators.jsonl_fast`), else arrow's parser, when
    every line is a well-formed record; record by record (to name the first problem) otherwise.

    ``data``: the file's bytes, or a memory-mapped :class:`pyarrow.Buffer` of it.
    """
    from evaluators.jsonl_fast import read_table

    table = read_table(data)  # None where it does not take the file; it takes no blank line
    if table is None:
        table = _arrow_jsonl(data)
    if table is not None and _fast_ok(table, box_format, unique):
        return table, None  # line i+1 is row i
    if isinstance(data, pa.Buffer):
        data = data.to_pybytes()
    collector = _Collector(path, box_format)
    for record in _jsonl_records(data):
        collector.add(record)
    collector.raise_first()
    if not collector.ids:
        raise InputError(path, "has no predictions")
    return collector.table()


def _arrow_jsonl(data: bytes | pa.Buffer) -> pa.Table | None:
    """arrow's reading of JSON Lines ``data``: None unless it gives one row per line, with boxes."""
    import pyarrow.json as pj

    try:
        table = pj.read_json(
            pa.BufferReader(data),  # zero-copy, read natively (a Python file object takes the GIL per read)
            read_options=pj.ReadOptions(block_size=16 << 20),
            parse_options=pj.ParseOptions(explicit_schema=_FAST_SCHEMA, unexpected_field_behavior="ignore"),
        )
    except (pa.ArrowException, ValueError):
        return None
    if table.num_rows != _line_count(data) or "box" not in table.column_names:
        return None
    return table


def _read_talk2car_json(
    path: Path, data: bytes, box_format: str, unique: bool = True
) -> tuple[pa.Table, list[str] | None, str]:
    try:
        payload = json.loads(data.decode("utf-8-sig"), object_pairs_hook=_pairs_no_duplicates)
    except json.JSONDecodeError as error:
        if error.msg == "Extra data":  # several JSON values: JSON Lines in a .json file
            return (*_read_jsonl(path, data, box_format, unique), "jsonl")
        raise InputError(path, f"not valid JSON ({error.msg} at line {error.lineno} column {error.colno})") from None
    except _DuplicateKey as error:
        raise InputError(path, f"duplicate sample_id (key {error.key!r} appears twice)") from None
    except UnicodeDecodeError:
        raise InputError(path, "not valid UTF-8 text") from None
    if isinstance(payload, dict) and "sample_id" in payload and "box" in payload:
        return (*_read_jsonl(path, data, box_format, unique), "jsonl")  # a JSON Lines file with one record
    if not isinstance(payload, dict):
        kind = "an array" if isinstance(payload, list) else _describe(payload)
        raise InputError(
            path,
            f"expected the Talk2Car object {{command_token: [x, y, w, h]}}, got {kind} "
            "(for one record per line use .jsonl)",
        )
    if not payload:
        raise InputError(path, "has no predictions (empty object)")
    collector = _Collector(path, box_format)
    for key, value in payload.items():
        label = f"key {key!r}"
        if value is None:
            collector.add(_Record(label, key, None, problem="box is null (the Talk2Car dict format has no 'error')"))
        else:
            collector.add(_Record(label, key, value))
    collector.raise_first()
    return (*collector.table(), "talk2car-json")


def _read_csv(path: Path, data: bytes, box_format: str, unique: bool = True) -> tuple[pa.Table, list[str] | None]:
    import io

    import pyarrow.csv as pcsv

    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(path, "not valid UTF-8 text") from None
    header_line = text.split("\n", 1)[0].strip("\r")
    import csv

    header = [h.strip() for h in next(csv.reader([header_line]))]
    missing = [name for name in ("sample_id", "x", "y", "w", "h") if name not in header]
    if missing:
        separator = next((c for c in ";\t|" if c in header_line), None) if len(header) == 1 else None
        hint = f" (the header is separated by {separator!r}: use commas)" if separator else ""
        raise InputError(path, f"CSV header must have sample_id,x,y,w,h; missing {', '.join(missing)}{hint}", "line 1")
    if len(set(header)) != len(header):
        raise InputError(path, "CSV header repeats a column name", "line 1")
    table = None
    try:
        include = ["sample_id", "x", "y", "w", "h"] + [n for n in OPTIONAL_FIELDS if n in header]
        types = {"sample_id": pa.string(), **{c: pa.float64() for c in ("x", "y", "w", "h", *NUMBER_FIELDS)}}
        types.update({n: pa.string() for n in STRING_FIELDS})
        raw = pcsv.read_csv(
            io.BytesIO(data),
            read_options=pcsv.ReadOptions(block_size=16 << 20),
            parse_options=pcsv.ParseOptions(newlines_in_values=False),
            convert_options=pcsv.ConvertOptions(
                column_types={k: v for k, v in types.items() if k in include},
                include_columns=include,
                strings_can_be_null=True,
                null_values=[""],
                quoted_strings_can_be_null=True,
            ),
        )
    except (pa.ArrowException, ValueError):
        raw = None
    if raw is not None:
        from evaluators.arrow import box_array, numbers

        coords = [numbers(raw.column(c)) for c in ("x", "y", "w", "h")]
        nulls = np.vstack([_csv_nulls(raw.column(c)) for c in ("x", "y", "w", "h")])
        all_null = nulls.all(axis=0)
        if (nulls.any(axis=0) == all_null).all():
            values = np.column_stack(coords)
            values[all_null] = 0.0
            columns = {"sample_id": raw.column("sample_id"), "box": box_array(values, valid=~all_null)}
            for name in OPTIONAL_FIELDS:
                if name in raw.column_names:
                    columns[name] = raw.column(name)
            table = pa.table(columns)
            body_lines = text.count("\n") + (0 if text.endswith("\n") else 1) - 1
            if table.num_rows == body_lines and _fast_ok(table, box_format, unique):
                return table, None
    collector = _Collector(path, box_format)
    for record in _csv_records(text, path):
        collector.add(record)
    collector.raise_first()
    if not collector.ids:
        raise InputError(path, "has no predictions (only a header)")
    return collector.table()


def _csv_nulls(column: pa.ChunkedArray) -> np.ndarray:
    from evaluators.arrow import valid_mask

    return ~valid_mask(column)


def _is_text(kind: pa.DataType) -> bool:
    """Strings, large strings, or a dictionary of them (pandas writes ``category`` columns so)."""
    if pa.types.is_dictionary(kind):
        kind = kind.value_type
    return pa.types.is_string(kind) or pa.types.is_large_string(kind)


def _read_parquet(
    path: Path, box_format: str, unique: bool = True, stream: bytes | None = None
) -> tuple[pa.Table, list[str] | None, dict[str, Any], str | None]:
    """``stream``: the bytes of a pipe, already read (else the file is memory-mapped)."""
    import pyarrow.parquet as pq

    try:
        source = path if stream is None else pa.BufferReader(stream)
        schema = pq.read_schema(source)
        present = [n for n in ("sample_id", "box", *OPTIONAL_FIELDS) if n in schema.names]
        from evaluators.arrow import read_parquet

        table = read_parquet(path if stream is None else pa.BufferReader(stream), columns=present)
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    meta: dict[str, Any] = {}
    source = None
    raw_meta = (schema.metadata or {}).get(RUN_METADATA_KEY)
    if raw_meta:
        try:
            meta = json.loads(raw_meta)
        except ValueError:
            raise InputError(path, "Parquet metadata 'llmrg_run' is not valid JSON") from None
        if not isinstance(meta, dict):
            raise InputError(path, "Parquet metadata 'llmrg_run' must be a JSON object")
        source = f"{path.name} (Parquet metadata llmrg_run)"
    for name in ("sample_id", "box"):
        if name not in table.column_names:
            raise InputError(
                path, f"has no {name!r} column (expected sample_id: string, box: list<float64> [x, y, w, h])"
            )
    if table.num_rows == 0:
        raise InputError(path, "has no predictions (0 rows)")
    ids_type = table.schema.field("sample_id").type
    if not _is_text(ids_type):
        raise InputError(path, f"column 'sample_id' has type {ids_type}, expected string")
    box_type = table.schema.field("box").type
    if not (pa.types.is_list(box_type) or pa.types.is_large_list(box_type) or pa.types.is_fixed_size_list(box_type)):
        raise InputError(path, f"column 'box' has type {box_type}, expected a list of 4 numbers [x, y, w, h]")
    value_type = box_type.value_type
    if not (pa.types.is_integer(value_type) or pa.types.is_floating(value_type)):
        raise InputError(path, f"column 'box' holds {value_type} values, expected numbers")
    for name in OPTIONAL_FIELDS:
        if name in table.column_names:
            kind = table.schema.field(name).type
            ok = (
                (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_null(kind))
                if name in NUMBER_FIELDS
                else (_is_text(kind) or pa.types.is_null(kind))
            )
            if not ok:
                expected = "a number" if name in NUMBER_FIELDS else "a string"
                raise InputError(path, f"column {name!r} has type {kind}, expected {expected}")
    casts = {"sample_id": pa.string(), "box": pa.list_(pa.float64())}
    casts.update({n: pa.float64() for n in NUMBER_FIELDS})
    casts.update({n: pa.string() for n in STRING_FIELDS})
    table = pa.table({n: table.column(n).cast(casts[n]) for n in table.column_names})
    if _fast_ok(table, box_format, unique):
        return table, None, meta, source
    collector = _Collector(path, box_format)
    for record in _parquet_records(table):
        collector.add(record)
    collector.raise_first()
    fixed, labels = collector.table()
    return fixed, labels, meta, source


def sidecar_path(path: str | Path) -> Path:
    """The run-metadata sidecar of a predictions file: the last suffix replaced by ``.meta.json``."""
    path = Path(path)
    return path.with_suffix(".meta.json") if path.suffix else path.with_name(path.name + ".meta.json")


def _read_sidecar(path: Path) -> dict[str, Any] | None:
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        payload = json.loads(side.read_text(encoding="utf-8-sig"))
    except (OSError, ValueError, UnicodeDecodeError) as error:
        raise InputError(side, f"run metadata is not valid JSON ({error})") from None
    if not isinstance(payload, dict):
        raise InputError(side, f"run metadata must be a JSON object, got {_describe(payload)}")
    return payload


def load_predictions(
    path: str | Path, box_format: str = "xywh", check_unique: bool = True, hash_bytes: bool = True
) -> Predictions:
    """Read and validate a predictions file (see the module docstring); raise InputError on any problem.

    ``check_unique=False`` skips the duplicate-id check of large files (``preds.unique_checked``
    is then False); the scorer's join does it, for free when the ids are the data's own.
    ``hash_bytes=False`` leaves ``preds.sha256`` unset (the scorer hashes on another thread).
    """
    path = Path(path)
    if box_format not in BOX_FORMATS:
        raise InputError(None, f"unknown box format {box_format!r} (expected xywh or xyxy)")
    if not path.exists():
        raise InputError(path, "file not found")
    if path.is_dir():
        raise InputError(path, "is a directory, expected a predictions file (.jsonl, .json, .csv or .parquet)")
    meta: dict[str, Any] = {}
    meta_source = None
    stream = None if path.is_file() else _read_bytes(path)  # a pipe (/dev/stdin, <(...)) is read once
    if stream is not None:
        first = re.search(rb"\S", stream)  # (no copy of the bytes, unlike strip())
        if first is None:
            raise InputError(path, "is empty")
        kind = detect_format(path, stream[first.start() : first.start() + 4096])
    elif path.suffix.lower() in (".parquet", ".pq"):
        kind = "parquet"
    else:
        try:
            with open(path, "rb") as handle:
                head = handle.read(4096)
                while head.isspace():  # blank so far: read on to the first text, or to the end
                    head = handle.read(1 << 20)
        except OSError as error:
            raise InputError(path, f"cannot be read ({error.strerror or error})") from None
        if not head.strip():
            raise InputError(path, "is empty")
        kind = detect_format(path, head)
    if kind == "parquet":
        table, labels, meta, meta_source = _read_parquet(path, box_format, check_unique, stream)
        fmt = "parquet"
    else:
        if stream is not None:
            data: bytes | pa.Buffer = stream
        else:
            data = _map_file(path) if kind == "jsonl" else _read_bytes(path)
        if not len(data):  # emptied since its head was read
            raise InputError(path, "is empty")
        if kind == "jsonl":
            table, labels = _read_jsonl(path, data, box_format, check_unique)
            fmt = "jsonl"
        elif kind == "json":
            table, labels, fmt = _read_talk2car_json(path, data, box_format, check_unique)
        else:
            table, labels = _read_csv(path, data, box_format, check_unique)
            fmt = "csv"
    side = _read_sidecar(path)
    if side is not None:
        meta = side
        meta_source = sidecar_path(path).name
    preds = _build(path, fmt, table, labels, meta, meta_source, box_format)
    preds.unique_checked = check_unique or labels is not None  # the record-by-record path always checks
    if stream is not None or (kind != "parquet" and hash_bytes):  # (a pipe cannot be read again to hash it)
        import hashlib

        preds.sha256 = hashlib.sha256(stream if stream is not None else data).hexdigest()
    return preds


def ensure_unique_ids(preds: Predictions) -> None:
    """The duplicate-id check skipped by ``load_predictions(check_unique=False)``.

    On a duplicate the file is read again strictly, so the message names the record exactly
    as the loader would have.
    """
    from evaluators.arrow import all_distinct

    if preds.unique_checked:
        return
    if not all_distinct(preds.sample_ids):
        load_predictions(preds.path, box_format=preds.box_format)
        raise InputError(preds.path, "has duplicate sample ids")  # the strict reader names them first
    preds.unique_checked = True


def _default_label(fmt: str) -> Callable[[int], str]:
    if fmt == "jsonl":
        return lambda i: f"line {i + 1}"
    if fmt == "csv":
        return lambda i: f"line {i + 2}"
    return lambda i: f"row {i}"


def _build(
    path: Path,
    fmt: str,
    table: pa.Table,
    labels: list[str] | None,
    meta: dict[str, Any],
    meta_source: str | None,
    box_format: str,
) -> Predictions:
    import pyarrow.compute as pc

    from evaluators.arrow import float_view, valid_mask

    box = one_array(table.column("box"))
    valid = valid_mask(box)
    flat = float_view(pc.list_flatten(box)).reshape(-1, 4)
    if box.null_count or box_format == "xyxy":
        boxes = np.full((table.num_rows, 4), np.nan)
        boxes[valid] = flat
    else:
        boxes = flat  # read-only view of the arrow buffer
    if box_format == "xyxy":
        boxes[:, 2] -= boxes[:, 0]
        boxes[:, 3] -= boxes[:, 1]
    fields = {n: one_array(table.column(n)) for n in OPTIONAL_FIELDS if n in table.column_names}
    fields = {n: a for n, a in fields.items() if a.null_count < len(a)}
    label_fn = (lambda i: labels[i]) if labels is not None else _default_label(fmt)
    return Predictions(
        path=path,
        format=fmt,
        sample_ids=one_array(table.column("sample_id")),
        boxes=boxes,
        has_box=valid,
        fields=fields,
        meta=meta,
        meta_source=meta_source,
        box_format=box_format,
        labels=label_fn,
    )
