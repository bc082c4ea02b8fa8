"""The scorer's fast paths give what the plain computation gives.

Fixed-width id hashing and frame runs against arrow's hash tables, the cluster-parts bootstrap
against :func:`bootstrap_totals` on per-cluster totals, the one-comparison join against the hash
join, and the lazily read poses against a full read.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from test_scorer_support import make_rows, perfect, write_jsonl, write_split

from evaluators import arrow, score_predictions
from evaluators.bootstrap import INDEX_MAX_CLUSTERS, Clusters, bootstrap_totals, cluster_totals, rng_for
from llmrg_data.errors import InputError


def _random_strings(rng: np.random.Generator, n: int) -> list[str]:
    kind = rng.integers(0, 3)
    if kind == 0:  # fixed width, 32 hex characters (Talk2Car command tokens)
        return [f"{v:032x}" for v in rng.integers(0, max(2, n // 2), n)]
    if kind == 1:  # fixed width, not a multiple of 8 bytes
        return [f"frame{v:04d}" for v in rng.integers(0, max(2, n // 2), n)]
    return [f"f{v}" for v in rng.integers(0, 15, n)]  # variable width


@pytest.mark.parametrize("seed", range(6))
def test_all_distinct_and_cluster_codes_match_arrow(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(300):
        n = int(rng.integers(1, 60))
        values = _random_strings(rng, n)
        if rng.random() < 0.5:
            values.sort()  # contiguous runs: the numpy path
        if rng.random() < 0.3:
            values = list(dict.fromkeys(values))  # all distinct
        array = pa.array(values, pa.string())
        if len(array) > 3 and rng.random() < 0.3:
            array = array.slice(1, len(array) - 2)  # an offset into the buffers
        values = array.to_pylist()
        assert arrow.all_distinct(array) == (len(set(values)) == len(values))
        codes, n_codes = arrow.cluster_codes(array)
        encoded = pc.dictionary_encode(array)
        assert n_codes == len(encoded.dictionary)
        assert codes.tolist() == encoded.indices.to_pylist()


@pytest.mark.parametrize("seed", range(3))
def test_fixed_width_join_matches_index_in(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pool = [f"{v:032x}" for v in range(80)]
    for _ in range(300):
        values = pa.array([pool[i] for i in rng.integers(0, 80, int(rng.integers(1, 50)))], pa.string())
        chosen = list(dict.fromkeys(pool[i] for i in rng.integers(0, 80, int(rng.integers(1, 50)))))
        twice = rng.random() < 0.2
        value_set = pa.array(chosen + chosen[:1] if twice else chosen, pa.string())
        index = arrow.fixed_width_index(values, value_set)
        if twice:
            assert index is None  # a duplicate: left to arrow and the strict reader
            continue
        expected = [-1 if i is None else i for i in pc.index_in(values, value_set=value_set).to_pylist()]
        assert index is not None and index.tolist() == expected
    assert arrow.fixed_width_index(pa.array(["abc"]), pa.array(["abcd"])) is None  # widths differ
    assert arrow.fixed_width_index(pa.array(["abc", "de"]), pa.array(["abc"])) is None  # not fixed width


def test_hash_collisions_fall_back_to_arrow(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(arrow, "hash_words", lambda words: np.zeros(len(words), dtype=np.uint64))
    distinct = pa.array([f"{i:032x}" for i in range(50)], pa.string())
    assert arrow.all_distinct(distinct)  # every hash collides, arrow decides
    twice = pa.array(["a" * 8, "b" * 8, "a" * 8], pa.string())
    assert not arrow.all_distinct(twice)
    codes, n_codes = arrow.cluster_codes(twice)
    assert (codes.tolist(), n_codes) == ([0, 1, 0], 2)
    assert arrow.fixed_width_index(distinct, distinct) is None  # colliding hashes: arrow joins


def _frames(rng: np.random.Generator, n_clusters: int) -> np.ndarray:
    sizes = rng.choice([1, 1, 1, 2, 3, 5], size=n_clusters)
    codes = np.repeat(np.arange(n_clusters), sizes)
    return codes if rng.random() < 0.5 else rng.permutation(codes)


@pytest.mark.parametrize("seed", range(4))
def test_cluster_parts_intervals_equal_bootstrap_totals(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(50, 3000))
    codes = _frames(rng, k)
    hits = rng.random(len(codes)) < 0.45
    clusters = Clusters.of(codes, k)
    split_hits = clusters.split(hits)

    buckets = rng.integers(0, 4, len(codes)).astype(np.int8)
    layout = clusters.codes_layout(buckets, 4)
    rngs = {label: rng_for(seed, f"b{label}") for label in layout.groups}
    for label, (n_hit, ci) in clusters.codes_cis(layout, split_hits, 300, rngs).items():
        weights, sums = cluster_totals(codes, hits.astype(float), k, mask=buckets == label)
        expected = bootstrap_totals(weights, sums, 300, rng_for(seed, f"b{label}"), integer=True)
        assert (ci.lo, ci.hi, ci.method) == (expected.lo, expected.hi, expected.method)
        assert n_hit == int(hits[buckets == label].sum())
        assert layout.groups[label].n == int((buckets == label).sum())

    mask = rng.random(len(codes)) < 0.3
    n_hit, ci = clusters.mask_ci(clusters.mask_layout(mask), split_hits, 300, rng_for(seed, "m"))
    weights, sums = cluster_totals(codes, hits.astype(float), k, mask=mask)
    expected = bootstrap_totals(weights, sums, 300, rng_for(seed, "m"), integer=True)
    assert (ci.lo, ci.hi) == (expected.lo, expected.hi) and n_hit == int(hits[mask].sum())

    counts = rng.integers(0, 11, len(codes)).astype(np.int8)  # thresholds reached, 0..10
    weights, sums = cluster_totals(codes, counts.astype(float), k)
    expected = bootstrap_totals(weights, sums, 300, rng_for(seed, "c"), integer=True)
    ci = clusters.all_ci(counts, 300, rng_for(seed, "c"))
    assert (ci.lo, ci.hi) == (expected.lo, expected.hi)

    iou = rng.random(len(codes))
    weights, sums = cluster_totals(codes, iou, k)
    expected = bootstrap_totals(weights, sums, 300, rng_for(seed, "i"), integer=False)
    ci = clusters.mean_ci(iou, 300, rng_for(seed, "i"))
    assert (ci.lo, ci.hi, ci.method) == (expected.lo, expected.hi, expected.method)


def _reference_profiles(rows, sums, single_hist, n_clusters):
    """Profiles counted one cluster at a time: (rows, sum) pairs in sorted order, empty clusters last."""
    pairs: dict[tuple[int, int], int] = {}
    for w, s in zip(rows.tolist(), sums.tolist()):
        pairs[(int(w), int(s))] = pairs.get((int(w), int(s)), 0) + 1
    for value, count in enumerate(np.asarray(single_hist).tolist()):
        if count:
            pairs[(1, value)] = pairs.get((1, value), 0) + int(count)
    keys = sorted(pairs)
    pw = [float(w) for w, _ in keys]
    ps = [float(s) for _, s in keys]
    counts = [pairs[k] for k in keys]
    empty = n_clusters - sum(counts)
    if empty or not keys:
        pw, ps, counts = pw + [0.0], ps + [0.0], counts + [empty]
    return pw, ps, counts


@pytest.mark.parametrize("seed", range(3))
def test_cluster_profiles_equal_a_count_of_every_cluster(seed: int) -> None:
    from evaluators.bootstrap import _parts_profiles

    rng = np.random.default_rng(seed)
    for _ in range(200):
        m = int(rng.integers(0, 40))
        rows = rng.integers(2, 6, m)
        sums = np.minimum(rows, rng.integers(0, 6, m)) * int(rng.choice([1, 10]))  # hits, or thresholds reached
        single_hist = rng.integers(0, 5, int(rng.integers(0, 12)))
        n_clusters = m + int(single_hist.sum()) + int(rng.integers(0, 3))
        if rng.random() < 0.1:  # huge sums: the sorted-keys path
            sums = sums + 10**9
        pw, ps, counts = _parts_profiles(rows, sums.astype(float), single_hist, n_clusters)
        assert (pw.tolist(), ps.tolist(), counts.tolist()) == _reference_profiles(rows, sums, single_hist, n_clusters)
        assert pw.dtype == ps.dtype == np.float64 and counts.dtype == np.int64


def test_intervals_drawn_on_threads_equal_those_drawn_in_place() -> None:
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(5)
    k = 4000
    codes = _frames(rng, k)
    hits = rng.random(len(codes)) < 0.4
    clusters = Clusters.of(codes, k)
    split_hits = clusters.split(hits)
    layout = clusters.codes_layout(rng.integers(0, 5, len(codes)), 5)
    mask_layout = clusters.mask_layout(rng.random(len(codes)) < 0.2)
    in_place = clusters.codes_cis(layout, split_hits, 200, {b: rng_for(1, str(b)) for b in layout.groups})
    masked = clusters.mask_ci(mask_layout, split_hits, 200, rng_for(1, "m"))
    with ThreadPoolExecutor(max_workers=2) as pool:
        drawn = clusters.codes_cis(layout, split_hits, 200, {b: rng_for(1, str(b)) for b in layout.groups}, None, pool)
        masked_drawn = clusters.mask_ci(mask_layout, split_hits, 200, rng_for(1, "m"), None, pool)
        assert {b: (n, ci.result()) for b, (n, ci) in drawn.items()} == in_place
        assert (masked_drawn[0], masked_drawn[1].result()) == masked
    with pytest.raises(TypeError, match="boolean hits"):
        clusters.codes_cis(layout, clusters.split(hits.astype(np.int64)), 200, {})


def test_mean_interval_binned_from_parts_equals_the_binned_totals() -> None:
    rng = np.random.default_rng(9)
    k = INDEX_MAX_CLUSTERS + 5000
    codes = _frames(rng, k)
    iou = rng.random(len(codes))
    weights, sums = cluster_totals(codes, iou, k)
    expected = bootstrap_totals(weights, sums, 200, rng_for(0, "mean_iou"), integer=False)
    ci = Clusters.of(codes, k).mean_ci(iou, 200, rng_for(0, "mean_iou"))
    assert ci.method == expected.method == "binned-profiles" and ci.grid == expected.grid
    assert ci.lo == pytest.approx(expected.lo, abs=1e-12) and ci.hi == pytest.approx(expected.hi, abs=1e-12)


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


def test_resamples_drawn_in_blocks_equal_one_draw() -> None:
    from evaluators import bootstrap

    rng = np.random.default_rng(2)
    counts = rng.integers(1, 50, size=40)
    pw = rng.integers(1, 4, size=40).astype(np.float64)
    ps = np.minimum(rng.integers(0, 4, size=40), pw)
    n_boot = 2 * bootstrap._DRAW_BLOCK + 7
    blocked = bootstrap._multinomial_stats(pw, ps, counts, n_boot, np.random.default_rng(9), scale=0.5)
    draws = np.random.default_rng(9).multinomial(int(counts.sum()), counts / counts.sum(), size=n_boot)
    expected = (draws @ ps.astype(np.int64)) * 0.5 / (draws @ pw.astype(np.int64))
    assert np.array_equal(blocked, expected)


def test_bincount_with_written_zeros_equals_numpy_bit_for_bit() -> None:
    from evaluators.bootstrap import WRITTEN_COUNTS_MIN, bincount

    rng = np.random.default_rng(11)
    size = WRITTEN_COUNTS_MIN * 3
    codes = rng.integers(0, size - 5, 200_000)
    for weights in (None, rng.random(len(codes)), rng.random(len(codes)) < 0.3, rng.integers(0, 5, len(codes))):
        for minlength in (0, 10, WRITTEN_COUNTS_MIN, size):
            got, expected = bincount(codes, weights, minlength), np.bincount(codes, weights, minlength)
            assert got.dtype == expected.dtype and got.shape == expected.shape
            assert np.array_equal(got, expected)  # the same sums, added in the same order
    assert np.array_equal(bincount(np.zeros(0, np.int64), minlength=size), np.zeros(size, np.intp))
    with pytest.raises(ValueError):
        bincount(np.array([3, -1]), minlength=size)
    with pytest.raises(TypeError):
        bincount(np.array([0.5, 1.0]), minlength=size)


def test_joint_bucket_sums_equal_one_bincount_per_dimension() -> None:
    from evaluators.compute import JointCodes

    rng = np.random.default_rng(7)
    n = 5000
    clusters = Clusters.of(np.sort(rng.integers(0, 3000, n)), 3000)
    sizes = {"a": 6, "b": 4, "c": 3}
    codes = {name: (rng.integers(0, k, n).astype(np.int8), k) for name, k in sizes.items()}
    tag_codes = rng.integers(0, 9, n).astype(np.int32)
    joint = JointCodes.of(clusters, codes, tag_codes, 9)
    assert joint is not None and joint.shape == (6, 4, 3, 9)
    values = rng.random(n)
    hits = rng.random(n) < 0.4
    single_hits = hits.take(clusters.single_rows)
    cells, hit_cells = joint.sums(values), joint.sums(single_hits, single=True)
    for name, (column, k) in [*codes.items(), ("tag_set", (tag_codes, 9))]:
        np.testing.assert_allclose(joint.marginal(cells, name), np.bincount(column, weights=values, minlength=k))
        expected = np.bincount(column.take(clusters.single_rows), weights=single_hits, minlength=k)
        assert joint.marginal(hit_cells, name).tolist() == expected.tolist()  # counts: exact
    assert JointCodes.of(clusters, codes, tag_codes, 10**6) is None  # too many cells: one bincount per dimension


def test_breakdowns_from_joint_sums_equal_the_per_dimension_counts(tmp_path: Path, monkeypatch) -> None:
    import evaluators.compute as compute

    rng = np.random.default_rng(11)
    categories = [
        "vehicle.car",
        "vehicle.truck",
        "human.pedestrian.adult",
        "vehicle.bus.rigid",
        "movable_object.barrier",
    ]
    texts = ["follow the red car", "park behind the truck on the left", "stop next to the walking man", "the bus"]
    rows = make_rows(600, frames=250)
    for i, row in enumerate(rows):
        side = float(rng.integers(8, 300))
        row["target_box"] = [float(rng.integers(0, 1200)), 40.0, side, side * 0.8]
        row["target_category"] = categories[i % len(categories)]
        row["expression"] = texts[i % len(texts)] + " please" * int(rng.integers(0, 6))
    predictions = perfect(rows)
    for record in predictions[::2]:
        record["box"] = [record["box"][0] + float(rng.integers(0, 60)), 40.0, record["box"][2], record["box"][3]]
    pred, data = write_jsonl(tmp_path / "p.jsonl", predictions), write_split(tmp_path / "d", rows)
    joint = score_predictions(pred, data, n_boot=200).to_dict()
    monkeypatch.setattr(compute, "JOINT_MAX_CELLS", 0)
    plain = score_predictions(pred, data, n_boot=200).to_dict()
    assert joint["breakdowns"].keys() == plain["breakdowns"].keys()
    for dimension, buckets in plain["breakdowns"].items():
        assert joint["breakdowns"][dimension].keys() == buckets.keys()
        for label, entry in buckets.items():
            other = joint["breakdowns"][dimension][label]
            assert {k: v for k, v in other.items() if k != "mean_iou"} == {
                k: v for k, v in entry.items() if k != "mean_iou"
            }
            assert other["mean_iou"] == pytest.approx(entry["mean_iou"], rel=1e-12, abs=1e-15)


def test_the_data_order_guess_reads_the_first_ids(tmp_path: Path) -> None:
    from evaluators.data import first_sample_ids
    from evaluators.predictions import load_predictions
    from evaluators.report import _data_starts_with

    rows = make_rows(200, frames=90)
    data = write_split(tmp_path / "d", rows)
    assert first_sample_ids(data, n=5) == [r["sample_id"] for r in rows[:5]]
    in_order = load_predictions(write_jsonl(tmp_path / "a.jsonl", perfect(rows)))
    reversed_ = load_predictions(write_jsonl(tmp_path / "b.jsonl", perfect(rows[::-1])))
    assert _data_starts_with(data, in_order) and not _data_starts_with(data, reversed_)
    broken = tmp_path / "broken.parquet"
    broken.write_bytes(b"not parquet")
    assert first_sample_ids(broken) is None and not _data_starts_with(broken, in_order)
    import pyarrow.parquet as pq

    for name, table in {"no_ids": pa.table({"x": [1]}), "int_ids": pa.table({"sample_id": [1, 2]})}.items():
        pq.write_table(table, tmp_path / f"{name}.parquet")
        assert first_sample_ids(tmp_path / f"{name}.parquet") is None  # the data thread names the problem


def test_while_reading_runs_once_after_the_predictions_load(tmp_path: Path) -> None:
    rows = make_rows(50, frames=20)
    data = write_split(tmp_path / "d", rows)
    calls: list[str] = []
    report = score_predictions(
        write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=50, while_reading=lambda: calls.append("x")
    )
    assert calls == ["x"] and report.to_dict()["acc@0.5"] == 1.0
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"sample_id": "a", "box": [1, 2, 3]}\n', encoding="utf-8")
    with pytest.raises(InputError):
        score_predictions(bad, data, n_boot=50, while_reading=lambda: calls.append("y"))
    assert calls == ["x"]  # a predictions file that fails to load never gets there


def test_columns_are_read_costliest_first_and_all_of_them(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    from evaluators.data import _largest_first

    n = 2000
    table = pa.table(
        {
            "small": pa.array(["a"] * n),
            "ids": pa.array([f"{i:032x}" for i in range(n)]),
            "boxes": pa.array([[float(i), 1.0, 2.0, 3.0] for i in range(n)], pa.list_(pa.float64())),
            "nested": pa.array([{"center": [1.0, 2.0, float(i)], "frame": "camera"} for i in range(n)]),
        }
    )
    pq.write_table(table, tmp_path / "t.parquet")
    footer = pq.read_metadata(tmp_path / "t.parquet")
    order = _largest_first(footer, ["small", "nested.center", "ids", "boxes", "missing"])
    assert sorted(order) == sorted(["small", "nested.center", "ids", "boxes", "missing"])
    assert order.index("ids") < order.index("small") and order.index("boxes") < order.index("small")
    assert order[-1] == "missing"  # unknown to the footer: no cost
