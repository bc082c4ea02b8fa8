"""Breakdowns the data defines (robot tags and category groups), bucket edges and vocabulary by
domain outside the CLI, frame counts per bucket, and the few-frames warning on the leaderboard."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest
from scorer_data import make_rows, perfect, write_jsonl, write_split

from evaluators import compare_predictions, score_predictions
from llmrg_data.errors import InputError
from llmrg_data.loaders.robot import prepare_robot
from llmrg_data.loaders.robot_synthetic import generate_robot_capture


@pytest.fixture(scope="module")
def robot_split(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[dict]]:
    """A synthetic robot capture prepared with one mapped group, and predictions hitting 2 rows in 3."""
    root = tmp_path_factory.mktemp("robot")
    capture = generate_robot_capture(root / "capture", n_images=6, seed=0)
    data = prepare_robot(capture, root / "prepared", category_groups={"cup": "container"}).paths["test"]
    rows = pq.read_table(data).to_pylist()
    preds = [
        {"sample_id": row["sample_id"], "box": row["target_box"] if i % 3 else [0.0, 0.0, 5.0, 5.0]}
        for i, row in enumerate(rows)
    ]
    return write_jsonl(root / "preds.jsonl", preds), data, rows


def test_robot_data_gets_its_tags_groups_vocabulary_and_distance_edges(robot_split) -> None:  # type: ignore[no-untyped-def]
    preds, data, rows = robot_split
    report = score_predictions(preds, data, n_boot=0)
    result = report.to_dict()
    assert result["taxonomy_version"] == "tabletop-v1"  # without an option: from the data's dataset
    assert result["buckets"]["domain"] == "tabletop" and result["buckets"]["edges"]["distance"] == [2.0, 3.0]
    breakdowns = result["breakdowns"]
    assert list(breakdowns)[:2] == ["expression_type", "data_tags"]  # both, each in its own breakdown
    data_tags = {tag for row in rows for tag in row["expression_tags"] or ()}
    assert set(breakdowns["data_tags"]) == data_tags
    for tag in data_tags:
        carriers = [row for row in rows if tag in (row["expression_tags"] or ())]
        assert breakdowns["data_tags"][tag]["n"] == len(carriers)
    assert set(breakdowns["distance"]) <= {"<2m", "2-3m", ">=3m", "unknown"}
    assert "unknown" not in breakdowns["distance"]  # the robot loader gives every target a depth
    assert set(breakdowns["category"]) == {"ball", "bottle", "box", "container"}  # the capture's groups
    assert breakdowns["category"]["container"]["n"] == sum(row["target_category"] == "cup" for row in rows)
    table = report.per_sample
    assert [list(tags) for tags in table["data_tags"]] == [row["expression_tags"] for row in rows]
    expected_same = [
        sum(
            ("container" if c["category"] == "cup" else c["category"])
            == ("container" if row["target_category"] == "cup" else row["target_category"])
            for c in row["candidates"]
        )
        for row in rows
    ]
    assert table["same_category_candidates"].tolist() == expected_same  # the same groups as the category breakdown
    for buckets in breakdowns.values():
        for entry in buckets.values():
            assert 1 <= entry["frames"] <= 6  # the frame count that marks a rough interval


def test_taxonomy_argument_overrides_the_data_and_moves_the_edges(robot_split) -> None:  # type: ignore[no-untyped-def]
    preds, data, _ = robot_split
    result = score_predictions(preds, data, n_boot=0, taxonomy="driving-v2").to_dict()
    assert result["taxonomy_version"] == "driving-v2" and result["buckets"]["domain"] == "driving"
    assert set(result["breakdowns"]["distance"]) == {"<15m"}  # driving edges: 1-4 m is all one bucket
    assert score_predictions(preds, data, n_boot=0, taxonomy="1.0").to_dict()["taxonomy_version"] == "driving-v1"
    with pytest.raises(InputError, match=r"^taxonomy=: unknown taxonomy 'driving-v9'"):
        score_predictions(preds, data, n_boot=0, taxonomy="driving-v9")


def test_compare_tags_robot_data_with_its_vocabulary(robot_split, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    preds, data, rows = robot_split
    oracle = write_jsonl(
        tmp_path / "oracle.jsonl", [{"sample_id": r["sample_id"], "box": r["target_box"]} for r in rows]
    )
    comparison = compare_predictions({"a": preds, "b": oracle}, data, n_boot=0)
    assert {r.summary["taxonomy_version"] for r in comparison.reports.values()} == {"tabletop-v1"}


def test_driving_data_keeps_its_breakdowns_and_per_sample_columns(tmp_path: Path) -> None:
    rows = make_rows(40, frames=20)
    data = write_split(tmp_path, rows)
    report = score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0)
    result = report.to_dict()
    assert result["taxonomy_version"] == "driving-v2" and result["buckets"]["domain"] == "driving"
    assert "data_tags" not in result["breakdowns"] and "data_tags" not in report.per_sample.columns
    assert result["breakdowns"]["expression_type"]["category-only"]["frames"] == 20
    assert list(result["breakdowns"]) == [
        "expression_type",
        "category",
        "distance",
        "size",
        "length",
        "same_category_candidates",
    ]


def test_library_messages_name_arguments_and_the_cli_its_flags(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    rows = make_rows(4)
    write_split(tmp_path, rows)
    preds = write_jsonl(tmp_path / "p.jsonl", perfect(rows)[:2])
    with pytest.raises(InputError, match="pass split= to choose"):
        score_predictions(preds, tmp_path)
    with pytest.raises(InputError, match="pass missing_as_wrong=True to score them as misses"):
        score_predictions(preds, tmp_path / "demo" / "test.parquet")
    folder = cli("score", preds, "--data", tmp_path)
    assert folder.code == 2 and "pass --split to choose" in folder.stderr and "split=" not in folder.stderr
    missing = cli("score", preds, "--data", tmp_path / "demo" / "test.parquet")
    assert missing.code == 2 and "pass --missing-as-wrong to score" in missing.stderr
    other = write_jsonl(tmp_path / "q.jsonl", perfect(rows))
    compared = cli("compare", preds, other, "--data", tmp_path)
    assert compared.code == 2 and "pass --split to choose" in compared.stderr


def test_few_frames_reach_the_board_tables_and_page(robot_split, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import leaderboard
    from leaderboard.board import load_board
    from leaderboard.render_html import render_html
    from leaderboard.render_latex import render_latex
    from leaderboard.render_markdown import render_markdown
    from leaderboard.site import view_of

    preds, data, rows = robot_split
    oracle = write_jsonl(
        tmp_path / "oracle.jsonl", [{"sample_id": r["sample_id"], "box": r["target_box"]} for r in rows]
    )
    board = tmp_path / "board"
    leaderboard.init_board(board, title="robot")
    leaderboard.add(board, preds, [data], name="Two in three")
    leaderboard.add(board, oracle, [data], name="Oracle")
    view, versions = view_of(load_board(board))
    assert not view.stale  # robot results tagged with tabletop-v1 are current
    notes = view.splits[("robot", "test")].notes
    assert any("Oracle, Two in three: 95 % interval from only 6 frame(s) (fewer than 10)" in n for n in notes)
    cells = [c for _, cs in view.breakdowns[("robot", "test", "expression_type")].rows for c in cs.values()]
    assert cells and all(c.few_frames for c in cells if c.value is not None)
    page = render_html(view, versions)
    assert "interval from only 6 frame(s)" in page and "† marks buckets whose interval" in page
    assert ("robot", "test", "data_tags") in view.breakdowns  # the data's own tags beside the computed ones
    assert "Acc@0.5 by the data&#x27;s own expression tags" in page
    markdown = render_markdown(view, versions)
    assert "Note: Oracle, Two in three: 95 % interval from only 6 frame(s)" in markdown and "†" in markdown
    assert "Interval from fewer than 10 frames: rough." in render_latex(view, versions)


def test_a_new_dimension_is_one_registry_entry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np

    from evaluators import aggregate, buckets, per_sample

    parity = buckets.Dimension(
        "frame_parity", "parity_bucket", lambda gt, params: (gt.frame_codes % 2, ("even", "odd"))
    )
    for module in (buckets, per_sample, aggregate):
        monkeypatch.setattr(module, "DIMENSIONS", (*buckets.DIMENSIONS, parity))
    rows = make_rows(20, frames=20)
    data = write_split(tmp_path, rows)
    report = score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0)
    assert {k: v["n"] for k, v in report.to_dict()["breakdowns"]["frame_parity"].items()} == {"even": 10, "odd": 10}
    table = report.per_sample_table()
    assert "parity_bucket" in table.column_names
    assert table.column("parity_bucket").to_pylist() == ["even", "odd"] * 10
    assert np.all(table.column("hit").to_numpy())


def test_prepare_stores_the_expression_types_and_scoring_reuses_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import llmrg_data.taxonomy as taxonomy
    from llmrg_data.schema import read_table

    rows = make_rows(4, expression="follow the red car on the left")
    data = write_split(tmp_path, rows)
    table, meta = read_table(data)
    assert meta["expression_types"] == "driving-v2"  # the vocabulary of the data's dataset
    assert table.column("expression_types").to_pylist() == [["color", "spatial"]] * 4
    expected = score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0).to_dict()

    def tag_again(*args: object) -> list[str]:
        raise AssertionError("the expressions were tagged again at score time")

    monkeypatch.setattr(taxonomy, "expression_tags", tag_again)
    reused = score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0).to_dict()
    assert reused["breakdowns"] == expected["breakdowns"] and set(reused["breakdowns"]["expression_type"]) == {
        "color",
        "spatial",
    }
    with pytest.raises(AssertionError, match="tagged again"):  # another vocabulary: tagged in that one
        score_predictions(write_jsonl(tmp_path / "p.jsonl", perfect(rows)), data, n_boot=0, taxonomy="driving-v1")
