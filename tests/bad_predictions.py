"""Seeded bad (and a few good) predictions files in every format, for the validation's golden test.

    for case in bad_cases():           # several hundred, the same for the same seed
        path = case.write(tmp_path)    # the file (.jsonl, .json, .csv or .parquet)
        load_predictions(path, box_format=case.box_format)

Every rule of :mod:`evaluators.predictions` is broken somewhere, in every format, as xywh and as
xyxy, with 1-3 problems in one record, duplicates of valid and of invalid records, blank lines,
huge integers, NaN and infinities, booleans, nested lists, and the first bad record late in a
large file. A value written as the string ``"@raw:TEXT"`` is put into the JSON as ``TEXT`` itself
(``1e400``, a line that is not JSON).
"""

from __future__ import annotations

import json
import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

RAW = "@raw:"
NAN, INF = float("nan"), float("inf")


@dataclass
class Case:
    """One predictions file to load: its name, format suffix, content and box format."""

    name: str
    suffix: str
    content: Any  # text for JSON/CSV; a list of column dicts for Parquet
    box_format: str = "xywh"

    def write(self, folder: Path) -> Path:
        """Write the file into ``folder`` and return its path."""
        path = folder / f"{self.name}{self.suffix}"
        if self.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            columns, types = self.content
            fields = [pa.field(name, _arrow_type(types.get(name, "string"))) for name in columns]
            arrays = [pa.array(values, type=f.type) for f, values in zip(fields, columns.values())]
            table = pa.table(arrays, schema=pa.schema(fields))
            if "sample_id" in types and types["sample_id"] == "dictionary":
                table = table.set_column(0, "sample_id", table.column("sample_id").dictionary_encode())
            pq.write_table(table, path)
        else:
            path.write_text(self.content, encoding="utf-8")
        return path


def _arrow_type(name: str) -> Any:
    import pyarrow as pa

    return {
        "string": pa.string(),
        "dictionary": pa.string(),
        "float": pa.float64(),
        "list": pa.list_(pa.float64()),
        "large_list": pa.large_list(pa.float64()),
        "fixed": pa.list_(pa.float64(), 4),
        "int_list": pa.list_(pa.int64()),
    }[name]


def _dumps(value: Any) -> str:
    text = json.dumps(value)
    while f'"{RAW}' in text:  # "@raw:1e400" -> 1e400
        start = text.index(f'"{RAW}')
        end = text.index('"', start + 1)
        text = text[:start] + text[start + len(RAW) + 1 : end] + text[end + 1 :]
    return text


def _good_box(rng: random.Random, box_format: str) -> list[float | int]:
    x, y = rng.choice([rng.randint(0, 1500), round(rng.uniform(0, 1500), 2)]), rng.randint(0, 800)
    w, h = rng.randint(1, 300), round(rng.uniform(0.5, 200), 1)
    return [x, y, x + w, y + h] if box_format == "xyxy" else [x, y, w, h]


# -- one broken record: each mutation changes a record dict (None: the key is removed) ---------------------

BAD_ELEMENTS = ["3", True, False, None, [3], [1, 2], {"v": 1}, NAN, INF, -INF, f"{RAW}1e400", f"{RAW}-1e400"]
BAD_ELEMENTS += [10**400, -(10**400), 10**301, 3e7, -2e5, 1e301, 100001]


def _box_element(rng: random.Random, record: dict[str, Any]) -> None:
    box = record.get("box")
    if isinstance(box, list) and len(box) == 4:
        box[rng.randrange(4)] = rng.choice(BAD_ELEMENTS)


def _box_shape(rng: random.Random, record: dict[str, Any]) -> None:
    record["box"] = rng.choice([{"x": 1}, "1,2,3,4", 7, True, [], [1, 2, 3], [1, 2, 3, 4, 5], [[1, 2, 3, 4]], None])


def _box_size(rng: random.Random, record: dict[str, Any]) -> None:
    box = record.get("box")
    if isinstance(box, list) and len(box) == 4:
        box[rng.choice([2, 3])] = rng.choice([0, -4, -0.5, box[0], box[1]])


def _sample_id(rng: random.Random, record: dict[str, Any]) -> None:
    choice = rng.choice(["drop", None, 7, True, "", ["a"], {"a": 1}, 1.5])
    if choice == "drop":
        record.pop("sample_id", None)
    else:
        record["sample_id"] = choice


def _field(rng: random.Random, record: dict[str, Any]) -> None:
    name = rng.choice(["score", "score", "object_id", "raw_output", "reasoning", "error", "fallback"])
    if name == "score":
        record[name] = rng.choice(["high", True, NAN, INF, -INF, [1], {"a": 1}, None, 0.5, f"{RAW}1e400"])
    else:
        record[name] = rng.choice([3, True, 1.5, ["x"], {"a": 1}, None, "ok"])


def _null_box(rng: random.Random, record: dict[str, Any]) -> None:
    record["box"] = None
    choice = rng.choice(["none", "", "parse_failure", 3])
    if choice != "none":
        record["error"] = choice


def _no_box(rng: random.Random, record: dict[str, Any]) -> None:
    record.pop("box", None)


MUTATIONS: list[Callable[[random.Random, dict[str, Any]], None]] = [
    _box_element,
    _box_element,
    _box_shape,
    _box_size,
    _sample_id,
    _field,
    _null_box,
    _no_box,
]
BAD_LINES = [
    '{"sample_id": "zz", "box": [1, 2, 3, 4]',
    '{"sample_id": "zz',
    "[1, 2, 3, 4]",
    "42",
    "null",
    '"text"',
    '{"sample_id": "zz", "box": [1, 2, 3, 4]} {"sample_id": "zy", "box": [1, 2, 3, 4]}',
    '{"sample_id": "zz", "box": [1, 2, 3, 4], "box": [5, 6, 7, 8]}',
    '{"sample_id": "zz", "box": [1, 2, 3, 4], "sample_id": "zz"}',
    "{sample_id: 1}",
    '{"sample_id": "zz", "box": [1, 2, 3, 4],}',
]


def _records(rng: random.Random, rows: int, box_format: str, optional: bool) -> list[dict[str, Any]]:
    records: list[dict[str, Any]] = []
    for index in range(rows):
        record: dict[str, Any] = {"sample_id": f"s{index:05d}", "box": _good_box(rng, box_format)}
        if optional and rng.random() < 0.5:
            record["score"] = round(rng.random(), 3)
        if optional and rng.random() < 0.2:
            record.update(box=None, error="parse_failure")
        if optional and rng.random() < 0.2:
            record["raw_output"] = "answer: 1"
        records.append(record)
    return records


def _break(rng: random.Random, records: list[dict[str, Any]], bad_rows: int) -> None:
    """Break ``bad_rows`` records with 1-3 mutations each, some as duplicates of an earlier one."""
    for _ in range(bad_rows):
        index = rng.randrange(len(records))
        record = records[index]
        for _ in range(rng.choice([1, 1, 2, 3])):
            mutation = rng.choice([*MUTATIONS, None])  # None: a duplicate id
            if mutation is None:
                if index:
                    record["sample_id"] = records[rng.randrange(index)].get("sample_id", "s00000")
            else:
                mutation(rng, record)


def _jsonl_case(rng: random.Random, number: int, box_format: str) -> Case:
    rows = rng.choice([1, 2, 3, 5, 8, 20, 60])
    records = _records(rng, rows, box_format, optional=rng.random() < 0.6)
    _break(rng, records, rng.choice([0, 1, 1, 2, 3]))
    lines = [_dumps(r) for r in records]
    if rng.random() < 0.25:
        line = rng.choice(BAD_LINES)
        if line == "null" and len(lines) == 1:
            line = "42"  # (a first line `null` crashes the old code: pyarrow's JSON reader segfaults)
        lines[rng.randrange(1 if line == "null" else 0, len(lines))] = line
    if rng.random() < 0.3:
        for _ in range(rng.randint(1, 3)):
            lines.insert(rng.randrange(len(lines) + 1), rng.choice(["", "  ", "\t"]))
    ending = rng.choice(["\n", "", "\n\n"])
    return Case(f"jsonl{number:04d}", ".jsonl", "\n".join(lines) + ending, box_format)


def _talk2car_case(rng: random.Random, number: int, box_format: str) -> Case:
    rows = rng.choice([1, 2, 4, 10, 40])
    payload: dict[str, Any] = {f"tok{index:04d}": _good_box(rng, box_format) for index in range(rows)}
    keys = list(payload)
    for _ in range(rng.choice([1, 1, 2, 3])):
        key = rng.choice(keys)
        record = {"box": payload[key]}
        rng.choice([_box_element, _box_element, _box_shape, _box_size])(rng, record)
        payload[key] = record["box"]
    if rng.random() < 0.1:
        payload[""] = _good_box(rng, box_format)
    return Case(f"t2c{number:04d}", ".json", _dumps(payload), box_format)


CSV_CELLS = ["abc", "", " ", "nan", "inf", "-inf", "1e400", "NaN", "1e7", "-200000", "0", "-3", "true", "1,5"]


def _csv_case(rng: random.Random, number: int, box_format: str) -> Case:
    rows = rng.choice([1, 2, 4, 10, 40])
    columns = ["sample_id", "x", "y", "w", "h"] + rng.sample(["score", "error", "object_id"], rng.randint(0, 3))
    rng.shuffle(columns)
    lines = [",".join(columns)]
    for index in range(rows):
        box = [str(v) for v in _good_box(rng, box_format)]
        cells = {"sample_id": f"s{index:04d}", "x": box[0], "y": box[1], "w": box[2], "h": box[3]}
        cells |= {"score": str(round(rng.random(), 2)), "error": "", "object_id": "o1"}
        lines.append(",".join(cells[c] for c in columns))
    for _ in range(rng.choice([0, 1, 1, 2, 3])):
        index = rng.randrange(1, len(lines))
        cells_list = lines[index].split(",")
        for _ in range(rng.choice([1, 1, 2])):
            what = rng.choice(["cell", "cell", "id", "fields", "nullbox", "dup"])
            if what == "cell":
                position = columns.index(rng.choice(["x", "y", "w", "h", "score"] if "score" in columns else "xywh"))
                if position < len(cells_list):  # (a row may have lost fields)
                    cells_list[position] = rng.choice(CSV_CELLS)
            elif what == "id":
                if columns.index("sample_id") < len(cells_list):
                    cells_list[columns.index("sample_id")] = rng.choice(["", " ", '"a,b"'])
            elif what == "fields":
                cells_list = cells_list[:-1] if rng.random() < 0.5 else cells_list + ["extra"]
            elif what == "nullbox":
                for name in "xywh":
                    if columns.index(name) < len(cells_list):
                        cells_list[columns.index(name)] = ""
                if "error" in columns and rng.random() < 0.5 and columns.index("error") < len(cells_list):
                    cells_list[columns.index("error")] = "parse_failure"
            elif index > 1 and columns.index("sample_id") < len(cells_list):
                cells_list[columns.index("sample_id")] = f"s{rng.randrange(index - 1):04d}"
        lines[index] = ",".join(cells_list)
    if rng.random() < 0.25:
        lines.insert(rng.randrange(1, len(lines) + 1), "")
    return Case(f"csv{number:04d}", ".csv", "\n".join(lines) + rng.choice(["\n", ""]), box_format)


PARQUET_BAD_BOXES: list[Any] = [None, [], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0, 4.0, 5.0], [1.0, None, 3.0, 4.0]]
PARQUET_BAD_BOXES += [[NAN, 2.0, 3.0, 4.0], [1.0, 2.0, INF, 4.0], [1.0, 2.0, 3e7, 4.0], [1.0, 2.0, 0.0, 4.0]]
PARQUET_BAD_BOXES += [[1.0, 2.0, 3.0, -1.0], [-2e5, None, NAN, 0.0], [1e301, 2.0, 3.0, 4.0]]


def _parquet_case(rng: random.Random, number: int, box_format: str) -> Case:
    rows = rng.choice([1, 2, 4, 10, 40])
    ids: list[str | None] = [f"s{index:04d}" for index in range(rows)]
    boxes: list[Any] = [[float(v) for v in _good_box(rng, box_format)] for _ in range(rows)]
    scores: list[float | None] = [round(rng.random(), 2) for _ in range(rows)]
    errors: list[str | None] = [None] * rows
    for _ in range(rng.choice([0, 1, 1, 2, 3])):
        index = rng.randrange(rows)
        what = rng.choice(["box", "box", "box", "id", "score", "null_with_error", "dup"])
        if what == "box":
            boxes[index] = rng.choice(PARQUET_BAD_BOXES)
        elif what == "id":
            ids[index] = rng.choice([None, ""])
        elif what == "score":
            scores[index] = rng.choice([NAN, INF, None])
        elif what == "null_with_error":
            boxes[index], errors[index] = None, rng.choice(["", "parse_failure", None])
        elif index:
            ids[index] = ids[rng.randrange(index)]
    box_type = "list"
    if all(b is not None and len(b) == 4 for b in boxes):
        box_type = rng.choice(["list", "large_list", "fixed"])
    columns: dict[str, list[Any]] = {"sample_id": ids, "box": boxes}
    if rng.random() < 0.5:
        columns["score"] = scores
    if rng.random() < 0.6:
        columns["error"] = errors
    types = {"sample_id": rng.choice(["string", "dictionary"]), "box": box_type, "score": "float"}
    return Case(f"parquet{number:04d}", ".parquet", (columns, types), box_format)


def _big_case(rng: random.Random, number: int, suffix: str) -> Case:
    """A large file whose first bad record is near its end."""
    rows = 3000
    records = _records(rng, rows, "xywh", optional=False)
    bad = rng.randrange(2500, rows)
    records[bad]["box"][rng.randrange(4)] = rng.choice([NAN, 3e7, 0, "4"]) if suffix == ".jsonl" else 0
    if rng.random() < 0.5:
        records[rng.randrange(bad, rows)]["sample_id"] = records[0]["sample_id"]
    if suffix == ".jsonl":
        return Case(f"big{number:04d}", suffix, "\n".join(_dumps(r) for r in records) + "\n")
    lines = ["sample_id,x,y,w,h"] + [",".join([r["sample_id"], *(str(v) for v in r["box"])]) for r in records]
    return Case(f"big{number:04d}", suffix, "\n".join(lines) + "\n")


def bad_cases(seed: int = 27, per_kind: int = 150) -> list[Case]:
    """The cases, the same for the same ``seed``: ``per_kind`` JSONL, CSV, Talk2Car and Parquet files
    each (about a tenth of them valid), then large files."""
    rng = random.Random(seed)
    cases: list[Case] = []
    for _ in range(per_kind):
        for make in (_jsonl_case, _jsonl_case, _csv_case, _talk2car_case, _parquet_case):
            cases.append(make(rng, len(cases), rng.choice(["xywh", "xywh", "xyxy"])))
    cases += [_big_case(rng, len(cases) + number, suffix) for number, suffix in enumerate([".jsonl", ".csv"] * 3)]
    return cases


def outcome(case: Case, folder: Path) -> dict[str, Any]:
    """What :func:`evaluators.load_predictions` makes of ``case``: the error's record and message (and
    whether it names the file), or the number of predictions read."""
    from evaluators import load_predictions
    from llmrg_data.errors import InputError

    path = case.write(folder)
    try:
        predictions = load_predictions(path, box_format=case.box_format)
    except InputError as error:
        return {
            "name": case.name,
            "names_file": error.path == str(path),
            "record": error.record,
            "message": error.message,
        }
    return {"name": case.name, "rows": len(predictions), "has_box": int(predictions.has_box.sum())}


def write_golden(target: Path) -> None:
    """Write the outcome of every case (as the code on the path gives it) to ``target`` as JSON."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        outcomes = [outcome(case, Path(folder)) for case in bad_cases()]
    target.write_text(json.dumps(outcomes, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
