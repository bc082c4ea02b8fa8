"""Seeded frame-cluster bootstrap for ratio metrics.

    result = cluster_ci(frame_codes, hits, n_frames, n_boot=1000, seed=0, key="acc@0.5")
    result = cluster_ci(frame_codes, hits, n_frames, mask=in_bucket, key="category/car")
    result.pair()                                   # [lo, hi], None where unknown

A metric is a ratio ``sum(value) / sum(weight)`` over rows (accuracy: value = hit, weight = 1;
a bucket: weight = 1 inside the bucket, 0 outside). Several expressions share a frame, so the
bootstrap resamples the ``K`` frames (clusters) with replacement, ``K`` at a time, and takes the
2.5 and 97.5 percentiles of the resampled ratios (resamples whose weight sums to 0 are dropped).

Only a cluster's totals ``(sum weight, sum value)`` matter, and clusters with equal totals are
interchangeable, so drawing ``K`` clusters uniformly is drawing how many come from each distinct
*profile* of totals: ``Multinomial(K, count_g / K)``. With integer totals (accuracies) the
profiles are few, so the draws are exact and cheap at any size. For a continuous value (mean
IoU) on at most ``INDEX_MAX_CLUSTERS`` clusters the clusters are resampled directly (or by
profile when there are at most ``MAX_PROFILES``); above that, cluster sums are rounded to a grid
leaving at most ``MAX_PROFILES`` profiles and the interval is shifted by the rounding's effect on
the point estimate (the grid is reported). The rounding moves each frame's sum by at most half a
grid step, far below the interval's own Monte Carlo error.

Every (seed, key) pair has its own random stream (``SeedSequence([seed, crc32(key)])``), so
adding a bucket or a metric never changes the others' intervals.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

MAX_PROFILES = 256
INDEX_MAX_CLUSTERS = 20_000
_CHUNK = 250  # clusters resampled directly: resamples drawn at a time


@dataclass
class BootstrapResult:
    """A percentile interval and how it was computed."""

    lo: float
    hi: float
    method: str  # "profiles" (exact), "clusters" (exact), "binned-profiles", "none"
    grid: float | None = None

    def pair(self) -> list[float | None]:
        """``[lo, hi]`` with NaN as None (JSON-ready)."""
        return [float(v) if v is not None and np.isfinite(v) else None for v in (self.lo, self.hi)]


def rng_for(seed: int, key: str) -> np.random.Generator:
    """The random stream of one (seed, metric/bucket key)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(key.encode("utf-8"))]))


def cluster_totals(
    codes: np.ndarray, values: np.ndarray, n_clusters: int, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-cluster (number of rows, sum of values), over the rows where ``mask`` is True (all if None)."""
    if mask is not None:
        codes, values = codes[mask], values[mask]
    weights = np.bincount(codes, minlength=n_clusters).astype(np.float64)
    return weights, np.bincount(codes, weights=values, minlength=n_clusters)


def _percentiles(stats: np.ndarray) -> tuple[float, float]:
    finite = stats[np.isfinite(stats)]
    if finite.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.percentile(finite, [2.5, 97.5])
    return float(lo), float(hi)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _integer_profiles(weights: np.ndarray, sums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct integer (weight, sum) pairs of the occupied clusters, by weight then sum, and how
    many clusters have each; the empty clusters are one last profile (0, 0)."""
    occupied = np.flatnonzero(weights > 0)  # (a boolean array: several times faster than the weights)
    empty = len(weights) - len(occupied)
    if len(occupied) == 0:
        return np.zeros(1), np.zeros(1), np.array([empty], dtype=np.int64)
    w, s = weights[occupied].astype(np.int64), sums[occupied].astype(np.int64)
    s_min = int(s.min())
    span = int(s.max()) - s_min + 1
    keys = w * span + (s - s_min)  # sorting the keys sorts by (weight, sum)
    present, counts = np.unique(keys, return_counts=True)
    pw, ps = (present // span).astype(np.float64), (present % span + s_min).astype(np.float64)
    if empty:
        pw, ps, counts = np.append(pw, 0.0), np.append(ps, 0.0), np.append(counts, empty)
    return pw, ps, counts.astype(np.int64)


def _dot(draws: np.ndarray, totals: np.ndarray) -> np.ndarray:
    """``draws @ totals`` as float64, in integers when the totals are whole numbers (exact)."""
    as_int = totals.astype(np.int64)
    if np.array_equal(as_int, totals):
        return (draws @ as_int).astype(np.float64)
    return np.einsum("ij,j->i", draws.astype(np.float64), totals)


def _multinomial_stats(
    pw: np.ndarray, ps: np.ndarray, counts: np.ndarray, n_boot: int, rng: np.random.Generator, scale: float = 1.0
) -> np.ndarray:
    """Resampled ratios ``(draws @ ps) * scale / (draws @ pw)`` for multinomial profile draws."""
    k = int(counts.sum())
    draws = rng.multinomial(k, counts / k, size=n_boot)
    num = _dot(draws, ps)
    return _ratio(num * scale if scale != 1.0 else num, _dot(draws, pw))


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
        pairs, counts = np.unique(np.stack([weights, sums], axis=1), axis=0, return_counts=True)
        if len(counts) <= MAX_PROFILES:
            stats = _multinomial_stats(pairs[:, 0], pairs[:, 1], counts, n_boot, rng)
            return BootstrapResult(*_percentiles(stats), "profiles")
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
    lo, hi = _percentiles(_multinomial_stats(pw, ps, counts, n_boot, rng, scale=grid))
    total_w = weights.sum()
    shift = (sums.sum() - (steps * grid).sum()) / total_w if total_w > 0 else 0.0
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
