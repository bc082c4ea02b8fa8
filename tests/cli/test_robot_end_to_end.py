"""Robot path end to end: generator -> prepare robot -> a model-free method -> the scorer."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import evaluators
import methods
from llmrg_data.loaders.robot import prepare_robot
from llmrg_data.loaders.robot_synthetic import generate_robot_capture
from llmrg_data.schema import read_table


@pytest.fixture(scope="module")
def robot_split(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = generate_robot_capture(tmp_path_factory.mktemp("capture") / "lab", n_images=6, seed=2)
    return prepare_robot(root, tmp_path_factory.mktemp("prepared")).paths["test"]


def test_oracle_and_largest_run_and_score(tmp_path: Path, robot_split: Path) -> None:
    rows = read_table(robot_split)[0].to_pylist()
    oracle = methods.run_method("oracle", robot_split, tmp_path / "oracle.jsonl")
    largest = methods.run_method("largest", robot_split, tmp_path / "largest.jsonl")
    assert oracle.rows == largest.rows == len(rows) and oracle.complete
    predictions = [json.loads(line) for line in (tmp_path / "oracle.jsonl").read_text().splitlines()]
    assert {p["sample_id"]: p["box"] for p in predictions} == {r["sample_id"]: r["target_box"] for r in rows}

    perfect = evaluators.score_predictions(tmp_path / "oracle.jsonl", robot_split, n_boot=0).to_dict()
    baseline = evaluators.score_predictions(tmp_path / "largest.jsonl", robot_split, n_boot=0).to_dict()
    assert perfect["n"] == len(rows) and perfect["acc@0.5"] == pytest.approx(1.0)
    assert perfect["mean_iou"] == pytest.approx(1.0)
    # "largest" picks the biggest box: right exactly where the target is the biggest object of its image
    biggest = sum(max(r["candidates"], key=lambda c: c["box"][2] * c["box"][3])["id"] == r["target_id"] for r in rows)
    assert 0 < biggest < len(rows)
    assert baseline["hits"] == biggest and baseline["acc@0.5"] == pytest.approx(biggest / len(rows))


def test_category_match_uses_the_capture_own_categories(tmp_path: Path, robot_split: Path) -> None:
    rows = read_table(robot_split)[0].to_pylist()
    summary = methods.run_method("category-match", robot_split, tmp_path / "cm.jsonl")
    predictions = [json.loads(line) for line in (tmp_path / "cm.jsonl").read_text().splitlines()]
    matched = [p for p in predictions if p.get("error") != "no_category_match"]
    assert summary.rows == len(rows) and len(matched) > len(rows) // 2
    report = evaluators.score_predictions(tmp_path / "cm.jsonl", robot_split, n_boot=0).to_dict()
    assert report["n"] == len(rows)
