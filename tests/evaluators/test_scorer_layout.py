"""The scorer's results do not depend on how the files are laid out: the order of predictions
and frames, id widths, row groups, 3D boxes in the ego frame; duplicates found by the join are named."""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from scorer_data import make_rows, perfect, write_jsonl, write_split

from evaluators import score_predictions
from llmrg_data.errors import InputError


def _summary(report: object) -> dict:
    result = report.to_dict()  # type: ignore[attr-defined]
    result.pop("provenance")
    return result


def _same(a: object, b: object) -> bool:
    """Equal, floats to 1e-12 (rows in another order are summed in another order)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= 1e-12
    return a == b


def test_prediction_order_and_frame_order_change_nothing(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    expressions = ["follow the red car", "park behind the truck on the left", "stop next to the walking man"]
    rows = make_rows(300, frames=120)
    for i, row in enumerate(rows):
        row["sample_id"] = f"{i * 7919 % 1000003:032x}"  # fixed width, not sorted
        row["expression"] = expressions[i % 3]
        row["target_box"] = [float(rng.integers(0, 900)), 50.0, float(rng.integers(10, 200)), 80.0]
    grouped = sorted(rows, key=lambda r: r["frame_id"])  # each frame's rows together
    predictions = perfect(rows)
    for record in predictions[::3]:
        record["box"] = [record["box"][0] + 30.0, 50.0, record["box"][2], 80.0]
    in_order = write_jsonl(tmp_path / "in_order.jsonl", predictions)
    shuffled = predictions[:]
    random.Random(1).shuffle(shuffled)
    other_order = write_jsonl(tmp_path / "shuffled.jsonl", shuffled)

    interleaved = write_split(tmp_path / "a", rows)
    contiguous = write_split(tmp_path / "b", grouped)
    reference = _summary(score_predictions(in_order, interleaved, n_boot=300))
    assert 0.0 < reference["acc@0.5"] < 1.0
    assert _summary(score_predictions(other_order, interleaved, n_boot=300)) == reference
    grouped_reference = _summary(score_predictions(in_order, contiguous, n_boot=300))
    assert _same(grouped_reference, reference)
    assert _summary(score_predictions(other_order, contiguous, n_boot=300)) == grouped_reference


def test_duplicates_found_by_the_join_name_the_record(tmp_path: Path) -> None:
    rows = make_rows(5)
    data = write_split(tmp_path, rows)
    records = perfect(rows)[::-1] + [perfect(rows)[0]]  # another order, and an id twice
    preds = write_jsonl(tmp_path / "p.jsonl", records)
    with pytest.raises(InputError) as error:
        score_predictions(preds, data, n_boot=0)
    message = str(error.value)
    assert "p.jsonl" in message and "line 6" in message and "duplicate sample_id (first at line 5)" in message


def test_distance_of_boxes_in_the_ego_frame(tmp_path: Path) -> None:
    rows = make_rows(4)
    for i, row in enumerate(rows):
        row["target_box_3d"] = {
            "center": [10.0 + 10 * i, 0.0, 0.0] if i % 2 else [0.0, 0.0, 12.0],
            "size": [1.0, 1.0, 1.0],
            "rotation": [1.0, 0.0, 0.0, 0.0],
            "frame": "ego" if i % 2 else "camera",
        }
        # the camera 1.5 m up, looking forward along ego x (nuScenes' camera axes)
        row["camera_extrinsic"] = {"translation": [0.0, 0.0, 1.5], "rotation": [0.5, -0.5, 0.5, -0.5]}
    data = write_split(tmp_path, rows)
    report = score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0)
    distance = report.per_sample_table()["distance"].to_pylist()
    assert distance[0] == pytest.approx(12.0) and distance[2] == pytest.approx(12.0)
    assert distance[1] == pytest.approx(np.hypot(20.0, 1.5)) and distance[3] == pytest.approx(np.hypot(40.0, 1.5))
    buckets = report.to_dict()["breakdowns"]["distance"]
    assert {name: entry["n"] for name, entry in buckets.items()} == {"<15m": 2, "15-30m": 1, ">=30m": 1}
    json.dumps(report.to_dict())


def test_variable_width_ids_join_through_arrow(tmp_path: Path) -> None:
    rows = make_rows(30, frames=12)
    for i, row in enumerate(rows):
        row["sample_id"] = f"cmd-{i}"  # 5 or 6 characters: arrow's hash join, not the numpy one
    data = write_split(tmp_path, rows)
    records = perfect(rows)
    records[4]["box"] = [500.0, 500.0, 50.0, 50.0]
    in_order = score_predictions(write_jsonl(tmp_path / "a.jsonl", records), data, n_boot=200)
    reversed_order = score_predictions(write_jsonl(tmp_path / "b.jsonl", records[::-1]), data, n_boot=200)
    assert _summary(in_order) == _summary(reversed_order)
    assert in_order.to_dict()["hits"] == 29
    with pytest.raises(InputError, match=r"line 31 \(sample_id cmd-0\): duplicate sample_id \(first at line 30\)"):
        score_predictions(write_jsonl(tmp_path / "c.jsonl", records[::-1] + records[:1]), data, n_boot=0)


def test_data_and_predictions_in_many_row_groups_score_the_same(tmp_path: Path) -> None:
    """Files rewritten with small row groups (``datasets`` writes them so) read in chunks: a
    dictionary-encoded field inside a struct cannot be, so the scorer reads it plain there."""
    import pyarrow.parquet as pq

    rows = make_rows(200, frames=70)
    for i, row in enumerate(rows):
        row["target_box_3d"] = {
            "center": [1.0, 0.0, 5.0 + i % 40],
            "size": [1.0, 1.0, 1.0],
            "rotation": [1.0, 0.0, 0.0, 0.0],
            "frame": "camera",
        }
        row["expression"] = ["follow the red car", "park behind the truck"][i % 2]
    data = write_split(tmp_path / "one", rows)
    records = perfect(rows)
    for record in records[::4]:
        record["box"] = [record["box"][0] + 60.0, 100.0, 100.0, 100.0]
    pred_table = pa.table({"sample_id": [r["sample_id"] for r in records], "box": [r["box"] for r in records]})
    one_group = tmp_path / "p_one.parquet"
    pq.write_table(pred_table, one_group)
    reference = _summary(score_predictions(one_group, data, n_boot=200))
    assert reference["hits"] == 150 and "distance" in reference["breakdowns"]

    chunked_data = tmp_path / "many" / "demo" / "test.parquet"
    chunked_data.parent.mkdir(parents=True)
    table = pq.read_table(data)
    pq.write_table(table, chunked_data, row_group_size=32)
    assert pq.ParquetFile(chunked_data).metadata.num_row_groups == 7
    chunked_preds = tmp_path / "p_many.parquet"
    pq.write_table(pred_table, chunked_preds, row_group_size=16)
    assert _same(_summary(score_predictions(chunked_preds, chunked_data, n_boot=200)), reference)
    assert _same(_summary(score_predictions(one_group, chunked_data, n_boot=200)), reference)


@pytest.mark.parametrize("suffix", [".json", ".jsonl"])
def test_an_integer_too_large_for_a_float_is_named_not_a_crash(tmp_path: Path, suffix: str) -> None:
    data = write_split(tmp_path, make_rows(2))
    huge = "1" + "0" * 400
    path = tmp_path / f"p{suffix}"
    if suffix == ".json":
        path.write_text(f'{{"s00000": [1, 2, 3, {huge}], "s00001": [1, 2, 3, 4]}}', encoding="utf-8")
    else:
        path.write_text(f'{{"sample_id": "s00000", "box": [1, 2, 3, {huge}]}}\n', encoding="utf-8")
    with pytest.raises(InputError, match=r"box\[3\] = 100000000000\.\.\. is absurd"):
        score_predictions(path, data, n_boot=0)
