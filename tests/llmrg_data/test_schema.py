"""The shared schema: typed, self-describing, readable by pandas, pyarrow and datasets."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import llmrg_data
from llmrg_data.errors import InputError
from llmrg_data.schema import (
    COLUMN_NAMES,
    SCHEMA,
    SCHEMA_VERSION,
    hf_features,
    provenance,
    read_table,
    rows_to_table,
    validate_table,
    write_table,
)


def _row(sample_id: str = "a", **overrides: object) -> dict[str, object]:
    row: dict[str, object] = {
        "sample_id": sample_id,
        "dataset": "test",
        "split": "val",
        "expression": "follow the red car",
        "frame_id": "f1",
        "image_width": 1600,
        "image_height": 900,
        "target_box": [10.0, 20.0, 30.0, 40.0],
        "target_category": "vehicle.car",
        "target_box_3d": {
            "center": [1.0, 2.0, 3.0],
            "size": [1.9, 4.5, 1.6],
            "rotation": [1.0, 0.0, 0.0, 0.0],
            "frame": "camera",
        },
        "camera_intrinsic": [[1266.0, 0.0, 816.0], [0.0, 1266.0, 491.0], [0.0, 0.0, 1.0]],
        "candidates": [
            {"id": "0", "category": "car", "box": [10.0, 20.0, 30.0, 40.0], "score": 0.9, "source": "proposal"},
            {
                "id": "1",
                "category": "truck",
                "box": [100.0, 20.0, 30.0, 40.0],
                "score": None,
                "source": "gt",
                "center_3d": [1.0, 0.0, 20.0],
            },
        ],
    }
    row.update(overrides)
    return row


def test_hf_features_equal_datasets_own_inference() -> None:
    datasets = pytest.importorskip("datasets", reason="datasets is in the [test]/[hf] extra")
    assert datasets.Features.from_arrow_schema(SCHEMA).to_dict() == hf_features()


def test_write_read_round_trip_with_metadata(tmp_path: Path) -> None:
    table = rows_to_table([_row("a"), _row("b", target_box=None, candidates=None)])
    meta = provenance("test", "val", [{"name": "x.json", "sha256": "0" * 64}])
    path = write_table(table, tmp_path / "val.parquet", meta)
    loaded, loaded_meta = read_table(path)
    assert loaded_meta["schema_version"] == SCHEMA_VERSION
    assert loaded_meta["toolkit_version"] == llmrg_data.__version__
    assert loaded_meta["sources"] == [{"name": "x.json", "sha256": "0" * 64}]
    assert loaded.column_names == COLUMN_NAMES
    assert loaded.column("target_box").to_pylist() == [[10.0, 20.0, 30.0, 40.0], None]
    assert loaded.column("candidates")[0].as_py()[1]["center_3d"] == [1.0, 0.0, 20.0]
    assert not list(tmp_path.glob(".*tmp"))


def test_pandas_and_datasets_read_it_typed(tmp_path: Path) -> None:
    datasets = pytest.importorskip("datasets", reason="datasets is in the [test]/[hf] extra")
    path = write_table(rows_to_table([_row("a"), _row("b")]), tmp_path / "val.parquet", provenance("test", "val", []))
    frame = llmrg_data.load(path)
    assert list(frame["sample_id"]) == ["a", "b"]
    assert list(frame.loc[0, "target_box"]) == [10.0, 20.0, 30.0, 40.0]
    dataset = datasets.load_dataset("parquet", data_files={"val": str(path)}, cache_dir=str(tmp_path / "hf"))
    features = dataset["val"].features
    assert features.to_dict() == hf_features()
    assert dataset["val"][0]["target_box_3d"]["frame"] == "camera"
    assert llmrg_data.load(dataset, split="val")["sample_id"].tolist() == ["a", "b"]
    assert pq.read_table(path).schema.field("image_width").type == pa.int32()


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([_row("a"), _row("a")], "duplicate sample_id 'a'"),
        ([_row("a", target_box=[1.0, 2.0, 0.0, 4.0])], "non-positive size"),
        ([_row("a", target_box=[1.0, 2.0, 3.0])], "must be 4 numbers"),
        ([_row("a", target_box=[1.0, float("nan"), 3.0, 4.0])], "finite"),
        ([_row("a", image_width=0)], "image size 0x900"),
        ([_row("a", camera_intrinsic=[[1.0, 0.0], [0.0, 1.0]])], "camera_intrinsic is not 3x3"),
        (
            [
                _row(
                    "a", candidates=[{"id": "0", "box": [0.0, 0.0, 1.0, 1.0]}, {"id": "0", "box": [0.0, 0.0, 1.0, 1.0]}]
                )
            ],
            "candidate ids are not unique",
        ),
    ],
)
def test_validator_names_the_problem(rows: list[dict[str, object]], message: str) -> None:
    with pytest.raises(InputError, match=message) as info:
        validate_table(rows_to_table(rows), source="x.parquet")
    assert info.value.line().startswith("x.parquet")


def test_validator_rejects_missing_column_and_wrong_type() -> None:
    table = rows_to_table([_row()])
    with pytest.raises(InputError, match="missing columns"):
        validate_table(table.drop(["frame_id"]))
    wrong = table.set_column(table.column_names.index("image_width"), "image_width", pa.array([1600], pa.int64()))
    with pytest.raises(InputError, match="'image_width' has type int64"):
        validate_table(wrong)


def test_unknown_row_key_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown columns"):
        rows_to_table([{**_row(), "colour": "red"}])


def test_read_table_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_table(tmp_path / "nope.parquet")
    with pytest.raises(InputError, match="is a directory"):
        read_table(tmp_path)
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(InputError, match="not a readable Parquet file"):
        read_table(tmp_path / "junk.parquet")
    pq.write_table(pa.table({"a": [1]}), tmp_path / "plain.parquet")
    with pytest.raises(InputError, match="no llmrg_data metadata"):
        read_table(tmp_path / "plain.parquet")
    future = rows_to_table([_row()]).replace_schema_metadata(
        {b"llmrg_data": json.dumps({"schema_version": "9.0"}).encode()}
    )
    pq.write_table(future, tmp_path / "future.parquet")
    with pytest.raises(InputError, match="schema version 9.0"):
        read_table(tmp_path / "future.parquet")


def test_load_resolves_folders(tmp_path: Path) -> None:
    write_table(rows_to_table([_row()]), tmp_path / "talk2car" / "val.parquet", provenance("talk2car", "val", []))
    assert llmrg_data.load(tmp_path, split="val")["sample_id"].tolist() == ["a"]
    with pytest.raises(InputError) as folder:
        llmrg_data.load(tmp_path)
    assert folder.value.line() == f"{tmp_path}: is a folder: pass split= to choose the split (found: talk2car/val)"
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"choose the split \(it holds no prepared .parquet files\)"):
        llmrg_data.load(tmp_path / "empty")
    with pytest.raises(InputError, match="no test.parquet"):
        llmrg_data.load(tmp_path, split="test")


def test_atomic_writes_get_umask_modes(tmp_path: Path) -> None:
    import os

    from llmrg_data.fileio import write_text_atomic

    write_text_atomic(tmp_path / "a.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~mask


def test_atomic_write_leaves_nothing_on_failure(tmp_path: Path) -> None:
    from llmrg_data.fileio import atomic_path

    with pytest.raises(RuntimeError), atomic_path(tmp_path / "out.bin") as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_to_a_folder_or_under_a_file_is_an_input_error(tmp_path: Path) -> None:
    from llmrg_data.errors import InputError
    from llmrg_data.fileio import write_text_atomic

    with pytest.raises(InputError, match="is a folder; expected the path of a file to write"):
        write_text_atomic(tmp_path, "x")
    (tmp_path / "plain").write_text("")
    with pytest.raises(InputError, match="plain: is a file, not a folder to write into"):
        write_text_atomic(tmp_path / "plain" / "out.txt", "x")
    with pytest.raises(InputError, match="plain: is a file, not a folder to write into"):
        write_text_atomic(tmp_path / "plain" / "deeper" / "out.txt", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]


def test_atomic_write_where_the_system_refuses_is_an_input_error(tmp_path: Path, monkeypatch) -> None:
    import os
    import tempfile

    from llmrg_data.errors import InputError
    from llmrg_data.fileio import write_text_atomic

    def refuse(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as patch:  # no temporary file can be made there (a read-only disk, /proc)
        patch.setattr(tempfile, "mkstemp", refuse)
        with pytest.raises(InputError, match=r"out.txt: cannot be written \(Permission denied\)"):
            write_text_atomic(tmp_path / "out.txt", "x")
    with monkeypatch.context() as patch:  # the final rename fails
        patch.setattr(os, "replace", refuse)
        with pytest.raises(InputError, match=r"out.txt: cannot be written \(Permission denied\)"):
            write_text_atomic(tmp_path / "out.txt", "x")
    with monkeypatch.context() as patch:  # the folder cannot be made
        patch.setattr(Path, "mkdir", refuse)
        with pytest.raises(InputError, match=r"out.txt: cannot be written \(Permission denied\)"):
            write_text_atomic(tmp_path / "new" / "out.txt", "x")
    assert list(tmp_path.iterdir()) == []  # nothing left behind


def test_validator_finds_the_first_bad_row_among_good_and_null_ones() -> None:
    rows = [
        _row("a", target_box=None),
        _row("b"),
        _row("c", target_box=None),
        _row("d", target_box=[1.0, None, 3.0, 4.0]),
    ]
    with pytest.raises(InputError, match=r"row 3 \(sample_id d\): target_box must be 4 finite numbers"):
        validate_table(rows_to_table(rows))
    bad_candidate = {"id": "7", "box": [0.0, 0.0, 5.0, -1.0]}
    rows = [_row("a", candidates=None), _row("b", candidates=[{"id": "0", "box": [0.0, 0.0, 1.0, 1.0]}, bad_candidate])]
    with pytest.raises(InputError, match=r"row 1 \(sample_id b\): candidate '7' box has non-positive size"):
        validate_table(rows_to_table(rows))
    rows = [
        _row("a"),
        _row("b", camera_intrinsic=None),
        _row("c", camera_intrinsic=[[1.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0, 1.0]]),
    ]
    with pytest.raises(InputError, match=r"row 2 \(sample_id c\): camera_intrinsic is not 3x3"):
        validate_table(rows_to_table(rows))
