"""Confidence intervals on clustered samples, the paired tests of ``compare``, and every stored method's name.

    iv = proportion_interval(hits, frames)              # hits: 0/1 per sample; frames: its cluster id
    iv.lo, iv.hi, iv.method, iv.n_clusters, iv.warning  # warning: None, or why the interval is rough
    iv.pair()                                           # [lo, hi] for JSON (None where undefined)
    iv = paired_difference_interval(hits_a, hits_b, frames)  # Acc(A) - Acc(B), same samples, same fields
    mcnemar_exact(b=12, c=3)                            # two-sided exact McNemar p-value, discordant counts
    holm([0.01, 0.04, 0.03])                            # Holm step-down adjusted p-values, same order
    design_effect(hits, frames)                         # the variance inflation both intervals use

Pure functions over numpy arrays: no state, no threads, no random numbers (the same input always
gives the same interval, whatever the order of its rows). ``frames`` holds one cluster id per
sample (integers or strings); expressions about the same frame are not independent, so the
intervals are widened by the design effect of the frames (why this method, and its simulated
coverage: docs/scoring.md, "Confidence intervals"; ``benchmarks/ci_coverage.py``):

- **the design effect** ``deff = 1 + (m_w - 1) * rho``: ``m_w = sum(m_k^2) / n`` is the
  size-weighted mean frame size (``m_k`` rows in frame ``k``, ``n`` rows) and ``rho`` the
  one-way ANOVA estimate of the intra-frame correlation (Ridout, Demetrio and Firth 1999),
  clipped to [0, 1]. Where the data cannot estimate it (every value equal, or a single frame)
  ``rho`` is 1: every frame counts as one observation. Frames of one row never raise it.
- **a proportion** (``proportion_interval``): the Wilson score interval with the effective
  sample size ``n / deff``. It has non-zero width for every ``x / n``, ``0 / n`` and ``n / n``
  included: ``0 / n`` gives ``[0, z^2 / (n_eff + z^2)]`` and ``n / n`` the mirror image.
- **a paired difference** (``paired_difference_interval``): the Agresti-Min adjusted Wald
  interval (0.5 added to each cell of the 2x2 table of the two methods' hits), its variance
  times the design effect of the per-sample differences ``hit_a - hit_b``; clipped to [-1, 1]
  and never of zero width.

Both warn when the samples come from fewer than ``MIN_CLUSTERS`` frames: the correlation is then
estimated from a handful of frames and the interval is rough (in simulation it still covered at
least 90 % of the time, but not reliably 95 %).

**Names.** Every interval and test method the scorer stores (these, the bootstrap's of
:mod:`evaluators.bootstrap`, the paired test) has its human name here, and every caption,
tooltip, legend and note that says how an interval was computed reads the method stored with the
result and names it through :func:`interval_name`, so a result scored another way is described
as it was scored. A method not listed is shown by its stored name; a result that stores none is
described as such (:data:`UNRECORDED`), never guessed:

    interval_name("cluster-wilson")            # "frame-adjusted Wilson"
    stored_interval_method(result)             # "cluster-wilson": result["bootstrap"]["metrics"]["acc@0.5"]["method"]
    stored_test_method(comparison)             # "exact-mcnemar-holm": comparison["intervals"]["test"]
    interval_phrase(["cluster-wilson"])        # "95 % confidence interval (frame-adjusted Wilson)"
    names_of(["cluster-wilson", "profiles"])   # "frame-adjusted Wilson or frame bootstrap"
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from statistics import NormalDist
from typing import Any, NamedTuple

import numpy as np

MIN_CLUSTERS = 10  # fewer frames than this: the interval carries FEW_CLUSTERS_WARNING
FEW_CLUSTERS_WARNING = (
    "interval from only {k} frame(s) (fewer than {min}): the frames' correlation is estimated from too few "
    "of them, so treat it as rough"
)
NO_SAMPLES_WARNING = "no samples: no interval"
PROPORTION_METHOD = "cluster-wilson"
DIFFERENCE_METHOD = "cluster-agresti-min"
_EXACT_MCNEMAR_MAX = 20_000  # discordant pairs up to which McNemar's tail is summed in exact integers


class Interval(NamedTuple):
    """A confidence interval and how it was made."""

    lo: float
    hi: float
    method: str
    n_clusters: int  # distinct frames among the samples
    warning: str | None  # FEW_CLUSTERS_WARNING filled in, NO_SAMPLES_WARNING, or None

    def pair(self) -> list[float | None]:
        """``[lo, hi]``, None where undefined (JSON-ready)."""
        return [float(v) if math.isfinite(v) else None for v in (self.lo, self.hi)]


def few_clusters_warning(n_clusters: int) -> str | None:
    """The warning an interval from ``n_clusters`` frames carries, or None when they are enough."""
    if n_clusters == 0:
        return NO_SAMPLES_WARNING
    if n_clusters < MIN_CLUSTERS:
        return FEW_CLUSTERS_WARNING.format(k=n_clusters, min=MIN_CLUSTERS)
    return None


def _cluster_codes(clusters: np.ndarray, n: int) -> np.ndarray:
    """Cluster ids as codes ``0..``: small non-negative integers as they are, anything else renumbered."""
    clusters = np.asarray(clusters)
    if clusters.ndim != 1 or len(clusters) != n:
        raise ValueError(f"need one cluster id per sample: {n} samples, cluster ids of shape {clusters.shape}")
    if n and clusters.dtype.kind in "iu" and clusters.min() >= 0 and clusters.max() < 2 * n + 1_000_000:
        return clusters.astype(np.intp, copy=False)
    return np.unique(clusters, return_inverse=True)[1].reshape(-1)


def _binary(hits: np.ndarray, name: str = "hits") -> np.ndarray:
    """``hits`` as float64 0/1, after checking that they are 0/1."""
    hits = np.asarray(hits)
    if hits.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {hits.shape}")
    values = hits.astype(np.float64)
    if hits.dtype != bool and not np.all((values == 0) | (values == 1)):
        raise ValueError(f"{name} must be 0/1 (or booleans)")
    return values


def _frame_totals(
    values: np.ndarray, clusters: np.ndarray, binary: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per occupied frame: rows ``m``, sum of values ``s`` and sum of squared values ``q``
    (``binary``: the values are 0/1, so ``q`` is ``s``)."""
    codes = _cluster_codes(clusters, len(values))
    rows = np.bincount(codes)
    occupied = np.flatnonzero(rows > 0)  # (a boolean array: several times faster than the counts)
    s = np.bincount(codes, weights=values).take(occupied)
    q = s if binary else np.bincount(codes, weights=values * values).take(occupied)
    return rows.take(occupied).astype(np.float64), s, q


def _design_effect(m: np.ndarray, s: np.ndarray, q: np.ndarray) -> float:
    """``1 + (m_w - 1) * rho`` from frame totals (see the module docstring)."""
    n, k = float(m.sum()), len(m)
    m_w = float((m * m).sum()) / n
    if m_w == 1.0:  # every frame has one row: nothing to correlate
        return 1.0
    rho = 1.0
    if k >= 2:
        mean = float(s.sum()) / n
        msb = float((m * (s / m - mean) ** 2).sum()) / (k - 1)
        msw = max(float((q - s * s / m).sum()), 0.0) / (n - k)
        m0 = (n - m_w) / (k - 1)
        denominator = msb + (m0 - 1.0) * msw
        if denominator > 0:
            rho = min(max((msb - msw) / denominator, 0.0), 1.0)
    return 1.0 + (m_w - 1.0) * rho


def design_effect(values: np.ndarray, clusters: np.ndarray) -> float:
    """The design effect of per-sample ``values`` in frames ``clusters`` (NaN without samples)."""
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 0:
        return float("nan")
    return _design_effect(*_frame_totals(values, clusters))


def _z(confidence: float) -> float:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be between 0 and 1, got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2)


def wilson(p: float, n: float, z: float) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``p`` observed on ``n`` trials (``n`` may be fractional)."""
    z2n = z * z / n
    centre = (p + z2n / 2) / (1 + z2n)
    half = z * math.sqrt(p * (1 - p) / n + z2n / (4 * n)) / (1 + z2n)
    lo = 0.0 if p == 0 else max(centre - half, 0.0)  # 0 / n: the lower end is 0, not a rounding of it
    hi = 1.0 if p == 1 else min(centre + half, 1.0)
    return lo, hi


def proportion_interval(hits: np.ndarray, clusters: np.ndarray, confidence: float = 0.95) -> Interval:
    """Interval of the accuracy ``mean(hits)`` of samples clustered in frames ``clusters``."""
    z = _z(confidence)
    values = _binary(hits)
    if len(values) == 0:
        return Interval(math.nan, math.nan, PROPORTION_METHOD, 0, NO_SAMPLES_WARNING)
    m, s, q = _frame_totals(values, clusters, binary=True)
    n = float(m.sum())
    n_eff = n / _design_effect(m, s, q)
    lo, hi = wilson(float(s.sum()) / n, n_eff, z)
    return Interval(lo, hi, PROPORTION_METHOD, len(m), few_clusters_warning(len(m)))


def paired_difference_interval(
    hits_a: np.ndarray, hits_b: np.ndarray, clusters: np.ndarray, confidence: float = 0.95
) -> Interval:
    """Interval of ``mean(hits_a) - mean(hits_b)``, two methods' hits on the same samples."""
    z = _z(confidence)
    a, b = _binary(hits_a, "hits_a"), _binary(hits_b, "hits_b")
    if len(a) != len(b):
        raise ValueError(f"hits_a and hits_b must cover the same samples: {len(a)} against {len(b)}")
    if len(a) == 0:
        return Interval(math.nan, math.nan, DIFFERENCE_METHOD, 0, NO_SAMPLES_WARNING)
    m, s, q = _frame_totals(a - b, clusters)
    n = float(m.sum())
    a_only, b_only = float(np.sum(a > b)), float(np.sum(b > a))
    total = n + 2.0  # Agresti-Min: 0.5 added to each of the four cells
    p_ab, p_ba = (a_only + 0.5) / total, (b_only + 0.5) / total
    centre = p_ab - p_ba
    half = z * math.sqrt((p_ab + p_ba - centre * centre) / total * _design_effect(m, s, q))
    lo, hi = max(centre - half, -1.0), min(centre + half, 1.0)
    return Interval(lo, hi, DIFFERENCE_METHOD, len(m), few_clusters_warning(len(m)))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for discordant counts ``b`` and ``c``:
    ``min(1, 2 P[X <= min(b, c)])``, ``X ~ Binomial(b + c, 1/2)``; 1.0 when ``b + c == 0``."""
    if int(b) != b or int(c) != c or b < 0 or c < 0:
        raise ValueError(f"discordant counts must be non-negative integers, got {b} and {c}")
    n, k = int(b) + int(c), int(min(b, c))
    if n == 0:
        return 1.0
    if n <= _EXACT_MCNEMAR_MAX:
        term = tail = 1  # C(n, 0); C(n, i) = C(n, i - 1) * (n - i + 1) / i, exact in integers
        for i in range(1, k + 1):
            term = term * (n - i + 1) // i
            tail += term
        return min(1.0, 2 * tail / 2**n)
    steps = np.arange(k, dtype=np.float64)  # large n: the pmf's logarithms by the same recurrence
    log_pmf = -n * math.log(2.0) + np.concatenate([[0.0], np.cumsum(np.log(n - steps) - np.log(steps + 1))])
    top = float(log_pmf.max())
    return min(1.0, 2 * math.exp(top + math.log(float(np.exp(log_pmf - top).sum()))))


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the input order."""
    p = [float(v) for v in p_values]
    if any(not 0 <= v <= 1 for v in p):  # also NaN
        raise ValueError(f"p-values must lie in [0, 1], got {p}")
    m = len(p)
    adjusted = [0.0] * m
    running = 0.0
    for rank, index in enumerate(sorted(range(m), key=lambda i: p[i])):
        running = max(running, min(1.0, (m - rank) * p[index]))
        adjusted[index] = running
    return adjusted


# Stored method name -> what a reader calls it. The bootstrap's names are evaluators.bootstrap's
# BootstrapResult.method values (the bootstrap's exact or binned resampling of frames).
INTERVAL_NAMES = {
    PROPORTION_METHOD: "frame-adjusted Wilson",
    DIFFERENCE_METHOD: "frame-adjusted Agresti\u2013Min",
    "profiles": "frame bootstrap",
    "clusters": "frame bootstrap",
    "binned-profiles": "frame bootstrap (binned)",
    "none": "no interval (no bootstrap resamples)",
}
TEST_METHOD = "exact-mcnemar-holm"  # the paired test of evaluators.compare, as stored in a comparison
TEST_NAMES = {TEST_METHOD: "exact McNemar test on the same samples, Holm-corrected"}
UNRECORDED = "method not recorded"


def interval_name(method: object) -> str:
    """The human name of a stored interval (or test) method; an unknown one as stored, a missing one as such."""
    if not isinstance(method, str) or not method:
        return UNRECORDED
    return INTERVAL_NAMES.get(method) or TEST_NAMES.get(method) or method


def names_of(methods: Iterable[object]) -> str:
    """The distinct human names of ``methods`` in their first order, joined with "or"."""
    return " or ".join(dict.fromkeys(interval_name(m) for m in methods)) or UNRECORDED


def stored_interval_method(result: Mapping[str, Any], metric: str = "acc@0.5") -> str | None:
    """The interval method a scorer result stores for ``metric`` (``bootstrap.metrics.METRIC.method``), or None."""
    metrics = (result.get("bootstrap") or {}).get("metrics") or {}
    method = (metrics.get(metric) or {}).get("method") if isinstance(metrics, Mapping) else None
    return method if isinstance(method, str) and method else None


def stored_test_method(comparison: Mapping[str, Any] | None) -> str | None:
    """The paired test a stored comparison (``compare_predictions(...).to_dict()``, or a board's comparison file
    holding it under ``comparison``) names in ``intervals.test``, or None."""
    if not comparison:
        return None
    summary = comparison.get("comparison", comparison)
    method = ((summary.get("intervals") if isinstance(summary, Mapping) else None) or {}).get("test")
    return method if isinstance(method, str) and method else None


def interval_phrase(methods: Iterable[object]) -> str:
    """``95 % confidence interval (frame-adjusted Wilson)`` for the stored interval methods of a set of values."""
    return f"95 % confidence interval ({names_of(methods)})"


def paired_test_phrase(methods: Iterable[object]) -> str:
    """``exact McNemar test on the same samples, Holm-corrected`` for stored test methods (or says none is stored)."""
    names = names_of(methods)
    return "paired test (method not recorded)" if names == UNRECORDED else names
