"""Strict validation of predictions and data files: every error is one line naming file, record, id and problem."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scorer_data import make_rows, perfect, write_jsonl, write_split

from evaluators import load_predictions, score_predictions
from llmrg_data.errors import InputError
from llmrg_data.schema import provenance, rows_to_table, with_metadata

GOOD = '{"sample_id": "a", "box": [1, 2, 3, 4]}'


def _error(path: Path, **kwargs: str) -> str:
    with pytest.raises(InputError) as info:
        load_predictions(path, **kwargs)
    line = info.value.line()
    assert "\n" not in line
    assert line.startswith(str(path)) or line.startswith(str(path.with_suffix(".meta.json")))
    return line


JSONL_CASES = [
    ('{"sample_id": "b", "box": null}', "line 2 (sample_id b): box is null without an 'error'"),
    ('{"sample_id": "b", "box": [1, 2, "3", 4]}', "line 2 (sample_id b): box[2] must be a number, got a string ('3')"),
    ('{"sample_id": "b", "box": [1, 2, NaN, 4]}', "line 2 (sample_id b): box[2] is nan (must be finite)"),
    ('{"sample_id": "b", "box": [Infinity, 2, 3, 4]}', "line 2 (sample_id b): box[0] is inf (must be finite)"),
    ('{"sample_id": "b", "box": [1e400, 2, 3, 4]}', "line 2 (sample_id b): box[0] is inf (must be finite)"),
    (
        '{"sample_id": "b", "box": {"x": 1}}',
        "line 2 (sample_id b): box must be a list of 4 numbers [x, y, w, h], got an object",
    ),
    (
        '{"sample_id": "b", "box": "1,2,3,4"}',
        "line 2 (sample_id b): box must be a list of 4 numbers [x, y, w, h], got a string",
    ),
    (
        '{"sample_id": "b", "box": [1, 2, 3]}',
        "line 2 (sample_id b): box must be exactly 4 numbers [x, y, w, h], got 3 values [1, 2, 3]",
    ),
    ('{"sample_id": "b", "box": [1, 2, 3, 4, 5]}', "got 5 values [1, 2, 3, 4, 5]"),
    (
        '{"sample_id": "b", "box": [1, true, 3, 4]}',
        "line 2 (sample_id b): box[1] must be a number, got a boolean (true)",
    ),
    ('{"sample_id": "b", "box": [1, null, 3, 4]}', "line 2 (sample_id b): box[1] must be a number, got null"),
    (
        '{"sample_id": "b", "box": [[1], 2, 3, 4]}',
        "line 2 (sample_id b): box[0] must be a number, got a list of 1 value",
    ),
    ('{"sample_id": "b", "box": [1, 2, [3, 4], 4]}', "box[2] must be a number, got a list of 2 values"),
    (
        '{"sample_id": "b", "box": [1, 2, 0, 4]}',
        "line 2 (sample_id b): box [1, 2, 0, 4] has w=0, h=4: width and height must be > 0",
    ),
    ('{"sample_id": "b", "box": [1, 2, 3, -4]}', "has w=3, h=-4: width and height must be > 0"),
    ('{"sample_id": "b", "box": [1, 2, 3e7, 4]}', "line 2 (sample_id b): box[2] = 3e+07 is absurd"),
    ('{"sample_id": "a", "box": [1, 2, 3, 4]}', "line 2 (sample_id a): duplicate sample_id (first at line 1)"),
    ('{"sample_id": 7, "box": [1, 2, 3, 4]}', "line 2: sample_id must be a string, got 7"),
    ('{"sample_id": "", "box": [1, 2, 3, 4]}', "line 2: sample_id is empty"),
    ('{"box": [1, 2, 3, 4]}', "line 2: has no sample_id"),
    ('{"sample_id": "b"}', "line 2 (sample_id b): has no 'box' key"),
    ('{"sample_id": "b", "box": [1, 2, 3, 4]', "line 2: not valid JSON"),
    ('{"sample_id": "b', "line 2: not valid JSON (Unterminated string starting at column 15)"),  # not "at at"
    ("[1, 2, 3, 4]", 'line 2: expected an object {"sample_id": ..., "box": [x, y, w, h]}, got an array'),
    (
        '{"sample_id": "b", "box": [1, 2, 3, 4]} {"sample_id": "c", "box": [1, 2, 3, 4]}',
        "line 2: not valid JSON (Extra data",
    ),
    ('{"sample_id": "b", "box": [1, 2, 3, 4], "box": [5, 6, 7, 8]}', "line 2: key 'box' appears twice in one object"),
    (
        '{"sample_id": "b", "box": [1, 2, 3, 4], "score": "high"}',
        "line 2 (sample_id b): score must be a number or null, got a string ('high')",
    ),
    ('{"sample_id": "b", "box": [1, 2, 3, 4], "score": NaN}', "line 2 (sample_id b): score is nan (must be finite)"),
    (
        '{"sample_id": "b", "box": [1, 2, 3, 4], "object_id": 3}',
        "line 2 (sample_id b): object_id must be a string or null, got 3",
    ),
    ('{"sample_id": "b", "box": null, "error": ""}', "box is null without an 'error'"),
]


@pytest.mark.parametrize(("line", "message"), JSONL_CASES, ids=[c[1][:40] for c in JSONL_CASES])
def test_jsonl_errors(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "p.jsonl"
    path.write_text(GOOD + "\n" + line + "\n")
    assert message in _error(path)


def test_null_box_with_error_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "p.jsonl"
    path.write_text(GOOD + '\n{"sample_id": "b", "box": null, "error": "parse_failure"}\n')
    preds = load_predictions(path)
    assert preds.has_box.tolist() == [True, False]


def test_every_later_problem_is_counted(tmp_path: Path) -> None:
    path = tmp_path / "p.jsonl"
    path.write_text(
        GOOD
        + '\n{"sample_id": "b", "box": [1]}\n{"sample_id": "c", "box": []}\n{"sample_id": "a", "box": [1, 1, 1, 1]}\n'
    )
    line = _error(path)
    assert "line 2 (sample_id b): box must be exactly 4 numbers" in line
    assert line.endswith("(and 2 more problems in this file)")


def test_a_problem_deep_in_a_large_file_is_found_by_line(tmp_path: Path) -> None:
    lines = [json.dumps({"sample_id": f"id{i}", "box": [i % 500, 10.5, 20, 30]}) for i in range(20000)]
    lines[14321] = json.dumps({"sample_id": "id14321", "box": [1, 2, 3, 0]})
    path = tmp_path / "big.jsonl"
    path.write_text("\n".join(lines) + "\n")
    assert "line 14322 (sample_id id14321): box [1, 2, 3, 0] has w=3, h=0" in _error(path)
    lines[14321] = json.dumps({"sample_id": "id14321", "box": [1, 2, 3, 4]})
    path.write_text("\n".join(lines) + "\n\n")  # a trailing blank line is fine
    assert len(load_predictions(path)) == 20000


def test_xyxy_boxes_must_not_be_empty(tmp_path: Path) -> None:
    path = tmp_path / "p.jsonl"
    path.write_text('{"sample_id": "a", "box": [10, 10, 5, 20]}\n')
    assert "box [10, 10, 5, 20] is empty: x2 must exceed x1 and y2 must exceed y1 (xyxy)" in _error(
        path, box_format="xyxy"
    )
    path.write_text('{"sample_id": "a", "box": [10, 10, 15, 20]}\n')
    assert load_predictions(path, box_format="xyxy").boxes.tolist() == [[10.0, 10.0, 5.0, 10.0]]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "is empty"),
        (b"  \n\n ", "is empty"),
        (b'\xff\xfe{"sample_id": 1}\n', "not valid"),
    ],
)
def test_empty_and_unreadable_files(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "p.jsonl"
    path.write_bytes(content)
    assert message in _error(path)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    assert _error(tmp_path / "nope.jsonl").endswith("nope.jsonl: file not found")
    folder = tmp_path / "dir.jsonl"
    folder.mkdir()
    assert "is a directory, expected a predictions file" in _error(folder)


def test_unknown_format(tmp_path: Path) -> None:
    path = tmp_path / "p.txt"
    path.write_text("hello world\n")
    assert "unknown predictions format" in _error(path)


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        ("[[1, 2, 3, 4]]", "expected the Talk2Car object {command_token: [x, y, w, h]}, got an array"),
        ("42", "expected the Talk2Car object"),
        ("{}", "has no predictions (empty object)"),
        ('{"tok": null}', "key 'tok' (sample_id tok): box is null (the Talk2Car dict format has no 'error')"),
        ('{"tok": [1, 2, 3]}', "key 'tok' (sample_id tok): box must be exactly 4 numbers"),
        ('{"tok": [1, 2, 3, 4], "tok": [1, 2, 3, 4]}', "duplicate sample_id (key 'tok' appears twice)"),
        ('{"tok": [1, 2, 3, 4],', "not valid JSON"),
        ('{"tok": [1, 2, 3, 4], "to', "not valid JSON (Unterminated string starting at line 1 column 23)"),
    ],
)
def test_talk2car_dict_errors(tmp_path: Path, payload: str, message: str) -> None:
    path = tmp_path / "p.json"
    path.write_text(payload)
    assert message in _error(path)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("sample_id,x,y\na,1,2\n", "line 1: CSV header must have sample_id,x,y,w,h; missing w, h"),
        (
            "sample_id;x;y;w;h\na;1;2;3;4\n",
            "missing sample_id, x, y, w, h (the header is separated by ';': use commas)",
        ),
        ("sample_id,x,y,w,h\na,1,2,abc,4\n", "line 2 (sample_id a): w must be a number, got 'abc'"),
        (
            "sample_id,x,y,w,h\na,1,2,,4\n",
            "line 2 (sample_id a): w is empty (a box needs all 4 of x, y, w, h, or none)",
        ),
        ("sample_id,x,y,w,h\na,1,2,3,4\nb,1,2,3\n", "line 3: has 4 fields, the header has 5"),
        ("sample_id,x,y,w,h\n", "has no predictions (only a header)"),
        ("sample_id,x,y,w,h\na,nan,2,3,4\n", "line 2 (sample_id a): box[0] is nan (must be finite)"),
        ("sample_id,x,y,w,h\na,1,2,3,4\na,1,2,3,4\n", "line 3 (sample_id a): duplicate sample_id (first at line 2)"),
        ("sample_id,x,y,w,h\na,,,,\n", "line 2 (sample_id a): box is null without an 'error'"),
    ],
)
def test_csv_errors(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "p.csv"
    path.write_text(body)
    assert message in _error(path)


def test_csv_null_box_with_error(tmp_path: Path) -> None:
    path = tmp_path / "p.csv"
    path.write_text("sample_id,x,y,w,h,error\na,1,2,3,4,\nb,,,,,parse_failure\n")
    preds = load_predictions(path)
    assert preds.has_box.tolist() == [True, False]
    assert preds.fields["error"].to_pylist() == [None, "parse_failure"]


def test_parquet_errors(tmp_path: Path) -> None:
    path = tmp_path / "p.parquet"
    path.write_bytes(b"not parquet at all")
    assert "not a readable Parquet file" in _error(path)
    pq.write_table(pa.table({"sample_id": ["a"], "x": [1.0]}), path)
    assert "has no 'box' column" in _error(path)
    pq.write_table(pa.table({"sample_id": ["a"], "box": ["1,2,3,4"]}), path)
    assert "column 'box' has type string, expected a list of 4 numbers" in _error(path)
    pq.write_table(pa.table({"sample_id": [1], "box": [[1.0, 2.0, 3.0, 4.0]]}), path)
    assert "column 'sample_id' has type int64, expected string" in _error(path)
    pq.write_table(pa.table({"sample_id": ["a", "b"], "box": [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0]]}), path)
    assert "row 1 (sample_id b): box must be exactly 4 numbers" in _error(path)
    pq.write_table(
        pa.table({"sample_id": ["a", "b"], "box": [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, float("nan"), 4.0]]}), path
    )
    assert "row 1 (sample_id b): box[2] is nan (must be finite)" in _error(path)
    pq.write_table(pa.table({"sample_id": ["a", "a"], "box": [[1, 2, 3, 4], [1, 2, 3, 4]]}), path)
    assert "row 1 (sample_id a): duplicate sample_id (first at row 0)" in _error(path)


def test_bad_sidecar_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    path.write_text(GOOD + "\n")
    (tmp_path / "run.meta.json").write_text("{not json")
    assert "run.meta.json: run metadata is not valid JSON" in _error(path)
    (tmp_path / "run.meta.json").write_text("[1]")
    assert "run metadata must be a JSON object" in _error(path)


def test_unknown_box_format() -> None:
    with pytest.raises(InputError, match="unknown box format 'cxcywh'"):
        load_predictions("x.jsonl", box_format="cxcywh")


def _bad_split(path: Path, change: object) -> Path:
    """A 3-row split written past the schema's own checks, with ``change(table) -> table`` applied."""
    table = with_metadata(rows_to_table(make_rows(3)), provenance("demo", "test", []))
    pq.write_table(change(table), path)  # type: ignore[operator]
    return path


def _replace(name: str, values: list, kind: pa.DataType | None = None) -> object:
    def change(table: pa.Table) -> pa.Table:
        index = table.schema.get_field_index(name)
        return table.set_column(
            index,
            name if kind is None else pa.field(name, kind),
            pa.array(values, kind or table.schema.field(name).type),
        )

    return change


DATA_CASES = [
    (lambda t: pa.table({"x": [1]}), "has no llmrg_data metadata: not a file written by llmrg-data prepare"),
    (
        lambda t: t.replace_schema_metadata({**t.schema.metadata, b"llmrg_data": b'{"schema_version": "9.0"}'}),
        "schema version 9.0 is not compatible",
    ),
    (lambda t: t.drop_columns(["target_box", "expression"]), "missing columns ['expression', 'target_box']"),
    (lambda t: t.slice(0, 0), "has no rows"),
    (_replace("sample_id", ["s00000", "s00001", "s00001"]), "duplicate sample_id 's00001'"),
    (_replace("frame_id", ["f0", None, "f1"]), "column 'frame_id' has nulls"),
    (  # checked beside the other checks, and still reported first
        lambda t: _replace("target_box", [[1.0, 1.0, 5.0, 5.0], [1.0, 1.0, 0.0, 5.0], [1.0, 1.0, 5.0, 5.0]])(
            _replace("sample_id", ["s00000", "s00001", "s00001"])(t)
        ),
        "duplicate sample_id 's00001'",
    ),
    (
        _replace("target_box", [[1.0, 1.0, 5.0, 5.0], [1.0, 1.0, 0.0, 5.0], [1.0, 1.0, 5.0, 5.0]]),
        "row 1 (sample_id s00001): target_box has a non-positive size",
    ),
    (_replace("image_width", [1600, 0, 1600]), "row 1 (sample_id s00001): image size is not positive"),
    (_replace("image_height", [900, 900, None]), "row 2 (sample_id s00002): image size is missing"),
    (_replace("sample_id", ["s00000", None, "s00002"]), "column 'sample_id' has nulls"),
    (
        _replace("target_box", [[1.0, 1.0, 5.0, 5.0], [1.0, None, 5.0, 5.0], [1.0, 1.0, 5.0, 5.0]]),
        "row 1 (sample_id s00001): target_box must be 4 finite numbers",
    ),
    (
        _replace("target_box", [[1.0, 1.0, 5.0, 5.0], [1.0, 1.0, 5.0], [1.0, 1.0, 5.0, 5.0]]),
        "row 1 (sample_id s00001): target_box must have 4 numbers",
    ),
    (
        _replace("image_width", ["1600", "1600", "1600"], pa.string()),
        "column 'image_width' has type string, expected int32",
    ),
]


@pytest.mark.parametrize(("change", "message"), DATA_CASES)
def test_data_file_errors(tmp_path: Path, change: object, message: str) -> None:
    data = _bad_split(tmp_path / "test.parquet", change)
    preds = tmp_path / "p.jsonl"
    preds.write_text("".join(json.dumps({"sample_id": f"s{i:05d}", "box": [1, 1, 5, 5]}) + "\n" for i in range(3)))
    with pytest.raises(InputError) as info:
        score_predictions(preds, data, n_boot=0)
    line = info.value.line()
    assert "\n" not in line and line.startswith(str(data)) and message in line, line


def test_a_parquet_file_that_is_not_a_prepared_split_is_one_line_at_the_terminal(tmp_path: Path) -> None:
    import subprocess
    import sys

    data = _bad_split(tmp_path / "plain.parquet", lambda t: pa.table({"x": [1]}))
    preds = tmp_path / "p.jsonl"
    preds.write_text(GOOD + "\n")
    command = [sys.executable, "-m", "llmrg_data.cli.main", "score", str(preds), "--data", str(data)]
    proc = subprocess.run(command, capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip() == f"error: {data}: has no llmrg_data metadata: not a file written by llmrg-data prepare"


def test_tags_from_a_dictionary_encoded_column(tmp_path: Path) -> None:
    tags = pa.array(["color,spatial", "color", ""]).dictionary_encode()
    data = _bad_split(tmp_path / "test.parquet", lambda t: t.append_column("llm_tags", tags))
    preds = tmp_path / "p.jsonl"
    preds.write_text(
        "".join(json.dumps({"sample_id": f"s{i:05d}", "box": [100, 100, 100, 100]}) + "\n" for i in range(3))
    )
    result = score_predictions(preds, data, tags_column="llm_tags", n_boot=0).to_dict()
    assert {k: v["n"] for k, v in result["breakdowns"]["expression_type"].items()} == {
        "color": 2,
        "spatial": 1,
        "(none)": 1,
    }


@pytest.mark.parametrize(
    ("options", "message"), [({"n_boot": -1}, "n_boot must be >= 0, got -1"), ({"seed": -1}, "seed must be >= 0")]
)
def test_bootstrap_options_are_checked_before_reading(tmp_path: Path, options: dict, message: str) -> None:
    from evaluators import compare_predictions

    preds = tmp_path / "p.jsonl"
    preds.write_text(GOOD + "\n")
    missing_data = tmp_path / "absent.parquet"  # never read: the options fail first
    with pytest.raises(InputError, match=message):
        score_predictions(preds, missing_data, **options)
    with pytest.raises(InputError, match=message):
        compare_predictions({"a": preds, "b": preds}, missing_data, **options)


def test_a_negative_seed_is_a_usage_error_at_the_terminal(tmp_path: Path) -> None:
    import subprocess
    import sys

    command = [sys.executable, "-m", "llmrg_data.cli.main", "score", "p.jsonl", "--data", "d.parquet", "--seed", "-1"]
    proc = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "--seed" in proc.stderr


def test_leading_blank_lines_longer_than_the_format_sniff(tmp_path: Path) -> None:
    path = tmp_path / "p.jsonl"
    path.write_text("\n" * 6000 + GOOD + "\n")  # 6,000 blank bytes: more than the 4,096 first read
    assert load_predictions(path).sample_ids.to_pylist() == ["a"]
    path.write_text("\n" * 6000 + '{"sample_id": "a", "box": [1, 2, 3]}\n')
    assert "line 6001 (sample_id a): box must be exactly 4 numbers" in _error(path)
    path.write_text("\n \t" * 3000)
    assert _error(path) == f"{path}: is empty"


@pytest.mark.skipif(not Path("/dev/stdin").exists(), reason="needs /dev/stdin")
@pytest.mark.parametrize("kind", ["jsonl", "parquet"])
def test_predictions_from_a_pipe_are_read_once_and_hashed(tmp_path: Path, kind: str) -> None:
    import hashlib
    import subprocess
    import sys

    rows = make_rows(30, frames=12)
    data = write_split(tmp_path / "d", rows)
    file = write_jsonl(tmp_path / "p.jsonl", perfect(rows))
    if kind == "parquet":
        records = perfect(rows)
        file = tmp_path / "p.parquet"
        table = pa.table({"sample_id": [r["sample_id"] for r in records], "box": [r["box"] for r in records]})
        pq.write_table(table, file)
    payload = file.read_bytes()
    outputs = {}
    for name, source, stdin in (("piped", "/dev/stdin", payload), ("plain", str(file), None)):
        out = tmp_path / f"{name}.json"
        command = [
            sys.executable,
            "-m",
            "llmrg_data.cli.main",
            "score",
            source,
            "--data",
            str(data),
            "--json",
            str(out),
        ]
        done = subprocess.run(command, input=stdin, capture_output=True, timeout=120)  # a second read would hang
        assert done.returncode == 0, done.stderr
        outputs[name] = json.loads(out.read_text())
    piped, plain = outputs["piped"], outputs["plain"]
    assert piped["provenance"]["predictions_sha256"] == hashlib.sha256(payload).hexdigest()
    assert piped["provenance"]["predictions_format"] == kind
    keys = ("n", "hits", "ci95", "breakdowns")
    assert {k: piped[k] for k in keys} == {k: plain[k] for k in keys}


def test_data_that_is_not_a_file_or_a_folder_is_named_so(tmp_path: Path) -> None:
    rows = make_rows(3)
    pred = write_jsonl(tmp_path / "p.jsonl", perfect(rows))
    with pytest.raises(InputError, match="/dev/null: is not a regular file or a folder: expected a prepared .parquet"):
        score_predictions(pred, "/dev/null", n_boot=0)
