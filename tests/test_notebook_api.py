"""The README's "From Python" cell runs twice in a row (a notebook re-run), and ``load`` keeps its dtypes."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pytest

import llmrg_data
from llmrg_data.schema import SCHEMA, provenance, rows_to_table, write_table

README = Path(__file__).resolve().parents[1] / "README.md"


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
