"""The scorer on the real C4AV submission, the metrics' rules, outputs and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scorer_data import make_rows, perfect, write_jsonl, write_split
from typer.testing import CliRunner

from evaluators import score_predictions
from evaluators.bootstrap import cluster_ci
from llmrg_data.boxes import iou_xywh as iou_official
from llmrg_data.cli.main import app
from llmrg_data.errors import InputError
from llmrg_data.schema import SCHEMA_VERSION

runner = CliRunner()


# ------------------------------------------------------------------ the real checks


def test_c4av_val_is_506_of_1163(prepared_talk2car: Path, c4av_predictions: Path) -> None:
    report = score_predictions(c4av_predictions, prepared_talk2car, split="val")
    result = report.to_dict()
    assert (result["n"], result["hits"]) == (1163, 506)
    assert f"{100 * result['acc@0.5']:.2f}" == "43.51"
    assert result["rule"] == "paper: IoU >= t"
    assert result["failures"]["ignored_not_in_data"] == 2447
    assert any("2,447 of 3,610 predictions have sample ids not in" in w for w in report.warnings)


def test_c4av_test_official_and_paper_agree(prepared_talk2car: Path, c4av_predictions: Path) -> None:
    paper = score_predictions(c4av_predictions, prepared_talk2car, split="test").to_dict()
    official = score_predictions(c4av_predictions, prepared_talk2car, split="test", rule="official").to_dict()
    assert f"{100 * paper['acc@0.5']:.2f}" == "44.05"
    assert f"{paper['mean_iou']:.4f}" == "0.3720"
    assert official["acc@0.5"] == paper["acc@0.5"]
    assert official["rule"] == "official: IoU > t"
    assert set(official["official"]) == {f"AP{t}" for t in range(50, 100, 5)} | {"AP50..95", "mIoU"}
    assert f"{official['official']['AP50']:.4f}" == "0.4405"
    assert f"{official['official']['mIoU']:.4f}" == "0.3720"
    assert official["official"]["AP50..95"] == pytest.approx(
        np.mean([official["official"][f"AP{t}"] for t in range(50, 100, 5)])
    )
    lo, hi = paper["ci95"]["acc@0.5"]
    assert lo < paper["acc@0.5"] < hi and hi - lo < 0.06
    assert paper["provenance"]["split"] == "test" and len(paper["provenance"]["data_sha256"]) == 64
    # frames are the clusters: Talk2Car test has 1,916 frames for 2,447 commands
    assert paper["bootstrap"]["clusters"] == 1916


def test_official_matches_a_literal_eval_py_loop(prepared_talk2car: Path, c4av_predictions: Path) -> None:
    """Re-implement eval.py's evaluate() and compare every number."""
    from pyarrow.parquet import read_table as read_parquet

    table = read_parquet(prepared_talk2car / "talk2car" / "val.parquet")
    gt = {sid: list(map(int, box)) for sid, box in zip(table["sample_id"].to_pylist(), table["target_box"].to_pylist())}
    preds = json.loads(c4av_predictions.read_text())
    ious = []
    for token in gt:
        g, p = gt[token], preds[token]
        a = np.array([g[0], g[1], g[0] + g[2], g[1] + g[3]]).reshape(1, -1)
        b = np.array([p[0], p[1], p[0] + p[2], p[1] + p[3]]).reshape(1, -1)
        lt = np.maximum(a[:, np.newaxis, :2], b[:, :2])
        rb = np.minimum(a[:, np.newaxis, 2:], b[:, 2:])
        inter = np.prod(np.clip(rb - lt, 0, None), axis=2)
        union = np.prod(a[:, 2:] - a[:, :2], axis=1)[:, np.newaxis] + np.prod(b[:, 2:] - b[:, :2], axis=1) - inter
        ious.append((inter / np.clip(union, 1e-7, None)).squeeze().item())
    expected = {f"AP{int(100 * t)}": np.mean([int(i > t) for i in ious]) for t in np.arange(0.5, 1.0, 0.05).tolist()}
    official = score_predictions(c4av_predictions, prepared_talk2car, split="val", rule="official").to_dict()[
        "official"
    ]
    for key, value in expected.items():
        assert official[key] == value, key
    assert official["mIoU"] == pytest.approx(float(np.mean(ious)), abs=1e-12)


def test_iou_matches_pycocotools_on_random_boxes() -> None:
    from pycocotools import mask

    rng = np.random.default_rng(7)
    pred = np.column_stack([rng.uniform(0, 500, 500), rng.uniform(0, 500, 500), rng.uniform(1, 300, (500, 2))])
    target = np.column_stack([rng.uniform(0, 500, 500), rng.uniform(0, 500, 500), rng.uniform(1, 300, (500, 2))])
    target[:100] = pred[:100] + rng.uniform(-5, 5, (100, 4)) * [1, 1, 0, 0]  # many overlapping pairs
    ours = iou_official(pred, target)
    theirs = np.array([mask.iou([p.tolist()], [t.tolist()], [0])[0, 0] for p, t in zip(pred, target)])
    assert (ours > 0).sum() > 100
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ rules and metrics


@pytest.fixture()
def tie(tmp_path: Path) -> tuple[Path, Path]:
    """One sample whose prediction has IoU exactly 0.5 (half of the target), one with IoU 1."""
    rows = make_rows(2)
    data = write_split(tmp_path, rows)
    preds = write_jsonl(
        tmp_path / "tie.jsonl",
        [{"sample_id": "s00000", "box": [100, 100, 50, 100]}, {"sample_id": "s00001", "box": [100, 100, 100, 100]}],
    )
    return preds, data


def test_tie_counts_for_paper_not_for_official(tie: tuple[Path, Path]) -> None:
    preds, data = tie
    paper = score_predictions(preds, data).to_dict()
    official = score_predictions(preds, data, rule="official").to_dict()
    assert paper["acc@0.5"] == 1.0 and paper["hits"] == 2
    assert official["acc@0.5"] == 0.5 and official["official"]["AP50"] == 0.5
    assert paper["mean_iou"] == official["mean_iou"] == 0.75


def test_threshold_metrics(tmp_path: Path) -> None:
    rows = make_rows(4)
    data = write_split(tmp_path, rows)
    # IoU 1.0, 0.8, 0.3, 0.0
    boxes = [[100, 100, 100, 100], [100, 100, 80, 100], [100, 100, 30, 100], [500, 500, 10, 10]]
    preds = write_jsonl(tmp_path / "p.jsonl", [{"sample_id": r["sample_id"], "box": b} for r, b in zip(rows, boxes)])
    result = score_predictions(preds, data, n_boot=50).to_dict()
    assert result["acc@0.5"] == 0.5
    assert result["acc@0.25"] == 0.75
    assert result["acc@0.75"] == 0.5
    # Acc@t over 0.50..0.95: sample 1 hits all 10, sample 2 hits 0.50..0.80 (7), others none
    assert result["acc@[0.5:0.95]"] == pytest.approx((10 + 7) / 40)
    assert result["mean_iou"] == pytest.approx((1 + 0.8 + 0.3 + 0) / 4)


def test_official_truncates_ground_truth_to_integers(tmp_path: Path) -> None:
    rows = make_rows(1, target_box=[10.9, 10.9, 100.5, 100.5])
    data = write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "p.jsonl", [{"sample_id": "s00000", "box": [10, 10, 100, 100]}])
    assert score_predictions(preds, data, rule="official").to_dict()["mean_iou"] == 1.0
    assert score_predictions(preds, data).to_dict()["mean_iou"] < 1.0


def test_ci_width_shrinks_as_n_grows(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    widths = []
    for n in (50, 500, 5000):
        hits = (rng.random(n) < 0.5).astype(float)
        codes = np.arange(n) // 2
        result = cluster_ci(codes, hits, int(codes.max()) + 1, n_boot=500, seed=1, key="acc")
        widths.append(result.hi - result.lo)
    assert widths[0] > widths[1] > widths[2] > 0
    assert widths[0] / widths[2] > 5  # about sqrt(100) = 10


def test_bootstrap_is_seeded_and_resamples_frames(tmp_path: Path) -> None:
    hits = np.array([1.0, 1.0, 0.0, 0.0] * 50)
    one_frame_each = np.arange(200)
    paired = np.arange(200) // 2  # hits come in pairs from one frame: the CI must widen
    a = cluster_ci(one_frame_each, hits, 200, n_boot=2000, seed=3, key="k")
    b = cluster_ci(one_frame_each, hits, 200, n_boot=2000, seed=3, key="k")
    c = cluster_ci(paired, hits, 100, n_boot=2000, seed=3, key="k")
    assert (a.lo, a.hi) == (b.lo, b.hi)
    assert (c.hi - c.lo) > 1.2 * (a.hi - a.lo)
    assert a.method == "profiles"


def test_mean_iou_bootstrap_binned_path_agrees_with_exact() -> None:
    from evaluators import bootstrap

    rng = np.random.default_rng(5)
    n = 30_000
    codes = np.arange(n)
    iou = rng.random(n)
    exact = cluster_ci(codes[:5000], iou[:5000], 5000, n_boot=400, seed=0, key="m", integer=False)
    assert exact.method == "clusters"
    binned = cluster_ci(codes, iou, n, n_boot=400, seed=0, key="m", integer=False)
    assert binned.method == "binned-profiles" and binned.grid is not None
    assert binned.lo < iou.mean() < binned.hi
    expected_half = 1.96 * iou.std() / np.sqrt(n)
    assert (binned.hi - binned.lo) / 2 == pytest.approx(expected_half, rel=0.15)
    assert bootstrap.MAX_PROFILES >= 100


def test_binned_mean_iou_interval_equals_resampling_the_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    """The binned profiles' rounding is far below the bootstrap's own Monte Carlo error: with
    frames of 1-4 rows (the coarsest grid), both ends match direct frame resampling to within
    10 % of the interval's width (their Monte Carlo error at 2,000 resamples is ~1.5 %)."""
    from evaluators import bootstrap

    rng = np.random.default_rng(8)
    sizes = rng.choice([1, 2, 3, 4], size=24_000, p=[0.8, 0.12, 0.05, 0.03])
    codes = np.repeat(np.arange(len(sizes)), sizes)
    iou = np.where(rng.random(len(codes)) < 0.45, rng.uniform(0.5, 1.0, len(codes)), rng.uniform(0, 0.5, len(codes)))
    binned = cluster_ci(codes, iou, len(sizes), n_boot=2000, seed=1, key="m", integer=False)
    assert binned.method == "binned-profiles" and binned.grid == pytest.approx(10 / (bootstrap.MAX_PROFILES - 4))
    monkeypatch.setattr(bootstrap, "INDEX_MAX_CLUSTERS", 10**9)
    exact = cluster_ci(codes, iou, len(sizes), n_boot=2000, seed=2, key="m", integer=False)
    assert exact.method == "clusters"
    width = exact.hi - exact.lo
    assert abs(binned.lo - exact.lo) < 0.1 * width and abs(binned.hi - exact.hi) < 0.1 * width


def test_breakdowns_buckets_and_small_n(tmp_path: Path) -> None:
    rows = make_rows(40)
    for i, row in enumerate(rows):
        if i < 10:
            row.update(
                target_category="human.pedestrian.adult",
                target_box=[100.0, 100.0, 20.0, 40.0],
                expression="pick up the man on the left",
            )
        row["target_box_3d"] = {
            "center": [0.0, 0.0, 5.0 + i],
            "size": [1, 1, 1],
            "rotation": [1, 0, 0, 0],
            "frame": "camera",
        }
    data = write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "p.jsonl", perfect(rows))
    result = score_predictions(preds, data, n_boot=100).to_dict()
    b = result["breakdowns"]
    assert set(b) == {"expression_type", "category", "distance", "size", "length", "same_category_candidates"}
    assert b["category"]["pedestrian"]["n"] == 10 and b["category"]["car"]["n"] == 30
    assert b["category"]["pedestrian"]["small_n"] is True and b["category"]["car"]["small_n"] is False
    assert b["size"]["small"]["n"] == 10 and b["size"]["large"]["n"] == 30
    # distances 5..44 m
    assert (b["distance"]["<15m"]["n"], b["distance"]["15-30m"]["n"], b["distance"][">=30m"]["n"]) == (10, 15, 15)
    assert b["expression_type"]["spatial"]["n"] == 10 and b["expression_type"]["category-only"]["n"] == 30
    assert b["same_category_candidates"] == {"unknown": b["same_category_candidates"]["unknown"]}
    assert b["category"]["car"]["acc@0.5"] == 1.0 and 0.8 < b["category"]["car"]["ci95"][0] < 1.0  # never zero width
    assert b["category"]["car"]["ci95"][1] == 1.0
    assert result["taxonomy_version"] == "driving-v2"  # the default vocabulary for driving data


def test_same_category_candidates(tmp_path: Path) -> None:
    def cand(i: int, category: str) -> dict[str, object]:
        return {"id": str(i), "category": category, "box": [0.0, 0.0, 10.0, 10.0], "source": "gt"}

    rows = make_rows(3)
    rows[0]["candidates"] = [cand(0, "vehicle.car"), cand(1, "vehicle.car"), cand(2, "human.pedestrian.adult")]
    rows[1]["candidates"] = [cand(0, "vehicle.car")]
    data = write_split(tmp_path, rows)
    report = score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0)
    table = report.per_sample_table()
    assert table["same_category_candidates"].to_pylist() == [2, 1, None]
    assert table["same_category_bucket"].to_pylist() == ["2", "1", "unknown"]


def test_tags_from_a_data_column(tmp_path: Path) -> None:
    rows = make_rows(3)
    rows[0]["expression_tags"] = ["llm-color", "llm-spatial"]
    rows[1]["expression_tags"] = ["llm-color"]
    data = write_split(tmp_path, rows)
    report = score_predictions(
        write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, tags_column="expression_tags", n_boot=0
    )
    result = report.to_dict()
    assert result["taxonomy_version"] == "column:expression_tags"
    assert {k: v["n"] for k, v in result["breakdowns"]["expression_type"].items()} == {
        "llm-color": 2,
        "llm-spatial": 1,
        "(none)": 1,
    }
    assert report.per_sample["tags"].map(list).tolist() == [["llm-color", "llm-spatial"], ["llm-color"], []]
    with pytest.raises(InputError, match="has no column 'nope'"):
        score_predictions(write_jsonl(tmp_path / "q.jsonl", perfect(rows)), data, tags_column="nope")


def test_null_box_with_error_is_a_miss_and_counted(tmp_path: Path) -> None:
    rows = make_rows(3)
    data = write_split(tmp_path, rows)
    records = perfect(rows)
    records[0] = {"sample_id": "s00000", "box": None, "error": "parse_failure", "raw_output": "I think it is the car"}
    records[1] = {**records[1], "error": "id_out_of_range", "fallback": "highest_score"}
    report = score_predictions(write_jsonl(tmp_path / "p.jsonl", records), data, n_boot=0)
    result = report.to_dict()
    assert result["hits"] == 2
    assert result["failures"]["null_box_with_error"] == 1
    assert result["failures"]["errors"] == {"id_out_of_range": 1, "parse_failure": 1}
    assert result["failures"]["fallbacks"] == {"highest_score": 1}
    frame = report.per_sample
    assert frame.loc[0, "iou"] == 0.0 and frame.loc[0, "raw_output"] == "I think it is the car"
    assert frame.loc[0, "pred_box"] is None


def test_boxes_outside_the_image_are_scored_as_given_and_counted(tmp_path: Path) -> None:
    rows = make_rows(2, target_box=[1550.0, 100.0, 50.0, 50.0])
    data = write_split(tmp_path, rows)
    records = [
        {"sample_id": "s00000", "box": [1550, 100, 100, 50]},
        {"sample_id": "s00001", "box": [2000, 100, 50, 50]},
    ]
    result = score_predictions(write_jsonl(tmp_path / "p.jsonl", records), data, n_boot=0).to_dict()
    assert result["failures"]["outside_image"] == 2 and result["failures"]["fully_outside_image"] == 1
    assert result["mean_iou"] == pytest.approx(0.25)  # 50x50 of a 100x50 box: 0.5; the other 0


def test_missing_ids_error_and_missing_as_wrong(tmp_path: Path) -> None:
    rows = make_rows(10)
    data = write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "p.jsonl", perfect(rows)[:6])
    with pytest.raises(InputError) as error:
        score_predictions(preds, data)
    assert "4 of the 10 sample ids in the data (demo test, test.parquet) have no prediction" in str(error.value)
    assert "e.g. s00006, s00007, s00008, ..." in str(error.value)
    assert "pass missing_as_wrong=True to score them as misses" in str(error.value)
    result = score_predictions(preds, data, missing_as_wrong=True, n_boot=0).to_dict()
    assert result["acc@0.5"] == 0.6 and result["failures"]["missing_scored_as_wrong"] == 4


def test_wrong_split_is_named(tmp_path: Path) -> None:
    val = make_rows(5, split="val")
    for i, row in enumerate(val):
        row["sample_id"] = f"v{i}"
    write_split(tmp_path, val, split="val")
    test_path = write_split(tmp_path, make_rows(5))
    preds = write_jsonl(tmp_path / "val_preds.jsonl", perfect(val))
    with pytest.raises(InputError) as error:
        score_predictions(preds, test_path)
    message = str(error.value)
    assert "5 of the 5 sample ids in the data (demo test, test.parquet) have no prediction" in message
    assert "5 of the 5 predictions are sample ids of split 'val'" in message and "wrong split?" in message
    assert f"Score them with data_path={tmp_path / 'demo' / 'val.parquet'}" in message
    assert "missing_as_wrong" not in message  # scoring them all as misses is never what is wanted here


def test_ids_that_differ_only_in_case_or_spaces_are_pointed_out(tmp_path: Path) -> None:
    rows = make_rows(4)
    data = write_split(tmp_path, rows)
    records = perfect(rows)
    records[0]["sample_id"] = "S00000"
    records[1]["sample_id"] = " s00001 "
    with pytest.raises(InputError) as error:
        score_predictions(write_jsonl(tmp_path / "p.jsonl", records), data)
    message = str(error.value)
    assert "2 of the 4 sample ids in the data (demo test, test.parquet) have no prediction" in message
    assert "4 of the 4 prediction ids would match with spaces trimmed and case ignored" in message
    assert "missing_as_wrong" not in message


def test_a_folder_needs_a_split(tmp_path: Path) -> None:
    rows = make_rows(3)
    write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "p.jsonl", perfect(rows))
    with pytest.raises(InputError, match=r"is a folder: pass split= .*found: demo/test"):
        score_predictions(preds, tmp_path)
    assert score_predictions(preds, tmp_path, split="test", n_boot=0).to_dict()["acc@0.5"] == 1.0


def test_data_without_targets_is_an_error(tmp_path: Path) -> None:
    rows = make_rows(3, target_box=None)
    data = write_split(tmp_path, rows)
    with pytest.raises(InputError, match="has no target boxes in any of its 3 rows"):
        score_predictions(write_jsonl(tmp_path / "p.jsonl", [{"sample_id": "s00000", "box": [1, 1, 1, 1]}]), data)


def test_formats_give_the_same_result(tmp_path: Path) -> None:
    rows = make_rows(6, frames=3)
    data = write_split(tmp_path, rows)
    boxes = [
        [100, 100, 100, 100],
        [100, 100, 60, 100],
        [90, 95, 100, 100],
        [0, 0, 10, 10],
        [100, 100, 40, 100],
        [150, 150, 100, 100],
    ]
    ids = [r["sample_id"] for r in rows]
    jsonl = write_jsonl(tmp_path / "p.jsonl", [{"sample_id": i, "box": b} for i, b in zip(ids, boxes)])
    official = tmp_path / "p.json"
    official.write_text(json.dumps(dict(zip(ids, boxes))))
    csv = tmp_path / "p.csv"
    csv.write_text(
        "sample_id,x,y,w,h,score\n" + "".join(f"{i},{b[0]},{b[1]},{b[2]},{b[3]},0.5\n" for i, b in zip(ids, boxes))
    )
    parquet = tmp_path / "p.parquet"
    pq.write_table(pa.table({"sample_id": ids, "box": [[float(v) for v in b] for b in boxes]}), parquet)
    xyxy = write_jsonl(
        tmp_path / "xyxy.jsonl",
        [{"sample_id": i, "box": [b[0], b[1], b[0] + b[2], b[1] + b[3]]} for i, b in zip(ids, boxes)],
    )
    # what pandas and other writers produce: category (dictionary) ids and texts, float32 or
    # fixed-size boxes, large strings
    flat = pa.array([float(v) for b in boxes for v in b], pa.float32())
    variants = [
        pa.table(
            {
                "sample_id": pa.array(ids).dictionary_encode(),
                "box": pa.FixedSizeListArray.from_arrays(flat, 4),
                "raw_output": pa.array(["id 1"] * len(ids)).dictionary_encode(),
            }
        ),
        pa.table({"sample_id": pa.array(ids, pa.large_string()), "box": pa.array(boxes, pa.large_list(pa.int64()))}),
    ]
    written = []
    for k, table in enumerate(variants):
        written.append(tmp_path / f"variant{k}.parquet")
        pq.write_table(table, written[-1])
    results = [score_predictions(p, data, n_boot=200).to_dict() for p in (jsonl, official, csv, parquet, *written)]
    results.append(score_predictions(xyxy, data, box_format="xyxy", n_boot=200).to_dict())
    formats = [r["provenance"]["predictions_format"] for r in results]
    assert formats == ["jsonl", "talk2car-json", "csv", "parquet", "parquet", "parquet", "jsonl"]
    for r in results[1:]:
        assert (r["acc@0.5"], r["mean_iou"], r["ci95"]) == (
            results[0]["acc@0.5"],
            results[0]["mean_iou"],
            results[0]["ci95"],
        )


def test_run_metadata_from_sidecar_and_parquet(tmp_path: Path) -> None:
    rows = make_rows(2)
    data = write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "llm-rg.jsonl", perfect(rows))
    meta = {"method": "llm-rg", "method_version": "0.1", "models": {"llm": "qwen"}, "data_sha256": "0" * 64}
    (tmp_path / "llm-rg.meta.json").write_text(json.dumps(meta))
    report = score_predictions(preds, data, n_boot=0)
    result = report.to_dict()
    assert result["run"] == meta and result["provenance"]["run_metadata"] == "llm-rg.meta.json"
    assert any("predictions were made on data sha256 000000000000" in w for w in report.warnings)
    table = pa.table({"sample_id": [r["sample_id"] for r in rows], "box": [r["target_box"] for r in rows]})
    table = table.replace_schema_metadata({b"llmrg_run": json.dumps({"method": "pq-method"}).encode()})
    pq.write_table(table, tmp_path / "run.parquet")
    assert score_predictions(tmp_path / "run.parquet", data, n_boot=0).to_dict()["run"] == {"method": "pq-method"}


def test_normalised_boxes_are_warned_never_rescaled(tmp_path: Path) -> None:
    rows = make_rows(6)
    data = write_split(tmp_path, rows)
    preds = write_jsonl(
        tmp_path / "p.jsonl", [{"sample_id": r["sample_id"], "box": [0.1, 0.1, 0.2, 0.2]} for r in rows]
    )
    report = score_predictions(preds, data, n_boot=0)
    assert report.to_dict()["acc@0.5"] == 0.0
    assert any("normalised coordinates?" in w for w in report.warnings)


def test_per_sample_columns(tie: tuple[Path, Path]) -> None:
    preds, data = tie
    frame = score_predictions(preds, data, n_boot=0).per_sample
    for column in ("sample_id", "frame_id", "iou", "hit", "pred_box", "target_box", "error", "object_id", "tags"):
        assert column in frame.columns
    for column in ("category_group", "distance_bucket", "size_bucket", "length_bucket", "same_category_bucket"):
        assert column in frame.columns
    assert frame["iou"].tolist() == [0.5, 1.0] and frame["hit"].tolist() == [True, True]
    assert list(frame.loc[0, "pred_box"]) == [100.0, 100.0, 50.0, 100.0]


# ------------------------------------------------------------------ CLI


def test_cli_score_writes_json_and_per_sample(tie: tuple[Path, Path], tmp_path: Path) -> None:
    preds, data = tie
    out, per = tmp_path / "out" / "r.json", tmp_path / "out" / "s.parquet"
    result = runner.invoke(
        app, ["score", str(preds), "--data", str(data), "--json", str(out), "--per-sample", str(per)]
    )
    assert result.exit_code == 0, result.output
    assert "acc@0.5" in result.output and "100.00 %" in result.output
    payload = json.loads(out.read_text())
    for key in ("n", "acc@0.5", "mean_iou", "ci95", "rule", "taxonomy_version", "breakdowns", "provenance"):
        assert key in payload
    assert payload["provenance"]["predictions_sha256"] and payload["provenance"]["schema_version"] == SCHEMA_VERSION
    assert pq.read_table(per).num_rows == 2


def test_cli_official_flag(tie: tuple[Path, Path]) -> None:
    preds, data = tie
    result = runner.invoke(app, ["score", str(preds), "--data", str(data), "--official", "-q"])
    assert result.exit_code == 0, result.output
    assert "acc@0.5 50.00 % (1/2)" in result.output and "official: IoU > t" in result.output


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    import subprocess
    import sys

    rows = make_rows(2)
    data = write_split(tmp_path, rows)
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"sample_id": "s00000", "box": [1, 2, 3]}\n{"sample_id": "s00001", "box": [1, 2, 3, 4]}\n')
    out, per = tmp_path / "r.json", tmp_path / "s.parquet"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "llmrg_data.cli.main",
            "score",
            str(bad),
            "--data",
            str(data),
            "--json",
            str(out),
            "--per-sample",
            str(per),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line]
    assert len(lines) == 1
    assert "bad.jsonl: line 1 (sample_id s00000): box must be exactly 4 numbers" in lines[0]
    assert not out.exists() and not per.exists()
    assert not list(tmp_path.glob(".*.tmp"))


def test_cli_warns_about_ids_not_in_the_data(tmp_path: Path) -> None:
    rows = make_rows(2)
    data = write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "p.jsonl", [*perfect(rows), {"sample_id": "other", "box": [1, 1, 1, 1]}])
    result = runner.invoke(app, ["score", str(preds), "--data", str(data), "-q"])
    assert result.exit_code == 0
    assert "warning: 1 of 3 predictions have sample ids not in the data" in result.output


def test_score_path_imports_no_heavy_modules(tie: tuple[Path, Path]) -> None:
    import subprocess
    import sys

    preds, data = tie
    code = (
        "import sys; from llmrg_data.cli.main import app\n"
        "from typer.testing import CliRunner\n"
        f"r = CliRunner().invoke(app, ['score', {str(preds)!r}, '--data', {str(data)!r}])\n"
        "assert r.exit_code == 0, r.output\n"
        "heavy = ('torch', 'transformers', 'datasets', 'matplotlib', 'pandas', 'methods', 'pydantic')\n"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_text_formats_with_a_byte_order_mark_and_crlf_lines(tmp_path: Path) -> None:
    """Windows editors write a UTF-8 byte order mark and CRLF line ends; every text format reads them."""
    rows = make_rows(6, frames=3)
    data = write_split(tmp_path, rows)
    records = perfect(rows)
    records[0]["box"] = [300.0, 300.0, 50.0, 50.0]
    (tmp_path / "run.meta.json").write_bytes(b"\xef\xbb\xbf" + json.dumps({"method": "bom"}).encode())
    texts = {
        "run.jsonl": "".join(json.dumps(r) + "\r\n" for r in records),
        "run.json": json.dumps({r["sample_id"]: r["box"] for r in records}),
        "run.csv": "sample_id,x,y,w,h\r\n"
        + "".join(f"{r['sample_id']},{','.join(map(str, r['box']))}\r\n" for r in records),
    }
    for name, text in texts.items():
        path = tmp_path / name
        path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
        result = score_predictions(path, data, n_boot=0).to_dict()
        assert (result["n"], result["hits"]) == (6, 5), name
    assert score_predictions(tmp_path / "run.jsonl", data, n_boot=0).to_dict()["run"] == {"method": "bom"}


def test_corner_boxes_given_as_xywh_get_a_warning_not_another_score(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    rows = make_rows(40, frames=20)
    for row in rows:
        row["target_box"] = [float(rng.integers(0, 1400)), float(rng.integers(0, 800)), 120.0, 80.0]
    data = write_split(tmp_path, rows)
    corners = [
        {"sample_id": r["sample_id"], "box": [x, y, x + w, y + h]} for r in rows for x, y, w, h in [r["target_box"]]
    ]
    path = write_jsonl(tmp_path / "corners.jsonl", corners)
    as_given = score_predictions(path, data, n_boot=0)
    warning = [w for w in as_given.warnings if "were they written as xyxy?" in w]
    assert len(warning) == 1 and "mean IoU 1.000 instead of" in warning[0]
    assert as_given.to_dict()["acc@0.5"] < 0.5  # scored as given, never re-read
    as_corners = score_predictions(path, data, box_format="xyxy", n_boot=0)
    assert as_corners.to_dict()["acc@0.5"] == 1.0 and not [w for w in as_corners.warnings if "xyxy?" in w]
    plain = score_predictions(write_jsonl(tmp_path / "plain.jsonl", perfect(rows)), data, n_boot=0)
    assert not [w for w in plain.warnings if "xyxy?" in w]


@pytest.mark.parametrize(
    ("outputs", "line"),
    [
        (["--json", "{pred}"], "{pred}: is the predictions file: --json would overwrite it; choose another path"),
        (["--per-sample", "{data}"], "{data}: is the data file: --per-sample would overwrite it; choose another path"),
        (
            ["--json", "{tmp}/../{name}/r.x", "--per-sample", "{tmp}/r.x"],
            "{tmp}/../{name}/r.x: is given as both --json and --per-sample; choose two paths",
        ),
    ],
)
def test_cli_score_never_writes_over_its_inputs_or_one_output_over_another(
    tmp_path: Path, outputs: list[str], line: str, cli
) -> None:
    rows = make_rows(4)
    data = write_split(tmp_path, rows)
    pred = write_jsonl(tmp_path / "p.jsonl", perfect(rows))
    names = {"pred": str(pred), "data": str(data), "tmp": str(tmp_path), "name": tmp_path.name}
    before = {path: path.read_bytes() for path in (pred, data)}
    result = cli("score", pred, "--data", data, *[o.format(**names) for o in outputs])
    assert result.code == 2 and result.stderr.strip().splitlines() == [f"error: {line.format(**names)}"], result
    assert {path: path.read_bytes() for path in (pred, data)} == before
    assert not (tmp_path / "r.x").exists()


def test_cli_compare_never_writes_over_a_predictions_file(tmp_path: Path, cli) -> None:
    rows = make_rows(4)
    data = write_split(tmp_path / "prepared", rows, split="val")
    first = write_jsonl(tmp_path / "a.jsonl", perfect(rows))
    second = write_jsonl(tmp_path / "b.jsonl", perfect(rows))
    before = second.read_bytes()
    folder = tmp_path / "prepared"
    result = cli("compare", first, second, "--data", folder, "--split", "val", "--json", second)
    assert result.code == 2 and result.stderr.strip() == (
        f"error: {second}: is the predictions file: --json would overwrite it; choose another path"
    )
    assert second.read_bytes() == before
    result = cli("compare", first, second, "--data", folder, "--split", "val", "--json", data)
    assert result.code == 2 and "is the data file: --json would overwrite it" in result.stderr


def test_a_file_given_with_another_split_or_dataset_name_is_an_error(tmp_path: Path) -> None:
    from llmrg_data import load_table

    rows = make_rows(6, split="val")
    data = write_split(tmp_path, rows, split="val")  # tmp_path/demo/val.parquet
    pred = write_jsonl(tmp_path / "p.jsonl", perfect(rows))
    with pytest.raises(InputError, match="is the 'val' split, not the 'test' split asked for"):
        score_predictions(pred, data, split="test", n_boot=0)
    with pytest.raises(InputError, match="is from the 'demo' dataset, not the 'robot' dataset asked for"):
        score_predictions(pred, data, split="val", dataset="robot", n_boot=0)
    with pytest.raises(InputError, match="is the 'val' split"):
        load_table(data, split="test")
    assert score_predictions(pred, data, split="val", dataset="demo", n_boot=0).to_dict()["acc@0.5"] == 1.0


def test_the_wrong_split_hint_reads_only_prepared_splits(tmp_path: Path) -> None:
    rows = make_rows(6, split="test")
    data = write_split(tmp_path, rows, split="test")
    val_rows = make_rows(6, split="val")
    for row in val_rows:
        row["sample_id"] = "v" + row["sample_id"]
    records = perfect(val_rows)
    # a predictions Parquet beside the data holds the same ids, but it is not a split
    pq.write_table(
        pa.table({"sample_id": [r["sample_id"] for r in records], "box": [r["box"] for r in records]}),
        data.parent / "run.parquet",
    )
    with pytest.raises(InputError) as info:
        score_predictions(write_jsonl(tmp_path / "p.jsonl", records), data, n_boot=0)
    assert "run" not in info.value.line() and "none of the 6 prediction ids is in this data" in info.value.line()
    write_split(tmp_path, val_rows, split="val")  # now a real val split beside it: named
    with pytest.raises(InputError, match=r"6 of the 6 predictions are sample ids of split 'val'"):
        score_predictions(write_jsonl(tmp_path / "p.jsonl", records), data, n_boot=0)


def test_thresholds_are_parameters_looked_up_by_value(tmp_path: Path) -> None:
    from evaluators.ground_truth import load_ground_truth
    from evaluators.params import ScoreParams
    from evaluators.predictions import load_predictions
    from evaluators.report import score_loaded

    rows = make_rows(4)
    shifts = (0.0, 25.0, 43.0, 70.0)  # IoU (100 - dx) / (100 + dx): 1.0, 0.6, 0.399, 0.176
    records = [{"sample_id": r["sample_id"], "box": [100.0 + dx, 100.0, 100.0, 100.0]} for r, dx in zip(rows, shifts)]
    preds_path, data = write_jsonl(tmp_path / "p.jsonl", records), write_split(tmp_path, rows)
    preds, gt = load_predictions(preds_path), load_ground_truth(data)
    params = ScoreParams(n_boot=0, acc_thresholds=(0.3, 0.15), iou_thresholds=(0.5, 0.7), headline_threshold=0.3)
    result = score_loaded(preds, gt, params).to_dict()
    assert [key for key in result if key.startswith("acc@")] == ["acc@0.3", "acc@0.15", "acc@[0.5:0.7]"]
    assert (result["acc@0.3"], result["acc@0.15"], result["acc@[0.5:0.7]"]) == (0.75, 1.0, 0.375)
    assert result["hits"] == 3 and result["breakdowns"]["category"]["car"]["acc@0.3"] == 0.75  # the headline
    default = score_loaded(preds, gt, ScoreParams(n_boot=0)).to_dict()
    assert (default["acc@0.5"], default["acc@0.25"], default["acc@0.75"], default["acc@[0.5:0.95]"]) == (
        0.5,
        0.75,
        0.25,
        0.325,  # (1.0 reaches all 10 thresholds, 0.6 three: 0.5, 0.55, 0.6) / 40
    )
    official = ScoreParams(rule="official")  # Acc@0.75 is eval.py's own sixth threshold, 0.7500000000000002
    assert official.threshold_columns[ScoreParams.column(0.75, official.threshold_columns)] == 0.7500000000000002
    with pytest.raises(InputError, match="headline threshold 0.4 is not among"):
        ScoreParams(headline_threshold=0.4)
    with pytest.raises(InputError, match=r"must lie in \(0, 1\] and rise"):
        ScoreParams(iou_thresholds=(0.7, 0.5))
