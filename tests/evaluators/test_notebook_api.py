"""The README's "From Python" cell runs twice in a row (a notebook re-run), and ``load`` keeps its dtypes."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pytest

import llmrg_data
from llmrg_data.schema import SCHEMA, provenance, rows_to_table, write_table

README = Path(__file__).resolve().parents[2] / "README.md"


def _python_cell() -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index("From Python (notebooks)")
    return re.search(r"```python\n(.*?)```", text[start:], re.S).group(1)


def test_readme_python_cell_runs_twice(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from llmrg_data.demo.synthetic import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car

    source = generate_demo_talk2car(tmp_path / "source", n_frames=12)
    prepare_talk2car(source, tmp_path / "prepared", proposals=source / "talk2car_w_rpn_no_duplicates.json")
    monkeypatch.chdir(tmp_path)
    cell = _python_cell()
    assert "replace=True" in cell
    first: dict = {}
    exec(compile(cell, "README.md", "exec"), first)  # noqa: S102 (the README's own cell)
    second: dict = {}
    exec(compile(cell, "README.md", "exec"), second)  # noqa: S102 (run again, as a notebook re-runs a cell)
    assert second["report"].to_dict()["acc@0.5"] == first["report"].to_dict()["acc@0.5"]
    assert (tmp_path / "site" / "index.html").is_file()
    from leaderboard import load_board

    board = load_board(tmp_path / "board")
    assert [e.id for e in board.entries] == ["category-match"]
    assert "\n" not in repr(board.entries[0])


def _expected_dtype(field: pa.Field) -> str:
    kind = field.type
    if pa.types.is_integer(kind):
        return {8: "Int8", 16: "Int16", 32: "Int32", 64: "Int64"}[kind.bit_width]
    if pa.types.is_boolean(kind):
        return "boolean"
    if pa.types.is_floating(kind):
        return "float64" if kind.bit_width == 64 else "float32"
    return "object-or-str"


def test_load_keeps_every_column_dtype_with_all_null_columns(tmp_path: Path) -> None:
    rows = [
        {
            "sample_id": f"s{i}",
            "dataset": "toy",
            "split": "val",
            "expression": "the red car",
            "frame_id": f"f{i}",
            "image_width": 1600,
            "image_height": 900,
            "target_box": [1.0, 2.0, 3.0, 4.0],
        }
        for i in range(3)
    ]
    path = tmp_path / "val.parquet"
    write_table(rows_to_table(rows), path, provenance("toy", "val", []))
    frame = llmrg_data.load(path)
    assert frame["timestamp"].isna().all()  # every value null, and still an integer column
    for field in SCHEMA:
        dtype = frame[field.name].dtype
        expected = _expected_dtype(field)
        if expected == "object-or-str":
            assert pd.api.types.is_object_dtype(dtype) or pd.api.types.is_string_dtype(dtype), (field.name, dtype)
        else:
            assert str(dtype) == expected, (field.name, str(dtype), str(field.type))
    assert str(frame["image_width"].dtype) == "Int32" and frame["image_width"].tolist() == [1600] * 3
    # The same dtypes from a Hugging Face dataset of the file.
    datasets = pytest.importorskip("datasets")
    from_hf = llmrg_data.load(datasets.Dataset.from_parquet(str(path), cache_dir=str(tmp_path / "hf")))
    assert dict(from_hf.dtypes) == dict(frame.dtypes)


def test_readme_examples_write_nothing_git_would_take(tmp_path: Path) -> None:
    """The README's talk2car example writes outside the clone; the cell's folders are in .gitignore."""
    root = README.parent
    text = README.read_text(encoding="utf-8")
    out = re.search(r"llmrg-data leaderboard talk2car --out (\S+)", text).group(1)
    ignored = {line.strip().strip("/") for line in (root / ".gitignore").read_text().splitlines()}
    assert Path(out).is_absolute() or out.strip("/").split("/")[0] in ignored, out
    for folder in re.findall(r'"(board|site|runs|prepared)[/"]', _python_cell()):
        assert folder in ignored, folder


# --------------------------------------------------------------------------- reports and comparisons in a notebook


def _toy_files(tmp_path: Path) -> tuple[dict[str, Path], Path]:
    """A toy split (60 rows on 30 frames) and three predictions files, one named with HTML in it."""
    from scorer_data import make_rows, perfect, write_jsonl, write_split

    rows = make_rows(60, frames=30)
    data = write_split(tmp_path, rows)
    files = {}
    for name, step in (("<b>bold</b> & co", 2), ("three", 3), ("four", 4)):
        records = perfect(rows)
        for index in range(0, len(records), step):
            records[index]["box"] = [600.0, 600.0, 10.0, 10.0]
        files[name] = write_jsonl(tmp_path / f"m{step}.jsonl", records)
    return files, data


def test_report_repr_is_one_line_and_the_html_is_the_headline(prepared_talk2car: Path, c4av_predictions: Path) -> None:
    from evaluators import score_predictions

    report = score_predictions(c4av_predictions, prepared_talk2car, split="test", n_boot=50)
    line = repr(report)
    assert "\n" not in line and len(line) < 160, line
    assert line == (
        "Report(talk2car test, n=2,447: Acc@0.5 44.05 % [41.87, 46.26] (95 % cluster-wilson), rule paper: IoU >= t)"
    )
    page = report._repr_html_()
    assert page.startswith("<table>") and page.count("<tr>") == 6  # header + five headline metrics
    assert "<td>44.05 %</td><td>[41.87, 46.26]</td><td>cluster-wilson</td>" in page
    assert "rule paper: IoU &gt;= t" in page and "IoU >=" not in page


def test_breakdown_dataframes_for_every_dimension(prepared_talk2car: Path, c4av_predictions: Path) -> None:
    from evaluators import score_predictions
    from llmrg_data.errors import InputError

    report = score_predictions(c4av_predictions, prepared_talk2car, split="val", n_boot=50)
    stored = report.to_dict()["breakdowns"]
    assert report.dimensions == list(stored) and "expression_type" in report.dimensions
    for dimension in report.dimensions:
        frame = report.breakdown(dimension)
        assert list(frame.index) == list(stored[dimension]), dimension
        for column in ("acc", "ci_low", "ci_high", "mean_iou"):
            assert str(frame[column].dtype) == "float64", (dimension, column)
        for column in ("n", "hits", "frames"):
            assert str(frame[column].dtype) == "int64", (dimension, column)
        for bucket, values in stored[dimension].items():
            row = frame.loc[bucket]
            assert (row["n"], row["hits"], row["frames"]) == (values["n"], values["hits"], values["frames"])
            assert row["acc"] == values["acc@0.5"] and [row["ci_low"], row["ci_high"]] == values["ci95"]
            assert row["ci_low"] <= row["acc"] <= row["ci_high"]
    types = report.breakdown("expression_type")
    assert types.loc["color", "n"] == stored["expression_type"]["color"]["n"]
    with pytest.raises(InputError, match=r"breakdown 'colour': this report has no such breakdown \(it has: expr"):
        report.breakdown("colour")


def test_comparison_repr_html_and_pairs(tmp_path: Path) -> None:
    from evaluators import compare_predictions

    files, data = _toy_files(tmp_path)
    comparison = compare_predictions(files, data, n_boot=50)
    line = repr(comparison)
    assert "\n" not in line and len(line) < 300 and "array" not in line, line
    assert line.startswith("Comparison(demo test, n=60, 3 methods, Acc@0.5 (95 % cluster-wilson): four 75.00 % [")
    assert line.endswith("; rule paper: IoU >= t)")
    page = comparison._repr_html_()
    assert "<td>&lt;b&gt;bold&lt;/b&gt; &amp; co</td><td>50.00</td>" in page and "<b>" not in page
    pairs = comparison.pairs()
    stored = comparison.to_dict()["pairs"]
    assert len(pairs) == len(stored) == 3
    for column in ("acc_a", "acc_b", "diff", "ci_low", "ci_high", "p_value", "p_holm"):
        assert str(pairs[column].dtype) == "float64", column
    assert str(pairs["tied"].dtype) == "bool" and str(pairs["a_only"].dtype) == "int64"
    for row, pair in zip(pairs.to_dict("records"), stored, strict=True):
        assert (row["a"], row["b"], row["diff"], row["p_holm"]) == (pair["a"], pair["b"], pair["diff"], pair["p_holm"])
        assert [row["ci_low"], row["ci_high"]] == pair["ci95"] and row["n"] == 60


def test_warnings_are_raised_for_a_notebook_and_printed_once_by_the_cli(tmp_path: Path, cli) -> None:
    from scorer_data import make_rows, perfect, write_jsonl, write_split

    from evaluators import compare_predictions, score_predictions
    from llmrg_data.errors import ScoreWarning

    rows = make_rows(30, frames=30)
    data = write_split(tmp_path, rows)
    extra = write_jsonl(tmp_path / "extra.jsonl", [*perfect(rows), {"sample_id": "elsewhere", "box": [1, 2, 3, 4]}])
    with pytest.warns(ScoreWarning, match="1 of 31 predictions have sample ids not in the data") as caught:
        report = score_predictions(extra, data)
    assert [str(w.message) for w in caught] == report.warnings  # still kept on the report
    assert caught[0].filename == __file__  # shown at the notebook's own line
    plain = write_jsonl(tmp_path / "plain.jsonl", perfect(rows))
    with pytest.warns(ScoreWarning, match="^extra: 1 of 31 predictions") as caught:
        comparison = compare_predictions({"extra": extra, "plain": plain}, data, n_boot=50)
    assert [str(w.message) for w in caught] == comparison.warnings
    with warnings.catch_warnings(record=True) as raised:
        warnings.simplefilter("always")
        result = cli("score", extra, "--data", data)
    assert result.code == 0 and result.stderr.count("1 of 31 predictions") == 1, result.stderr
    assert not [w for w in raised if issubclass(w.category, ScoreWarning)]  # the command prints its own line
