"""Every error text of the predictions validation, pinned: hundreds of seeded bad files in every format.

The cases come from :func:`bad_predictions.bad_cases` (seed 27). ``tests/fixtures/bad_predictions_errors.json``
holds what the record-by-record validation (``Checker``, before the one vectorised pass; commit a531d17)
made of each: the error's record label and message, or the number of predictions read (``CHANGED``
below: the two outcomes that differ on purpose). It was made,
and is regenerated only on purpose (a message meant to change), with that code first on the path::

    git archive a531d17 | tar -x -C /tmp/old
    cd /tmp/old && PYTHONPATH=/tmp/old:REPO/tests python -c "from pathlib import Path; \\
        from bad_predictions import write_golden; write_golden(Path('REPO/tests/fixtures/bad_predictions_errors.json'))"
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bad_predictions import bad_cases, outcome

GOLDEN = Path(__file__).resolve().parents[1] / "fixtures" / "bad_predictions_errors.json"
# The two outcomes that changed on purpose: files the old code accepted only because arrow's reading of
# them passed, although its own record-by-record rules (used when any other line was bad) reject them.
CHANGED = {
    "jsonl0105": {  # a line without a 'box' key but with an 'error': arrow reads it as a null box
        "name": "jsonl0105",
        "names_file": True,
        "record": "line 29 (sample_id s00028)",
        "message": "has no 'box' key",
    },
    "jsonl0200": {  # two objects on line 14 and a blank line at the end: as many rows as lines, 21 read
        "name": "jsonl0200",
        "names_file": True,
        "record": "line 14",
        "message": "not valid JSON (Extra data at column 42)",
    },
}


def test_every_case_gives_the_pinned_error_text(tmp_path: Path) -> None:
    expected = [CHANGED.get(item["name"], item) for item in json.loads(GOLDEN.read_text(encoding="utf-8"))]
    cases = bad_cases()
    assert [case.name for case in cases] == [item["name"] for item in expected]
    differences = [
        (got, want) for got, want in zip((outcome(case, tmp_path) for case in cases), expected) if got != want
    ]
    assert not differences, f"{len(differences)} of {len(cases)} differ, first: {differences[0]}"


def test_the_cases_cover_every_format_and_rule() -> None:
    expected = json.loads(GOLDEN.read_text(encoding="utf-8"))
    suffixes = {case.suffix for case in bad_cases()}
    assert suffixes == {".jsonl", ".json", ".csv", ".parquet"}
    messages = " | ".join(item.get("message", "") for item in expected)
    for text in (
        "not valid JSON",
        "expected an object",
        "has no 'box' key",
        "has no sample_id",
        "sample_id must be a string",
        "sample_id is empty",
        "duplicate sample_id (first at",
        "score must be a number or null",
        "score is nan (must be finite)",
        "must be a string or null",
        "box is null without an 'error'",
        "box must be a list of 4 numbers",
        "box must be exactly 4 numbers",
        "must be a number, got",
        "(must be finite)",
        "is absurd",
        "width and height must be > 0",
        "(xyxy)",
        "fields, the header has",
        "more problems in this file",
        "the Talk2Car dict format has no 'error'",
    ):
        assert text in messages, text
    assert sum("rows" in item for item in expected) >= 20  # valid files too


def _error(path: Path, box_format: str = "xywh") -> str:
    from evaluators import load_predictions
    from llmrg_data.errors import InputError

    with pytest.raises(InputError) as info:
        load_predictions(path, box_format=box_format)
    return info.value.line().removeprefix(f"{path}: ")


def test_a_late_bad_record_is_named_without_reading_the_file_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import evaluators.formats as formats

    lines = [json.dumps({"sample_id": f"id{i}", "box": [i % 500, 10, 20, 30]}) for i in range(3000)]
    lines[2500] = json.dumps({"sample_id": "id2500", "box": [1, 2, 3, 0]})
    lines[2700] = json.dumps({"sample_id": "id0", "box": [1, 2, 3, 4]})
    path = tmp_path / "big.jsonl"
    path.write_text("\n".join(lines) + "\n")
    parsed: list[bytes] = []
    real = formats._line_record
    monkeypatch.setattr(formats, "_line_record", lambda raw, label: parsed.append(raw) or real(raw, label))
    message = _error(path)
    assert message == (
        "line 2501 (sample_id id2500): box [1, 2, 3, 0] has w=3, h=0: width and height must be > 0 "
        "(and 1 more problem in this file)"
    )
    assert parsed == [lines[2500].encode()]  # only the named line, for its message


@pytest.mark.parametrize(
    ("content", "message"),
    [
        # pyarrow's reader crashes on a first line `null`: never given to it
        ('null\n{"sample_id": "a", "box": [1, 2, 3, 4]}\n', 'line 1: expected an object {"sample_id": ..., "box"'),
        # no 'box' key is a problem even when every other line is valid (arrow reads it as a null box)
        ('{"sample_id": "a", "box": [1, 2, 3, 4]}\n{"sample_id": "b", "error": "x"}\n', "line 2 (sample_id b): has no"),
        # two objects on one line, with a blank line: as many rows as lines, but not one per line
        (
            '{"sample_id": "a", "box": [1, 2, 3, 4]} {"sample_id": "c", "box": [1, 2, 3, 4]}\n\n',
            "line 1: not valid JSON (Extra data at column 41)",
        ),
        # an integer beyond float64 (arrow reads it as inf) is absurd, shown by its first digits
        (
            '{"sample_id": "a", "box": [1, 2, 1' + "0" * 400 + ", 4]}\n",
            "line 1 (sample_id a): box[2] = 100000000000... is absurd",
        ),
        ('{"sample_id": "a", "box": [1, 2, Infinity, 4]}\n', "line 1 (sample_id a): box[2] is inf (must be finite)"),
        # a non-number at index 2 loses to a non-finite value at index 0
        ('{"sample_id": "a", "box": [NaN, 2, "3", 4]}\n', "line 1 (sample_id a): box[0] is nan (must be finite)"),
        # a duplicate only of an earlier valid record, and named before the record's own problems
        (
            '{"sample_id": "a", "box": [1, 2, 0, 4]}\n{"sample_id": "a", "box": [1, 2, 3, 4]}\n'
            '{"sample_id": "a", "box": null}\n',
            "line 1 (sample_id a): box [1, 2, 0, 4] has w=0, h=4: width and height must be > 0 "
            "(and 1 more problem in this file)",
        ),
        (
            '{"sample_id": "a", "box": [1, 2, 3, 4]}\n{"sample_id": "a", "box": null, "score": "x"}\n',
            "line 2 (sample_id a): duplicate sample_id (first at line 1)",
        ),
    ],
    ids=[
        "first-line-null",
        "no-box-key",
        "two-objects",
        "huge-int",
        "infinity",
        "nan-first",
        "dup-of-bad",
        "dup-first",
    ],
)
def test_jsonl_precedence(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "p.jsonl"
    path.write_text(content)
    assert _error(path).startswith(message)
