"""Robot path end to end: generator -> prepare robot -> a model-free method -> the scorer."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from llmrg_data.loaders.robot import prepare_robot
from llmrg_data.loaders.robot_synthetic import generate_robot_capture
from llmrg_data.schema import read_table

methods = pytest.importorskip("methods")
evaluators = pytest.importorskip("evaluators")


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

    score_predictions = getattr(evaluators, "score_predictions", None)
    if score_predictions is None:
        pytest.skip("evaluators.score_predictions is not available in this checkout")
    perfect = score_predictions(tmp_path / "oracle.jsonl", robot_split)
    baseline = score_predictions(tmp_path / "largest.jsonl", robot_split)
    accuracy = _accuracy(perfect)
    assert accuracy == pytest.approx(1.0)
    # "largest" picks the biggest box: right only where the target is the biggest object of its image
    biggest = sum(
        max(r["candidates"], key=lambda c: c["box"][2] * c["box"][3])["id"] == r["target_id"] for r in rows
    ) / len(rows)
    assert _accuracy(baseline) == pytest.approx(biggest)
    assert 0 < biggest < 1


def _accuracy(result: object) -> float:
    """Acc@0.5 from the scorer's result, whichever shape it has (object attribute or mapping)."""
    for name in ("accuracy", "acc50", "acc@0.5"):
        if isinstance(result, dict) and name in result:
            return float(result[name])
        if hasattr(result, name):
            return float(getattr(result, name))
    raise AssertionError(f"cannot find Acc@0.5 in the scorer's result {result!r}")
