"""Seeded cluster bootstrap for ratio metrics, vectorised.

    lo, hi = cluster_ci(frame_codes, hits, n_clusters, n_boot=1000, seed=0, key="acc@0.5")
    lo, hi = cluster_ci(frame_codes, hits, n_clusters, mask=in_bucket, key="category/car")

A metric is a ratio ``sum(value) / sum(weight)`` over rows (accuracy: value = hit, weight = 1;
a bucket: weight = 1 inside the bucket, 0 outside). Several expressions share a frame, so the
bootstrap resamples the ``K`` frames (clusters) with replacement, ``K`` at a time, and takes the
2.5 and 97.5 percentiles of the resampled ratios (resamples whose weight sums to 0 are dropped).

Only a cluster's totals ``(sum weight, sum value)`` matter, and clusters with equal totals are
interchangeable, so drawing ``K`` clusters uniformly is the same as drawing how many come from
each distinct *profile* of totals: ``Multinomial(K, count_g / K)``. For accuracies the profiles
are few (integer totals), so 1,000 resamples of a million rows cost microseconds and are
exact. For a continuous value (mean IoU) on at most ``INDEX_MAX_CLUSTERS`` clusters the
clusters are resampled directly; above that, cluster IoU sums are rounded to a grid fine enough
to leave at most ``MAX_PROFILES`` (1,024) profiles, and the interval is shifted by the rounding's
effect on the point estimate (the grid is reported).

Every (seed, key) pair has its own random stream (``SeedSequence([seed, crc32(key)])``), so
adding a bucket or a metric never changes the others' intervals.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

MAX_PROFILES = 1024
INDEX_MAX_CLUSTERS = 20_000
_CHUNK = 250


@dataclass
class BootstrapResult:
    """A percentile interval and how it was computed."""

    lo: float
    hi: float
    method: str  # "profiles" (exact), "clusters" (exact), "binned-profiles"
    grid: float | None = None

    def pair(self) -> list[float | None]:
        """``[lo, hi]`` with NaN as None (JSON-ready)."""
        return [_clean(self.lo), _clean(self.hi)]


def _clean(value: float) -> float | None:
    return None if value is None or not np.isfinite(value) else float(value)


def rng_for(seed: int, key: str) -> np.random.Generator:
    """The random stream of one (seed, metric/bucket key)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(key.encode("utf-8"))]))


def cluster_totals(
    codes: np.ndarray, values: np.ndarray, n_clusters: int, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-cluster (number of rows, sum of values), over the rows where ``mask`` is True (all if None)."""
    if mask is not None:
        rows = np.flatnonzero(mask)
        codes, values = codes[rows], values[rows]
    weights = np.bincount(codes, minlength=n_clusters).astype(np.float64)
    sums = np.bincount(codes, weights=values, minlength=n_clusters)
    return weights, sums


def _percentiles(stats: np.ndarray) -> tuple[float, float]:
    finite = stats[np.isfinite(stats)]
    if finite.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.percentile(finite, [2.5, 97.5])
    return float(lo), float(hi)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _profiles(weights: np.ndarray, sums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct (weight, sum) pairs and how many clusters have each."""
    pairs = np.stack([weights, sums], axis=1)
    unique, counts = np.unique(pairs, axis=0, return_counts=True)
    return unique[:, 0], unique[:, 1], counts


def _integer_profiles(weights: np.ndarray, sums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct integer (weight, sum) pairs and their cluster counts; empty clusters are one profile."""
    occupied = np.flatnonzero(weights)
    empty = len(weights) - len(occupied)
    w = weights[occupied].astype(np.int64)
    s = sums[occupied].astype(np.int64)
    if len(occupied):
        s_min = int(s.min())
        span = int(s.max()) - s_min + 1
        key = w * span + (s - s_min)
        if int(key.max()) < 4 * len(key) + 1_000_000:
            counts = np.bincount(key)
            present = np.flatnonzero(counts)
            counts = counts[present]
        else:
            present, counts = np.unique(key, return_counts=True)
        pw = (present // span).astype(np.float64)
        ps = (present % span + s_min).astype(np.float64)
    else:
        pw = ps = counts = np.zeros(0)
    if empty:
        pw, ps = np.append(pw, 0.0), np.append(ps, 0.0)
        counts = np.append(counts, empty)
    return pw, ps, counts.astype(np.int64)


def _multinomial_stats(
    pw: np.ndarray, ps: np.ndarray, counts: np.ndarray, n_boot: int, rng: np.random.Generator
) -> np.ndarray:
    k = int(counts.sum())
    draws = rng.multinomial(k, counts / k, size=n_boot).astype(np.float64)
    return _ratio(draws @ ps, draws @ pw)


def bootstrap_totals(
    weights: np.ndarray, sums: np.ndarray, n_boot: int, rng: np.random.Generator, integer: bool
) -> BootstrapResult:
    """Percentile interval of ``sum(sums) / sum(weights)`` under cluster resampling."""
    k = len(weights)
    if k == 0 or n_boot <= 0:
        return BootstrapResult(float("nan"), float("nan"), "none")
    if integer:
        pw, ps, counts = _integer_profiles(weights, sums)
        return BootstrapResult(*_percentiles(_multinomial_stats(pw, ps, counts, n_boot, rng)), "profiles")
    if k <= INDEX_MAX_CLUSTERS:
        pw, ps, counts = _profiles(weights, sums)
        if len(counts) <= 256:
            return BootstrapResult(*_percentiles(_multinomial_stats(pw, ps, counts, n_boot, rng)), "profiles")
        stats = np.empty(n_boot)
        for start in range(0, n_boot, _CHUNK):
            stop = min(n_boot, start + _CHUNK)
            index = rng.integers(0, k, size=(stop - start, k))
            stats[start:stop] = _ratio(sums[index].sum(axis=1), weights[index].sum(axis=1))
        return BootstrapResult(*_percentiles(stats), "clusters")
    # many clusters with continuous totals: round the sums to a grid leaving <= MAX_PROFILES profiles
    sizes = np.unique(weights)
    span = float(np.sum(sizes[sizes > 0])) if np.any(sizes > 0) else 1.0
    grid = max(span / max(MAX_PROFILES - len(sizes), 1), 1e-12)
    steps = np.round(sums / grid)
    pw, ps, counts = _integer_profiles(weights, steps)
    stats = _multinomial_stats(pw, ps * grid, counts, n_boot, rng)
    total_w = weights.sum()
    shift = (sums.sum() - (steps * grid).sum()) / total_w if total_w > 0 else 0.0
    lo, hi = _percentiles(stats)
    return BootstrapResult(lo + shift, hi + shift, "binned-profiles", grid)


def cluster_ci(
    codes: np.ndarray,
    values: np.ndarray,
    n_clusters: int,
    n_boot: int = 1000,
    seed: int = 0,
    key: str = "",
    mask: np.ndarray | None = None,
    integer: bool | None = None,
) -> BootstrapResult:
    """95 % cluster-bootstrap interval of ``mean(values[mask])`` (see the module docstring)."""
    values = np.asarray(values, dtype=np.float64)
    if integer is None:
        integer = bool(np.all(values == np.round(values)))
    weights, sums = cluster_totals(codes, values, n_clusters, mask)
    return bootstrap_totals(weights, sums, n_boot, rng_for(seed, key), integer)
