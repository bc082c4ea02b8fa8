"""evaluators.intervals: the accuracy and paired-difference intervals, McNemar and Holm.

scipy and statsmodels (the ``[test]`` extra) are oracles here only; the scorer never imports them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.stats as stats
import statsmodels.stats.multitest as multitest
import statsmodels.stats.proportion as proportion
from benchmark_scripts import benchmark_module

from evaluators.intervals import (
    DIFFERENCE_METHOD,
    FEW_CLUSTERS_WARNING,
    MIN_CLUSTERS,
    NO_SAMPLES_WARNING,
    PROPORTION_METHOD,
    design_effect,
    few_clusters_warning,
    holm,
    mcnemar_exact,
    paired_difference_interval,
    proportion_interval,
)

Z = 1.959963984540054


def _plain_wilson(x: int, n: int) -> tuple[float, float]:
    lo, hi = proportion.proportion_confint(x, n, alpha=0.05, method="wilson")
    return float(lo), float(hi)


# --- McNemar and Holm against the oracles -------------------------------------------------------


@pytest.mark.parametrize(
    "b, c",
    [(0, 0), (0, 1), (1, 0), (3, 3), (12, 3), (3, 12), (0, 25), (40, 41), (5, 60), (250, 310), (1000, 1100)],
)
def test_mcnemar_matches_the_exact_binomial_test(b: int, c: int) -> None:
    expected = 1.0 if b + c == 0 else stats.binomtest(min(b, c), b + c, 0.5, alternative="two-sided").pvalue
    assert mcnemar_exact(b, c) == pytest.approx(expected, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("b, c", [(10_000, 10_300), (12_000, 12_001), (15_000, 15_900), (20_000, 20_000)])
def test_mcnemar_above_the_exact_sum_matches_too(b: int, c: int) -> None:
    """More than 20,000 discordant pairs: the tail is summed in logarithms."""
    expected = stats.binomtest(min(b, c), b + c, 0.5).pvalue
    assert mcnemar_exact(b, c) == pytest.approx(expected, rel=1e-9)


def test_mcnemar_is_symmetric_and_rejects_bad_counts() -> None:
    assert mcnemar_exact(7, 19) == mcnemar_exact(19, 7)
    for b, c in [(-1, 3), (2.5, 3), (1, -2)]:
        with pytest.raises(ValueError, match="non-negative integers"):
            mcnemar_exact(b, c)


@pytest.mark.parametrize("seed", range(6))
def test_holm_matches_statsmodels(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.random(int(rng.integers(1, 12))) ** 3
    if seed % 2:  # ties, zeros and ones
        p[: len(p) // 2] = p[0]
        p[-1] = 1.0 if seed % 3 else 0.0
    expected = multitest.multipletests(p, alpha=0.05, method="holm")[1]
    assert holm(p.tolist()) == pytest.approx(expected.tolist(), rel=1e-15)


def test_holm_keeps_the_input_order_and_rejects_non_p_values() -> None:
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([]) == []
    for bad in ([0.1, float("nan")], [1.5], [-0.1]):
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            holm(bad)


# --- the accuracy interval ----------------------------------------------------------------------


def test_independent_samples_get_the_plain_wilson_interval() -> None:
    """One sample per frame: no design effect. The demo's robot split, 26 hits of 37."""
    hits = np.r_[np.ones(26), np.zeros(11)]
    iv = proportion_interval(hits, np.arange(37))
    assert (iv.lo, iv.hi) == pytest.approx(_plain_wilson(26, 37), rel=1e-12)
    assert (round(100 * iv.lo, 1), round(100 * iv.hi, 1)) == (54.2, 82.5)
    assert iv.method == PROPORTION_METHOD and iv.n_clusters == 37 and iv.warning is None


def test_two_of_four_in_one_frame_has_width() -> None:
    """The bucket the frame bootstrap showed as [50.0, 50.0]: one frame, so one effective sample."""
    iv = proportion_interval(np.array([1, 0, 1, 0]), np.array(["f", "f", "f", "f"]))
    assert 0 < iv.lo < 0.5 < iv.hi < 1
    wilson_one = proportion.proportion_confint(0.5, 1, method="wilson")  # n_eff = 1: a frame counts once
    assert (iv.lo, iv.hi) == pytest.approx(wilson_one, rel=1e-12)
    assert iv.hi - iv.lo > 0.8
    assert iv.n_clusters == 1 and iv.warning == FEW_CLUSTERS_WARNING.format(k=1, min=MIN_CLUSTERS)


def test_clustered_hits_widen_the_interval() -> None:
    frames = np.repeat(np.arange(12), 3)
    together = np.repeat(np.r_[np.ones(6), np.zeros(6)], 3)  # every frame all hits or all misses
    mixed = np.tile([1, 0, 1, 0, 1, 0], 6)  # the same 18 hits spread over the frames
    clustered, spread = proportion_interval(together, frames), proportion_interval(mixed, frames)
    assert design_effect(together, frames) == pytest.approx(3.0)  # rho = 1: a frame counts once
    assert (clustered.lo, clustered.hi) == pytest.approx(_plain_wilson(6, 12), rel=1e-12)
    assert design_effect(mixed, frames) == 1.0  # frames as alike as chance allows: rho clipped at 0
    assert (spread.lo, spread.hi) == pytest.approx(_plain_wilson(18, 36), rel=1e-12)
    assert clustered.hi - clustered.lo > spread.hi - spread.lo


@pytest.mark.parametrize("n, frame_size", [(1, 1), (5, 1), (40, 1), (40, 2), (12, 4)])
def test_none_and_all_hits_intervals(n: int, frame_size: int) -> None:
    """0 / n is [0, z^2 / (n_eff + z^2)], n / n the mirror image; n_eff is the number of frames
    (equal frames, rho taken as 1 since all-equal hits cannot estimate it)."""
    frames = np.arange(n) // frame_size
    n_eff = n / frame_size
    none, every = proportion_interval(np.zeros(n), frames), proportion_interval(np.ones(n, dtype=bool), frames)
    assert none.lo == 0.0 and none.hi == pytest.approx(Z**2 / (n_eff + Z**2), rel=1e-12)
    assert every.hi == 1.0 and every.lo == pytest.approx(1 - none.hi, rel=1e-12)
    assert none.hi > 0 and every.lo < 1


def test_non_zero_width_whenever_the_accuracy_is_inside() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        n = int(rng.integers(2, 40))
        frames = rng.integers(0, int(rng.integers(1, n + 1)), n)
        hits = rng.random(n) < rng.random()
        iv = proportion_interval(hits, frames)
        assert 0 <= iv.lo <= hits.mean() <= iv.hi <= 1
        assert iv.hi - iv.lo > 0.01


def test_design_effect_is_the_anova_estimate() -> None:
    """An independent computation of 1 + (m_w - 1) rho on unequal frames."""
    frames = [[1, 1, 0], [0, 0], [1], [1, 1, 1, 0], [0, 1], [0, 0, 0]]
    values = np.concatenate([np.array(f, float) for f in frames])
    ids = np.concatenate([[i] * len(f) for i, f in enumerate(frames)])
    m = np.array([len(f) for f in frames], float)
    n, k = m.sum(), len(frames)
    mean = values.mean()
    msb = sum(len(f) * (np.mean(f) - mean) ** 2 for f in frames) / (k - 1)
    msw = sum(((np.array(f) - np.mean(f)) ** 2).sum() for f in frames) / (n - k)
    m0 = (n - (m**2).sum() / n) / (k - 1)
    rho = (msb - msw) / (msb + (m0 - 1) * msw)
    assert 0 < rho < 1
    assert design_effect(values, ids) == pytest.approx(1 + ((m**2).sum() / n - 1) * rho, rel=1e-12)
    iv = proportion_interval(values, ids)
    assert (iv.lo, iv.hi) == pytest.approx(
        proportion.proportion_confint(
            values.mean() * n / design_effect(values, ids), n / design_effect(values, ids), method="wilson"
        ),
        rel=1e-12,
    )


def test_few_clusters_warning() -> None:
    hits = np.tile([1, 0, 1], 6)
    for k in (1, 2, MIN_CLUSTERS - 1):
        iv = proportion_interval(hits, np.arange(18) % k)
        assert iv.n_clusters == k
        assert iv.warning == FEW_CLUSTERS_WARNING.format(k=k, min=MIN_CLUSTERS)
        assert f"only {k} frame" in iv.warning
    assert proportion_interval(hits, np.arange(18) % MIN_CLUSTERS).warning is None
    assert few_clusters_warning(MIN_CLUSTERS) is None and few_clusters_warning(0) == NO_SAMPLES_WARNING


def test_no_samples() -> None:
    iv = proportion_interval(np.zeros(0), np.zeros(0, dtype=int))
    assert math.isnan(iv.lo) and math.isnan(iv.hi) and iv.pair() == [None, None]
    assert iv.n_clusters == 0 and iv.warning == NO_SAMPLES_WARNING
    diff = paired_difference_interval(np.zeros(0), np.zeros(0), np.zeros(0))
    assert diff.pair() == [None, None] and diff.warning == NO_SAMPLES_WARNING


def test_same_input_same_interval_whatever_the_row_order_or_frame_names() -> None:
    """No random numbers: the interval is a function of the frames' totals."""
    rng = np.random.default_rng(5)
    frames = rng.integers(0, 30, 200)
    hits, other = rng.random(200) < 0.6, rng.random(200) < 0.5
    order = rng.permutation(200)
    names = np.array([f"frame-{f:03d}" for f in frames])
    renumbered = frames * 7919 + 10**12  # large integers: renumbered, not used as codes
    first = proportion_interval(hits, frames)
    assert proportion_interval(hits, frames) == first
    for h, f in [(hits[order], frames[order]), (hits, names), (hits, renumbered)]:
        again = proportion_interval(h, f)
        assert (again.lo, again.hi) == pytest.approx((first.lo, first.hi), rel=1e-12)
        assert again[2:] == first[2:]
    diff = paired_difference_interval(hits, other, frames)
    assert paired_difference_interval(hits[order], other[order], names[order])[:2] == pytest.approx(diff[:2])


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="0/1"):
        proportion_interval(np.array([0, 2, 1]), np.arange(3))
    with pytest.raises(ValueError, match="one cluster id per sample"):
        proportion_interval(np.array([0, 1, 1]), np.arange(2))
    with pytest.raises(ValueError, match="same samples"):
        paired_difference_interval(np.array([0, 1]), np.array([0, 1, 1]), np.arange(2))
    with pytest.raises(ValueError, match="confidence"):
        proportion_interval(np.array([0, 1]), np.arange(2), confidence=95)


# --- the paired difference ----------------------------------------------------------------------


def _agresti_min(a_only: int, b_only: int, n: int, deff: float = 1.0) -> tuple[float, float]:
    p12, p21 = (a_only + 0.5) / (n + 2), (b_only + 0.5) / (n + 2)
    half = Z * math.sqrt((p12 + p21 - (p12 - p21) ** 2) / (n + 2) * deff)
    return max(p12 - p21 - half, -1.0), min(p12 - p21 + half, 1.0)


def test_difference_of_independent_samples_is_agresti_min() -> None:
    a = np.r_[np.ones(30), np.zeros(20), np.ones(10), np.zeros(40)].astype(bool)  # 30 + 10 right
    b = np.r_[np.ones(30), np.zeros(20), np.zeros(10), np.ones(40)].astype(bool)  # 30 + 40 right
    iv = paired_difference_interval(a, b, np.arange(100))
    assert (iv.lo, iv.hi) == pytest.approx(_agresti_min(10, 40, 100), rel=1e-12)
    assert iv.lo < a.mean() - b.mean() < iv.hi < 0
    assert iv.method == DIFFERENCE_METHOD and iv.warning is None


def test_difference_without_discordant_samples_has_width() -> None:
    hits = np.array([1, 0, 1, 1, 0, 1, 1, 1, 0, 1, 1, 0])
    frames = np.arange(12) // 3
    iv = paired_difference_interval(hits, hits, frames)
    assert iv.lo == pytest.approx(-iv.hi) and iv.hi > 0.1
    # every difference is 0: rho cannot be estimated, so a frame counts once (deff = 3)
    assert (iv.lo, iv.hi) == pytest.approx(_agresti_min(0, 0, 12, deff=3.0), rel=1e-12)
    assert iv.n_clusters == 4 and iv.warning == FEW_CLUSTERS_WARNING.format(k=4, min=MIN_CLUSTERS)


def test_difference_is_clipped_and_antisymmetric() -> None:
    a, b = np.ones(6), np.zeros(6)
    iv = paired_difference_interval(a, b, np.zeros(6))
    assert -1 <= iv.lo < iv.hi == 1.0
    rng = np.random.default_rng(8)
    frames = rng.integers(0, 25, 90)
    x, y = rng.random(90) < 0.7, rng.random(90) < 0.4
    forward, backward = paired_difference_interval(x, y, frames), paired_difference_interval(y, x, frames)
    assert (forward.lo, forward.hi) == pytest.approx((-backward.hi, -backward.lo), rel=1e-12)


# --- the few-frames warning reaches the report, its JSON, the terminal and compare ---------------


def _robot_like(folder: Path) -> tuple[Path, Path, Path]:
    """37 commands in 6 frames, 26 of them right (the demo's robot split), and a second method."""
    from scorer_data import make_rows, perfect, write_jsonl, write_split

    rows = make_rows(37, frames=6)
    data = write_split(folder / "prepared", rows)
    right = perfect(rows)
    for record in right[26:]:
        record["box"] = [900.0, 600.0, 50.0, 50.0]  # IoU 0
    other = [dict(r, box=r["box"] if i % 2 else [900.0, 600.0, 50.0, 50.0]) for i, r in enumerate(perfect(rows))]
    return data, write_jsonl(folder / "a.jsonl", right), write_jsonl(folder / "b.jsonl", other)


def test_few_frames_warning_reaches_report_json_and_terminal(tmp_path: Path, cli) -> None:
    from evaluators import score_predictions

    data, run, _ = _robot_like(tmp_path)
    warning = FEW_CLUSTERS_WARNING.format(k=6, min=MIN_CLUSTERS)
    report = score_predictions(run, data)
    summary = report.to_dict()
    assert summary["acc@0.5"] == pytest.approx(26 / 37)
    assert warning in report.warnings and warning in summary["warnings"]
    assert any("breakdown bucket(s)" in w and "(6)" in w for w in summary["warnings"])
    lo, hi = summary["ci95"]["acc@0.5"]
    assert lo < 0.6 and hi > 0.8  # about as wide as Wilson on 37 independent commands, not [66.7, 75.7]
    assert summary["bootstrap"]["metrics"]["acc@0.5"]["method"] == PROPORTION_METHOD
    out = tmp_path / "out.json"
    result = cli("score", run, "--data", data, "--json", out)
    assert result.code == 0
    assert "interval from only 6 frame(s)" in " ".join((result.stdout + result.stderr).split())
    assert warning in json.loads(out.read_text())["warnings"]


def test_few_frames_warning_reaches_compare(tmp_path: Path) -> None:
    from evaluators import compare_predictions

    data, a, b = _robot_like(tmp_path)
    summary = compare_predictions({"a": a, "b": b}, data).to_dict()
    assert any(w.endswith(FEW_CLUSTERS_WARNING.format(k=6, min=MIN_CLUSTERS)) for w in summary["warnings"])
    lo, hi = summary["pairs"][0]["ci95"]
    assert lo < summary["pairs"][0]["diff"] < hi


# --- the coverage benchmark is reproducible for a seed -------------------------------------------


def _coverage_module():
    return benchmark_module("ci_coverage")


def test_coverage_simulation_is_deterministic_for_a_seed() -> None:
    cov = _coverage_module()
    runs = [cov.accuracy_cell(np.random.default_rng([seed, 1]), 60, 10, 0.3, 0.5, "uniform") for seed in (4, 4, 5)]
    assert runs[0] == runs[1]
    pairs = [cov.difference_cell(np.random.default_rng([4, 2]), 60, 10, 0.3, 0.5, "talk2car") for _ in range(2)]
    assert pairs[0] == pairs[1] and 0 < pairs[0]["coverage"] <= 1 and pairs[0]["zero_width"] == 0
    assert runs[0]["zero_width"] == 0
