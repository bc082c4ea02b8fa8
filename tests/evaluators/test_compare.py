"""Paired comparisons: exact McNemar, Holm, the paired bootstrap and tied groups."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from scorer_data import make_rows, perfect, write_jsonl, write_split
from typer.testing import CliRunner

from evaluators import compare_predictions
from evaluators.compare import holm, mcnemar_exact
from llmrg_data.cli.main import app
from llmrg_data.errors import InputError


def test_mcnemar_exact_values() -> None:
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 5) == 1.0
    assert mcnemar_exact(0, 5) == pytest.approx(2 / 32)
    assert mcnemar_exact(1, 9) == pytest.approx(2 * 11 / 1024)
    assert mcnemar_exact(9, 1) == mcnemar_exact(1, 9)
    # the large-n path agrees with exact integer arithmetic
    assert mcnemar_exact(3, 17) == pytest.approx(2 * sum(math.comb(20, i) for i in range(4)) / 2**20)
    # the large-n (log-space) path agrees with the exact integer path at the switch-over
    from evaluators import intervals

    b, c = 9_800, 10_150
    exact = mcnemar_exact(b, c)
    limit, intervals._EXACT_MCNEMAR_MAX = intervals._EXACT_MCNEMAR_MAX, 0
    try:
        assert mcnemar_exact(b, c) == pytest.approx(exact, rel=1e-9)
    finally:
        intervals._EXACT_MCNEMAR_MAX = limit


def test_holm() -> None:
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.001]) == pytest.approx([0.5, 0.002])
    assert holm([0.9, 0.8, 0.7]) == pytest.approx([1.0, 1.0, 1.0])
    assert holm([0.02, 0.2, 0.01]) == pytest.approx([0.04, 0.2, 0.03])


@pytest.fixture()
def three(tmp_path: Path) -> tuple[dict[str, Path], Path]:
    """strong hits 90/100, strong2 hits 89/100 (one disagreement), weak hits 40/100."""
    rows = make_rows(100, frames=50)
    data = write_split(tmp_path, rows)
    miss = [600.0, 600.0, 10.0, 10.0]

    def preds(name: str, hits: set[int]) -> Path:
        records = [
            {"sample_id": r["sample_id"], "box": r["target_box"] if i in hits else miss} for i, r in enumerate(rows)
        ]
        return write_jsonl(tmp_path / f"{name}.jsonl", records)

    strong = {i for i in range(100) if i % 10 != 9}
    weak = {i for i in range(100) if i % 5 < 2}  # a subset of strong
    return {
        "strong": preds("strong", strong),
        "strong2": preds("strong2", strong - {0}),
        "weak": preds("weak", weak),
    }, data


def test_compare_known_difference(three: tuple[dict[str, Path], Path]) -> None:
    files, data = three
    result = compare_predictions(files, data, n_boot=500, seed=0).to_dict()
    pairs = {(p["a"], p["b"]): p for p in result["pairs"]}
    sw = pairs[("strong", "weak")]
    assert (sw["acc_a"], sw["acc_b"], sw["n"]) == (0.9, 0.4, 100)
    assert sw["diff"] == pytest.approx(0.5) and (sw["a_only"], sw["b_only"]) == (50, 0)
    assert sw["p_value"] == pytest.approx(2 / 2**50) and sw["tied"] is False
    assert sw["ci95"][0] < 0.5 < sw["ci95"][1] and sw["ci95"][0] > 0.3
    ss = pairs[("strong", "strong2")]
    assert (ss["a_only"], ss["b_only"], ss["p_value"], ss["p_holm"], ss["tied"]) == (1, 0, 1.0, 1.0, True)
    assert ss["ci95"][0] < 0.01 < ss["ci95"][1] <= 0.05  # never of zero width (evaluators.intervals)
    # Holm over 3 pairs
    assert sw["p_holm"] == pytest.approx(3 * sw["p_value"])
    assert result["tied_groups"] == [["strong", "strong2"], ["weak"]]
    assert [(m["name"], m["group"]) for m in result["methods"]] == [("strong", 1), ("strong2", 1), ("weak", 2)]


def test_compare_needs_two_files_and_full_coverage(three: tuple[dict[str, Path], Path], tmp_path: Path) -> None:
    files, data = three
    with pytest.raises(InputError, match="at least two"):
        compare_predictions([files["strong"]], data)
    partial = write_jsonl(tmp_path / "partial.jsonl", perfect(make_rows(10)))
    with pytest.raises(InputError, match="90 of the 100 sample ids"):
        compare_predictions([files["strong"], partial], data)
    result = compare_predictions([files["strong"], partial], data, missing_as_wrong=True, n_boot=0).to_dict()
    assert result["pairs"][0]["acc_b"] == 0.1


def test_cli_compare(three: tuple[dict[str, Path], Path], tmp_path: Path) -> None:
    files, data = three
    out = tmp_path / "cmp.json"
    args = ["compare", *map(str, files.values()), "--data", str(data), "--json", str(out), "--n-boot", "200"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "statistically tied:" in result.output and "strong ~ strong2" in result.output
    payload = json.loads(out.read_text())
    assert len(payload["pairs"]) == 3 and payload["alpha"] == 0.05
    labelled = CliRunner().invoke(app, ["compare", *map(str, files.values()), "--data", str(data), "--label", "A"])
    assert labelled.exit_code != 0


def test_compare_leaves_out_warnings_about_buckets_it_never_shows(tmp_path: Path) -> None:
    """A pedestrian bucket of 4 rows on 2 frames: each report warns about its rough interval, and the
    comparison (which shows no breakdown) neither returns nor prints those warnings."""
    rows = make_rows(60, frames=30)
    for row in rows[:4]:
        row["target_category"] = "human.pedestrian.adult"
        row["frame_id"] = "f00000" if row is rows[0] else "f00001"
    data = write_split(tmp_path, rows)
    files = {}
    for step in (2, 3, 4):
        records = perfect(rows)
        for index in range(0, len(records), step):
            records[index]["box"] = [600.0, 600.0, 10.0, 10.0]
        files[f"m{step}"] = write_jsonl(tmp_path / f"m{step}.jsonl", records)
    comparison = compare_predictions(files, data, n_boot=50)
    for name in files:
        assert any("breakdown bucket(s)" in w for w in comparison.reports[name].warnings), name
    assert not any("breakdown bucket" in w for w in comparison.warnings), comparison.warnings
    result = CliRunner().invoke(app, ["compare", *map(str, files.values()), "--data", str(data), "--n-boot", "50"])
    assert result.exit_code == 0, result.output
    assert "breakdown bucket" not in result.output and "warning:" not in result.output


def test_compare_warns_once_when_the_accuracies_come_from_few_frames(tmp_path: Path) -> None:
    rows = make_rows(40, frames=5)
    data = write_split(tmp_path, rows)
    records = perfect(rows)
    records[0]["box"] = [600.0, 600.0, 10.0, 10.0]
    files = {"a": write_jsonl(tmp_path / "a.jsonl", perfect(rows)), "b": write_jsonl(tmp_path / "b.jsonl", records)}
    warnings = compare_predictions(files, data, n_boot=50).warnings
    assert warnings[0] == (
        "accuracies: interval from only 5 frame(s) (fewer than 10): the frames' correlation is estimated from too "
        "few of them, so treat it as rough"
    )
    assert warnings[1].startswith("a - b: interval from only 5 frame(s)") and len(warnings) == 2
