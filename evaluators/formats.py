"""The accepted predictions formats, each read into typed columns: reading only, no value rule.

    kind = detect_format(path, head)            # "jsonl", "json", "csv" or "parquet"
    reading = read_jsonl(data)                  # also read_talk2car, read_csv, read_parquet
    reading.table                               # sample_id: string, box: list<float64>, optional fields
    reading.problems, reading.wrong_type        # what the columns cannot hold, per row

Each format is read natively where arrow takes the file (pyarrow's JSON Lines, CSV and Parquet
readers). Where it refuses it (a line that is not JSON or not an object, a string where a number
must be, a CSV row with the wrong number of fields or a cell that is not a number, a box that is
not a list, blank lines), the records are read one by one with ``json``/``csv`` into the same
typed columns, plus, per row, the problem of a record that could not be read (``problems``) and
the columns whose value had the wrong type (``wrong_type``, left null in the table). Every rule
on the values (ids, scores, null boxes, the box rule) is decided in one vectorised pass by
:func:`evaluators.predictions.check`. The Talk2Car dict is read by ``json``. Two things arrow's
JSON Lines reading cannot tell are read again: a line whose box arrow gives as null (``"box": null``
or no 'box' key at all), and an infinite box value (``Infinity``, or an integer beyond float64,
which is absurd rather than infinite): such a file is read record by record.
"""

from __future__ import annotations

import codecs
import csv
import io
import json
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from llmrg_data.arrow import box_array, float_list_array, numbers, one_array, optional_floats, string_array, valid_mask
from llmrg_data.errors import InputError

STRING_FIELDS = ("object_id", "raw_output", "reasoning", "error", "fallback")
NUMBER_FIELDS = ("score",)
OPTIONAL_FIELDS = NUMBER_FIELDS + STRING_FIELDS
RUN_METADATA_KEY = b"llmrg_run"
COORDINATES = ("x", "y", "w", "h")
_SCHEMA = pa.schema(
    [("sample_id", pa.string()), ("box", pa.list_(pa.float64()))]
    + [(name, pa.float64()) for name in NUMBER_FIELDS]
    + [(name, pa.string()) for name in STRING_FIELDS]
)


@dataclass
class Record:
    """One prediction as the file writes it (before any typing), with the problem of a record that
    could not be read."""

    label: str  # "line 7", "row 3", "key 'abc'"
    sample_id: Any = None
    box: Any = None
    fields: dict[str, Any] = field(default_factory=dict)
    problem: str | None = None  # a parse problem found while reading the record


def describe(value: Any) -> str:
    """A value's kind for a message: ``a string ('abc')``, ``null``, ``a list of 3 values``."""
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


class DuplicateKey(ValueError):
    """A JSON object with a key twice."""

    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads``' ``object_pairs_hook`` that rejects a repeated key."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKey(key)
        out[key] = value
    return out


def detect_format(path: Path, head: bytes) -> str:
    """The predictions format of ``path``: by extension, else by its first bytes."""
    suffix = path.suffix.lower()
    by_suffix = {".jsonl": "jsonl", ".ndjson": "jsonl", ".json": "json", ".csv": "csv", ".parquet": "parquet"}
    if suffix in by_suffix or suffix == ".pq":
        return by_suffix.get(suffix, "parquet")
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


@dataclass
class Reading:
    """A predictions file as read: typed columns, and per row what they cannot hold."""

    table: pa.Table  # sample_id: string, box: list<float64>, the optional fields present (see _SCHEMA)
    format: str  # "jsonl", "talk2car-json", "csv" or "parquet"
    record: Callable[[int], Record]  # row i as the file writes it (for the message that names it)
    label: Callable[[int], str]  # row i's place in the file: "line 7", "row 3", "key 'abc'"
    problems: dict[int, str] = field(default_factory=dict)  # rows whose record could not be read, and why
    wrong_type: dict[str, np.ndarray] = field(default_factory=dict)  # column -> rows of another type (null)
    empty: str = "has no predictions"  # the message when there are no rows


def _number(value: Any, huge: float) -> float | None:
    """A JSON number as float64 (an integer beyond float64 becomes ``huge`` with its sign); None otherwise."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return None
    try:
        return float(value)
    except OverflowError:
        return huge if value > 0 else -huge


def records_reading(records: list[Record], fmt: str, empty: str = "has no predictions") -> Reading:
    """Records read one by one as typed columns: a value of the wrong type is null and flagged in
    ``wrong_type``; a box integer too large for float64 is kept beyond ``ABSURD_PX``."""
    n = len(records)
    wrong = {name: np.zeros(n, dtype=bool) for name in ("sample_id", "box", *OPTIONAL_FIELDS)}
    ids: list[str | None] = []
    boxes: list[list[float | None] | None] = []
    values: dict[str, list[Any]] = {name: [] for name in OPTIONAL_FIELDS}
    for row, rec in enumerate(records):
        sid, box = rec.sample_id, rec.box
        ids.append(sid if isinstance(sid, str) else None)
        wrong["sample_id"][row] = sid is not None and not isinstance(sid, str)
        if isinstance(box, (list, tuple)):
            boxes.append([_number(v, sys.float_info.max) for v in box])
        else:
            boxes.append(None)
            wrong["box"][row] = box is not None
        for name in OPTIONAL_FIELDS:
            value = rec.fields.get(name)
            typed = _number(value, math.inf) if name in NUMBER_FIELDS else value if isinstance(value, str) else None
            values[name].append(typed)
            wrong[name][row] = value is not None and typed is None
    columns: dict[str, pa.Array] = {"sample_id": string_array(ids), "box": float_list_array(boxes)}
    for name in OPTIONAL_FIELDS:
        if any(v is not None for v in values[name]):
            columns[name] = (optional_floats if name in NUMBER_FIELDS else string_array)(values[name])
    return Reading(
        pa.table(columns),
        fmt,
        records.__getitem__,
        [rec.label for rec in records].__getitem__,
        problems={row: rec.problem for row, rec in enumerate(records) if rec.problem},
        wrong_type={name: mask for name, mask in wrong.items() if mask.any()},
        empty=empty,
    )


def _table_reading(
    table: pa.Table, fmt: str, label: Callable[[int], str], empty: str = "has no predictions"
) -> Reading:
    """A table arrow read: row i's record comes from the typed values (they are the file's)."""

    def record(row: int) -> Record:
        values = table.slice(row, 1).to_pylist()[0]
        fields = {name: values.get(name) for name in OPTIONAL_FIELDS}
        return Record(label(row), values["sample_id"], values["box"], fields)

    return Reading(table, fmt, record, label, empty=empty)


def _decode_problem(error: json.JSONDecodeError, where: str) -> str:
    """``json``'s message with its position: "Unterminated string starting at line 1 column 9" (the message
    may already end in "at")."""
    message = error.msg.removesuffix(" at")
    return f"not valid JSON ({message} at {where})"


def _json_error(error: Exception) -> str:
    if isinstance(error, DuplicateKey):
        return f"key {error.key!r} appears twice in one object"
    if isinstance(error, json.JSONDecodeError):
        return _decode_problem(error, f"column {error.colno}")
    if isinstance(error, UnicodeDecodeError):
        return "not valid UTF-8 text"
    return f"not valid JSON ({error})"


def _line_record(raw: bytes, label: str) -> Record:
    """One JSON Lines line as a record, with the problem of a line that is not a record."""
    try:
        obj = json.loads(raw.decode("utf-8"), object_pairs_hook=no_duplicate_keys)
    except (ValueError, UnicodeDecodeError) as error:
        return Record(label, problem=_json_error(error))
    if not isinstance(obj, dict):
        kind = "an array" if isinstance(obj, list) else describe(obj)
        return Record(label, problem=f'expected an object {{"sample_id": ..., "box": [x, y, w, h]}}, got {kind}')
    if "box" not in obj:
        return Record(label, sample_id=obj.get("sample_id"), problem="has no 'box' key")
    return Record(label, obj.get("sample_id"), obj["box"], {name: obj.get(name) for name in OPTIONAL_FIELDS})


def jsonl_records(data: bytes) -> Iterator[Record]:
    """One record per non-blank line."""
    for number, raw in enumerate(data.split(b"\n"), start=1):
        if raw.strip():
            yield _line_record(raw, f"line {number}")


def read_jsonl(data: bytes) -> Reading:
    """A JSON Lines file. arrow reads it when every line starts with ``{`` (no blank line; no line
    ``null``, on which pyarrow 26's reader crashes), it gives one row per line (row i is line i + 1)
    and no box value is infinite (it may be an integer beyond float64: absurd, not infinite); else
    its records are read one by one. Where arrow gives a null box the line is read again, to tell a
    missing 'box' key from ``"box": null``."""
    import pyarrow.compute as pc
    import pyarrow.json as pj

    raw = np.frombuffer(data, dtype=np.uint8)  # (a view of the bytes, no copy)
    ends = np.flatnonzero(raw == ord("\n"))
    first = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0  # (arrow reads past a BOM)
    starts = np.concatenate(([first], ends[:-1] + 1 if data.endswith(b"\n") else ends + 1))
    table: pa.Table | None = None
    if (raw[starts] == ord("{")).all():
        try:
            table = pj.read_json(
                pa.BufferReader(data),
                read_options=pj.ReadOptions(block_size=16 << 20),
                parse_options=pj.ParseOptions(explicit_schema=_SCHEMA, unexpected_field_behavior="ignore"),
            )
        except (pa.ArrowException, ValueError):
            table = None
    if table is None or table.num_rows != len(starts) or np.isinf(numbers(pc.list_flatten(table["box"]), 0.0)).any():
        return records_reading(list(jsonl_records(data)), "jsonl")
    # the optional fields that no line has are left out, and the blocks' chunks are joined once
    used = [n for n in table.column_names if n in ("sample_id", "box") or table.column(n).null_count < table.num_rows]
    table = table.select(used).combine_chunks()

    def record(row: int) -> Record:
        end = int(ends[row]) if row < len(ends) else len(data)
        return _line_record(data[int(starts[row]) : end], f"line {row + 1}")

    null_boxes = np.flatnonzero(~valid_mask(table.column("box")))
    problems = {int(row): problem for row in null_boxes if (problem := record(int(row)).problem)}
    return Reading(table, "jsonl", record, lambda row: f"line {row + 1}", problems)


def read_talk2car(path: Path, data: bytes) -> Reading | None:
    """The Talk2Car dict ``{command_token: [x, y, w, h]}``; None when the file is JSON Lines after
    all (several JSON values, or one record object)."""
    try:
        payload = json.loads(data.decode("utf-8-sig"), object_pairs_hook=no_duplicate_keys)
    except json.JSONDecodeError as error:
        if error.msg == "Extra data":  # several JSON values: JSON Lines in a .json file
            return None
        raise InputError(path, _decode_problem(error, f"line {error.lineno} column {error.colno}")) from None
    except DuplicateKey as error:
        raise InputError(path, f"duplicate sample_id (key {error.key!r} appears twice)") from None
    except UnicodeDecodeError:
        raise InputError(path, "not valid UTF-8 text") from None
    if isinstance(payload, dict) and "sample_id" in payload and "box" in payload:
        return None  # a JSON Lines file with one record
    if not isinstance(payload, dict):
        kind = "an array" if isinstance(payload, list) else describe(payload)
        raise InputError(
            path,
            f"expected the Talk2Car object {{command_token: [x, y, w, h]}}, got {kind} "
            "(for one record per line use .jsonl)",
        )
    if not payload:
        raise InputError(path, "has no predictions (empty object)")
    null = "box is null (the Talk2Car dict format has no 'error')"
    records = [Record(f"key {k!r}", k, v, problem=null if v is None else None) for k, v in payload.items()]
    return records_reading(records, "talk2car-json")


def csv_text(path: Path, data: bytes) -> tuple[str, list[str]]:
    """The CSV file's text and its header's names, the header checked (sample_id, x, y, w, h, no column twice)."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(path, "not valid UTF-8 text") from None
    header_line = text.split("\n", 1)[0].strip("\r")
    header = [h.strip() for h in next(csv.reader([header_line]))]
    missing = [name for name in ("sample_id", *COORDINATES) if name not in header]
    if missing:
        separator = next((c for c in ";\t|" if c in header_line), None) if len(header) == 1 else None
        hint = f" (the header is separated by {separator!r}: use commas)" if separator else ""
        raise InputError(path, f"CSV header must have sample_id,x,y,w,h; missing {', '.join(missing)}{hint}", "line 1")
    if len(set(header)) != len(header):
        raise InputError(path, "CSV header repeats a column name", "line 1")
    return text, header


def csv_table(data: bytes, text: str, header: list[str]) -> pa.Table | None:
    """arrow's reading of a CSV file (``header``: its names, from :func:`csv_text`): None where it
    does not take it, or a box is half given."""
    import pyarrow.csv as pcsv

    include = ["sample_id", *COORDINATES] + [n for n in OPTIONAL_FIELDS if n in header]
    types = {"sample_id": pa.string(), **{c: pa.float64() for c in (*COORDINATES, *NUMBER_FIELDS)}}
    types.update({n: pa.string() for n in STRING_FIELDS})
    try:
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
        return None
    nulls = np.vstack([~valid_mask(raw.column(c)) for c in COORDINATES])
    no_box = np.asarray(nulls.all(axis=0))
    if not (nulls.any(axis=0) == no_box).all():
        return None  # a box with some cells empty: named record by record
    if raw.num_rows != text.count("\n") + (0 if text.endswith("\n") else 1) - 1:
        return None  # blank lines
    values = np.column_stack([numbers(raw.column(c)) for c in COORDINATES])
    values[no_box] = 0.0
    ids = one_array(raw.column("sample_id"))
    if ids.null_count:  # an empty cell is an empty id, as the csv module reads it
        import pyarrow.compute as pc

        ids = pc.fill_null(ids, "")
    columns = {"sample_id": ids, "box": box_array(values, valid=~no_box)}
    return pa.table(columns | {n: raw.column(n) for n in OPTIONAL_FIELDS if n in raw.column_names})


def _csv_number(name: str, cell: str) -> tuple[float | None, str | None]:
    try:
        return float(cell), None
    except ValueError:
        return None, f"{name} must be a number, got {cell!r}"


def csv_records(text: str) -> Iterator[Record]:
    """One record per non-blank row after the header."""
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader)
    columns = {name.strip(): index for index, name in enumerate(header)}
    for row in reader:
        label = f"line {reader.line_num}"
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(row) != len(header):
            yield Record(label, problem=f"has {len(row)} fields, the header has {len(header)}")
            continue
        problems: list[str] = []
        fields: dict[str, Any] = {}
        for name in (n for n in OPTIONAL_FIELDS if n in columns):
            cell = row[columns[name]]
            if name not in NUMBER_FIELDS:
                fields[name] = cell if cell != "" else None
            elif cell.strip() == "":
                fields[name] = None
            else:
                fields[name], problem = _csv_number(name, cell)
                problems += [problem] if problem else []
        cells = [row[columns[name]].strip() for name in COORDINATES]
        box: list[float] | None = None
        if any(c != "" for c in cells):
            box = []
            for name, cell in zip(COORDINATES, cells):
                if cell == "":
                    problems.append(f"{name} is empty (a box needs all 4 of x, y, w, h, or none)")
                    break
                value, problem = _csv_number(name, cell)
                if value is None:
                    problems.append(str(problem))
                    break
                box.append(value)
        yield Record(label, row[columns["sample_id"]], box, fields, problems[0] if problems else None)


def _is_text(kind: pa.DataType) -> bool:
    """Strings, large strings, or a dictionary of them (pandas writes ``category`` columns so)."""
    if pa.types.is_dictionary(kind):
        kind = kind.value_type
    return pa.types.is_string(kind) or pa.types.is_large_string(kind)


def _is_number(kind: pa.DataType) -> bool:
    return pa.types.is_integer(kind) or pa.types.is_floating(kind)


def read_parquet(path: Path, stream: bytes | None = None) -> tuple[Reading, dict[str, Any], str | None]:
    """A predictions Parquet file (``stream``: the bytes of a pipe), its columns checked and cast
    to the common types, with its run metadata (Parquet key ``llmrg_run``) and where that came from."""
    import pyarrow.parquet as pq

    try:
        handle = pq.ParquetFile(path if stream is None else pa.BufferReader(stream))
        schema = handle.schema_arrow
        table = handle.read(columns=[n for n in ("sample_id", "box", *OPTIONAL_FIELDS) if n in schema.names])
    except (pa.ArrowException, OSError) as error:
        raise InputError(path, f"not a readable Parquet file ({error})") from None
    meta: dict[str, Any] = {}
    raw_meta = (schema.metadata or {}).get(RUN_METADATA_KEY)
    if raw_meta:
        try:
            meta = json.loads(raw_meta)
        except ValueError:
            raise InputError(path, "Parquet metadata 'llmrg_run' is not valid JSON") from None
        if not isinstance(meta, dict):
            raise InputError(path, "Parquet metadata 'llmrg_run' must be a JSON object")
    for name in ("sample_id", "box"):
        if name not in table.column_names:
            raise InputError(
                path, f"has no {name!r} column (expected sample_id: string, box: list<float64> [x, y, w, h])"
            )
    if table.num_rows == 0:
        raise InputError(path, "has no predictions (0 rows)")
    ids_type, box_type = table.schema.field("sample_id").type, table.schema.field("box").type
    if not _is_text(ids_type):
        raise InputError(path, f"column 'sample_id' has type {ids_type}, expected string")
    if not (pa.types.is_list(box_type) or pa.types.is_large_list(box_type) or pa.types.is_fixed_size_list(box_type)):
        raise InputError(path, f"column 'box' has type {box_type}, expected a list of 4 numbers [x, y, w, h]")
    if not _is_number(box_type.value_type):
        raise InputError(path, f"column 'box' holds {box_type.value_type} values, expected numbers")
    for name in (n for n in OPTIONAL_FIELDS if n in table.column_names):
        kind = table.schema.field(name).type
        number = name in NUMBER_FIELDS
        if not ((_is_number(kind) if number else _is_text(kind)) or pa.types.is_null(kind)):
            raise InputError(path, f"column {name!r} has type {kind}, expected {'a number' if number else 'a string'}")
    table = pa.table({n: table.column(n).cast(_SCHEMA.field(n).type) for n in table.column_names})
    source = f"{path.name} (Parquet metadata llmrg_run)" if raw_meta else None
    return _table_reading(table, "parquet", "row {}".format), meta, source


def read_csv(path: Path, data: bytes) -> Reading:
    """A CSV file: arrow's reading when it takes the file, else its records one by one."""
    text, header = csv_text(path, data)
    table = csv_table(data, text, header)
    if table is None:
        return records_reading(list(csv_records(text)), "csv", "has no predictions (only a header)")
    return _table_reading(table, "csv", lambda row: f"line {row + 2}", "has no predictions (only a header)")
