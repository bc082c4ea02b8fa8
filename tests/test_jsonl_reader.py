"""The compiled JSON Lines reader (evaluators/_jsonl.c): what it takes it reads exactly as Python's
json does, and whatever it does not take (or is not JSON) is left to the general reader."""

from __future__ import annotations

import json
import math
import random
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_scorer_support import make_rows, write_jsonl, write_split

from evaluators import jsonl_fast
from evaluators.predictions import OPTIONAL_FIELDS, load_predictions
from llmrg_data.errors import InputError

pytestmark = pytest.mark.skipif(not jsonl_fast.built(), reason="the compiled reader was not built (no C compiler)")

KNOWN = ("sample_id", "box", *OPTIONAL_FIELDS)
STRINGS = ("sample_id", "object_id", "raw_output", "reasoning", "error", "fallback")


def _bits(value: float) -> bytes:
    return struct.pack("<d", value)


class _Pairs:
    """A JSON object as Python's json read it: its (key, value) pairs in order, duplicates kept."""

    def __init__(self, pairs: list[tuple[str, Any]]) -> None:
        self.pairs = pairs


def _not_json(name: str) -> None:
    raise ValueError(f"{name} is not JSON")  # Python's json reads NaN and Infinity; RFC 8259 does not


def _expected(lines: list[bytes]) -> dict[str, list[Any]] | None:
    """What Python's json makes of the lines, as columns, or None where a line is outside the
    reader's shape (not JSON, another key or type, a duplicate key, a blank line ...)."""
    rows: list[dict[str, Any]] = []
    for line in lines:
        try:
            parsed = json.loads(line.decode("utf-8"), object_pairs_hook=_Pairs, parse_constant=_not_json)
        except (ValueError, UnicodeDecodeError):
            return None
        if not isinstance(parsed, _Pairs):
            return None
        pairs = parsed.pairs
        if any(b'"' + key.encode() + b'"' not in line for key, _ in pairs if key.isascii()):
            return None  # a key written with an escape ("sample\u005fid"): valid, but left to arrow
        keys = [k for k, _ in pairs]
        if len(set(keys)) != len(keys) or not set(keys) <= set(KNOWN) or not {"sample_id", "box"} <= set(keys):
            return None
        row = dict(pairs)
        for key, value in row.items():
            if key == "box":
                ok = value is None or (
                    isinstance(value, list)
                    and len(value) == 4
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                )
            elif key == "score":
                ok = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))
            elif key == "sample_id":
                ok = isinstance(value, str)
            else:
                ok = value is None or isinstance(value, str)
            if not ok:
                return None
        for value in [row.get(k) for k in STRINGS]:
            if isinstance(value, str):
                try:
                    value.encode("utf-8")
                except UnicodeEncodeError:  # a lone surrogate from \\ud800: not a string arrow can hold
                    return None
        rows.append(row)
    if not rows:
        return None
    present = [k for k in KNOWN if any(k in r for r in rows)]
    columns: dict[str, list[Any]] = {}
    for key in present:
        values = [r.get(key) for r in rows]
        if key == "box":
            values = [None if v is None else [float(x) for x in v] for v in values]
        elif key == "score":
            values = [None if v is None else float(v) for v in values]
        columns[key] = values
    return columns


def _read(data: bytes) -> dict[str, list[Any]] | None:
    table = jsonl_fast.read_table(data)
    if table is None:
        return None
    table.validate(full=True)
    return {name: table.column(name).to_pylist() for name in table.column_names}


def _same(got: dict[str, list[Any]], want: dict[str, list[Any]]) -> None:
    assert list(got) == list(want)  # the columns that occur, in KNOWN's order
    for key, values in want.items():
        if key == "box":
            assert [None if b is None else [_bits(v) for v in b] for b in got[key]] == [
                None if b is None else [_bits(v) for v in b] for b in values
            ], key
        elif key == "score":
            assert [None if v is None else _bits(v) for v in got[key]] == [
                None if v is None else _bits(v) for v in values
            ], key
        else:
            assert got[key] == values, key


def _check(data: bytes) -> bool:
    """The reader against Python's json on ``data``; True when the reader took it."""
    lines = data.split(b"\n")
    if lines and lines[-1] == b"":
        lines = lines[:-1]
    want = _expected(lines)
    got = _read(data)
    if want is None:
        assert got is None, data
        return False
    assert got is not None, data
    _same(got, want)
    return True


def test_runner_rows_with_every_field_escapes_and_unicode() -> None:
    records = [
        {"sample_id": "a1", "box": [1, 2.5, 30, 4e1], "score": 0.25, "raw_output": 'id 3\n"quoted" \\ tab\t'},
        {"sample_id": "b2", "box": None, "error": "parse_failure", "raw_output": "Ünïcödé — 車 😀 \u0001"},
        {"sample_id": "c3" * 40, "box": [0.1, 0.2, 0.3, 0.4], "object_id": "7", "fallback": "largest"},
        {"sample_id": "d4", "box": [-0.0, 1e-7, 123456789.123, 1.7976931348623157e308], "score": None},
        {"sample_id": "é", "box": [5, 6, 7, 8], "reasoning": "", "object_id": None},
    ]
    for ensure_ascii in (True, False):
        data = "".join(json.dumps(r, ensure_ascii=ensure_ascii) + "\n" for r in records).encode()
        assert _check(data)
    # keys in any order, JSON whitespace (space, tab, CR of CRLF endings) anywhere between tokens
    data = b'\t{ "box" :[ 1 , 2 ,3,4 ] , "sample_id":"x"}\r\n{"sample_id":"y","box":null,"error":"e"}'
    assert _check(data)
    assert _read(data)["box"] == [[1.0, 2.0, 3.0, 4.0], None]


def test_numbers_convert_exactly_as_python_does() -> None:
    rng = random.Random(7)
    texts = [
        "0",
        "-0",
        "0.0",
        "-0.0",
        "-0e0",
        "1e22",
        "1e23",
        "9007199254740993",
        "4.9e-324",
        "2.2250738585072014e-308",
        "1e400",
        "-1e400",
        "1e-400",
        "123456789012345678901234567890",
        "0.1",
        "0.30000000000000004",
        "179769313486231580793728971405303415079934132710037826936173778980444968292764750946649017977587"
        "207096330286416692887910946719565581",
        "1E5",
        "1e+5",
        "1.5E-3",
        "0.000000000000000000001",
    ]
    for _ in range(4000):
        digits = "".join(rng.choice("0123456789") for _ in range(rng.randint(1, 25))).lstrip("0") or "0"
        text = ("-" if rng.random() < 0.3 else "") + digits
        if rng.random() < 0.6:
            text += "." + "".join(rng.choice("0123456789") for _ in range(rng.randint(1, 20)))
        if rng.random() < 0.4:
            text += rng.choice("eE") + rng.choice(["", "+", "-"]) + str(rng.randint(0, 330))
        texts.append(text)
    for start in range(0, len(texts), 4):
        group = (texts[start : start + 4] + ["1", "1", "1"])[:4]
        line = f'{{"sample_id": "s", "box": [{", ".join(group)}], "score": {group[0]}}}'.encode()
        assert _check(line), line
    got = _read(b'{"sample_id": "s", "box": [-0, -0.0, 0, 1]}')
    assert [math.copysign(1, v) for v in got["box"][0][:3]] == [1, -1, 1]  # json's int 0 for "-0"


@pytest.mark.parametrize(
    "line",
    [
        b"",  # a blank line
        b"   ",
        b"[1, 2]",
        b'{"sample_id": "a"}',  # no box
        b'{"box": [1, 2, 3, 4]}',  # no sample_id
        b'{"sample_id": "a", "box": [1, 2, 3, 4], "sample_id": "b"}',  # a duplicate key
        b'{"sample_id": "a", "box": [1, 2, 3, 4], "latency": 3}',  # another key (arrow ignores it)
        b'{"sample\\u005fid": "a", "box": [1, 2, 3, 4]}',  # a key written with an escape
        b'{"sample_id": null, "box": [1, 2, 3, 4]}',
        b'{"sample_id": 5, "box": [1, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [1, 2, 3]}',
        b'{"sample_id": "a", "box": [1, 2, 3, 4, 5]}',
        b'{"sample_id": "a", "box": [1, "2", 3, 4]}',
        b'{"sample_id": "a", "box": [1, true, 3, 4]}',
        b'{"sample_id": "a", "box": {"x": 1}}',
        b'{"sample_id": "a", "box": [NaN, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [Infinity, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [+1, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [.5, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [1., 2, 3, 4]}',
        b'{"sample_id": "a", "box": [01, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [1e, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [-, 2, 3, 4]}',
        b'{"sample_id": "a", "box": [1, 2, 3, 4],}',
        b'{"sample_id": "a", "box": [1, 2, 3, 4]} x',
        b'{"sample_id": "a", "box": [1, 2, 3, 4]}{}',
        b'{"sample_id": "a", "box": [1, 2, 3, 4]',
        b'{"sample_id": "a", "box": [1, 2, 3, 4], "score": "high"}',
        b'{"sample_id": "a", "box": [1, 2, 3, 4], "error": 3}',
        b'{"sample_id": "a\\ud800", "box": [1, 2, 3, 4]}',  # a lone surrogate
        b'{"sample_id": "a\\udc00\\ud800", "box": [1, 2, 3, 4]}',
        b'{"sample_id": "a\\x", "box": [1, 2, 3, 4]}',  # not an escape
        b'{"sample_id": "a\\u12", "box": [1, 2, 3, 4]}',
        b'{"sample_id": "a\tb", "box": [1, 2, 3, 4]}',  # a raw control character
        b'{"sample_id": "a\xc0\xaf", "box": [1, 2, 3, 4]}',  # an overlong UTF-8 sequence
        b'{"sample_id": "a\xed\xa0\x80", "box": [1, 2, 3, 4]}',  # an encoded surrogate
        b'{"sample_id": "a\xf4\x90\x80\x80", "box": [1, 2, 3, 4]}',  # beyond U+10FFFF
        b'{"sample_id": "a\xe2\x82", "box": [1, 2, 3, 4]}',  # a cut sequence
        b'\xef\xbb\xbf{"sample_id": "a", "box": [1, 2, 3, 4]}',  # a byte order mark
        b'{"sample_id": "a", "box": [1, 2, 3, 4]}\x0c',  # not JSON whitespace
        b'{"sample_id": "a", "box": nul}',
    ],
)
def test_what_it_leaves_to_the_general_reader(line: bytes) -> None:
    good = b'{"sample_id": "z", "box": [1, 2, 3, 4]}\n'
    for data in (line, line + b"\n", good + line + b"\n" + good, good + line):
        if data == good:
            continue
        assert _read(data) is None, data
        _check(data)


def test_mutated_lines_are_read_as_json_reads_them_or_left() -> None:
    """Random one-byte edits of valid rows: whatever the reader takes, Python's json reads the same."""
    rng = random.Random(11)
    seeds = [
        b'{"sample_id": "ab\\"c", "box": [1.5, -2, 3e2, 4], "score": 0.5, "raw_output": "x\\u00e9\\n"}',
        b'{"box": null, "sample_id": "q", "error": "parse_failure", "object_id": null}',
        '{"sample_id": "ü—😀", "box": [0, 0.25, 10, 1E-3], "reasoning": "a\\\\b"}'.encode(),
    ]
    alphabet = b' \t\r"\\,:[]{}-+.0123456789eEnulltrue\x00\x1f\x80\xc3\xe2\xff/ubfnrtx'
    taken = 0
    for _ in range(6000):
        line = bytearray(rng.choice(seeds))
        for _ in range(rng.randint(1, 3)):
            where = rng.randrange(len(line) + 1)
            action = rng.random()
            if action < 0.4 and where < len(line):
                line[where] = rng.choice(alphabet)
            elif action < 0.7 and where < len(line):
                del line[where]
            else:
                line.insert(where, rng.choice(alphabet))
        taken += _check(bytes(line))
    assert 100 < taken < 6000  # both sides were exercised


def test_long_files_grow_their_buffers_and_keep_every_row() -> None:
    rng = np.random.default_rng(3)
    records = []
    for i in range(20000):
        record: dict[str, Any] = {"sample_id": f"{i:x}" * (1 + i % 7), "box": [float(v) for v in rng.random(4) * 900]}
        if i % 3 == 0:
            record["raw_output"] = "answer " * (i % 50)
        if i % 5 == 0:
            record["score"] = float(rng.random())
        if i == 19999:
            record["fallback"] = "center"  # a column first seen in the last row
        records.append(record)
    assert _check("".join(json.dumps(r) + "\n" for r in records).encode())


def test_load_predictions_is_the_same_with_either_reader(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = make_rows(40)
    records = [{"sample_id": r["sample_id"], "box": r["target_box"], "score": 0.5, "raw_output": "ok"} for r in rows]
    records[3] = {"sample_id": rows[3]["sample_id"], "box": None, "error": "parse_failure"}
    path = write_jsonl(tmp_path / "run.jsonl", records)
    fast = load_predictions(path)
    monkeypatch.setenv("LLMRG_JSONL_READER", "arrow")
    assert jsonl_fast.read_table(path.read_bytes()) is None
    slow = load_predictions(path)
    assert fast.sample_ids.equals(slow.sample_ids)
    np.testing.assert_array_equal(fast.boxes, slow.boxes)
    np.testing.assert_array_equal(fast.has_box, slow.has_box)
    assert {n: a.to_pylist() for n, a in fast.fields.items()} == {n: a.to_pylist() for n, a in slow.fields.items()}
    assert fast.sha256 == slow.sha256


def test_a_bad_value_it_read_is_reported_record_by_record(tmp_path: Path) -> None:
    rows = make_rows(5)
    records = [{"sample_id": r["sample_id"], "box": r["target_box"]} for r in rows]
    records[2]["box"] = [1, 2, 0, 4]  # JSON the reader takes; the value check refuses it
    path = write_jsonl(tmp_path / "run.jsonl", records)
    assert jsonl_fast.read_table(path.read_bytes()) is not None
    with pytest.raises(InputError) as raised:
        load_predictions(path)
    assert "line 3" in str(raised.value) and rows[2]["sample_id"] in str(raised.value)


def test_without_the_extension_arrow_reads_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = make_rows(6)
    data = write_split(tmp_path / "val.parquet", rows)
    path = write_jsonl(tmp_path / "run.jsonl", [{"sample_id": r["sample_id"], "box": r["target_box"]} for r in rows])
    monkeypatch.setattr(jsonl_fast, "_jsonl", None)
    assert not jsonl_fast.built() and jsonl_fast.read_table(path.read_bytes()) is None
    from evaluators import score_predictions

    assert score_predictions(path, data, n_boot=10).to_dict()["acc@0.5"] == 1.0


def test_the_method_runner_writes_rows_it_takes(tmp_path: Path) -> None:
    """What ``llmrg-data run`` writes (methods/output.py) is read by the compiled reader, every field."""
    from methods.base import Prediction
    from methods.output import PredictionLog

    predictions = [
        Prediction("a", [1.0, 2.0, 3.0, 4.0], score=0.9, object_id="3", raw_output="The answer: 3\n", reasoning="…"),
        Prediction("b", None, raw_output="no id here", error="parse_failure"),
        Prediction("c", [5, 6, 7, 8], fallback="largest"),
    ]
    log = PredictionLog(tmp_path / "run.jsonl")
    log.open()
    log.append(p.to_dict() for p in predictions)
    log.close()
    assert _check((tmp_path / "run.jsonl").read_bytes())
