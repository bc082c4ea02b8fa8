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
    return _parts_profiles(weights[occupied], sums[occupied], np.zeros(0, dtype=np.int64), len(weights))


def _distinct(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)``, by a bincount when they are small non-negative integers (row counts)."""
    as_int = values.astype(np.int64)
    if len(values) and as_int.min() >= 0 and as_int.max() < 4 * len(values) + 1_000_000:
        if np.array_equal(as_int, values):
            return np.flatnonzero(np.bincount(as_int)).astype(values.dtype)
    return np.unique(values)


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
    sizes = _distinct(weights)
    span = float(np.sum(sizes[sizes > 0])) if np.any(sizes > 0) else 1.0
    grid = max(span / max(MAX_PROFILES - len(sizes), 1), 1e-12)
    steps = np.round(sums / grid)
    pw, ps, counts = _integer_profiles(weights, steps)
    stats = _multinomial_stats(pw, ps * grid, counts, n_boot, rng)
    total_w = weights.sum()
    shift = (sums.sum() - (steps * grid).sum()) / total_w if total_w > 0 else 0.0
    lo, hi = _percentiles(stats)
    return BootstrapResult(lo + shift, hi + shift, "binned-profiles", grid)


@dataclass
class Clusters:
    """The cluster structure of the rows, computed once for the intervals of many buckets.

    Most clusters (Talk2Car frames) hold one row. Those rows need no grouping: their cluster's
    totals are (1, value), so a histogram of their values is all the bootstrap needs. The rows
    of clusters with two or more rows are kept apart, with the clusters renumbered
    ``0..n_multi-1``, so that per-bucket cluster totals are a bincount over
    ``n_labels * n_multi`` cells instead of ``n_labels * n_clusters``.
    """

    n_clusters: int
    single: np.ndarray  # bool per row: the only row of its cluster
    multi_rows: np.ndarray  # rows of clusters with 2+ rows
    multi_codes: np.ndarray  # their clusters, renumbered 0..n_multi-1
    multi_sizes: np.ndarray  # rows per multi-row cluster
    n_multi: int

    @classmethod
    def of(cls, codes: np.ndarray, n_clusters: int) -> Clusters:
        """The structure of cluster ``codes`` (0..n_clusters-1, one per row)."""
        codes = np.asarray(codes)
        sizes = np.bincount(codes, minlength=n_clusters)
        single = sizes[codes] == 1
        multi_rows = np.flatnonzero(~single)
        is_multi = sizes > 1
        renumber = np.cumsum(is_multi) - 1
        multi_sizes = sizes[is_multi]
        return cls(n_clusters, single, multi_rows, renumber[codes[multi_rows]], multi_sizes, len(multi_sizes))

    def split(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``values`` (one per row) of the one-row clusters and of the multi-row clusters' rows."""
        return values[self.single], values[self.multi_rows]

    def bucket_cis(
        self,
        codes: np.ndarray,
        n_labels: int,
        hits: tuple[np.ndarray, np.ndarray],
        n_boot: int,
        groups: dict[str, tuple[list[int], np.random.Generator]],
    ) -> dict[str, tuple[int, int, BootstrapResult]]:
        """(rows, hits, interval of the accuracy) of each group of buckets.

        ``codes`` give each row's bucket (0..n_labels-1); a group is the rows of any of its
        buckets (a multi-label tag is the group of the tag sets carrying it). ``hits``: the
        0/1 hits split by :meth:`split`. Each interval equals, bit for bit,
        :func:`bootstrap_totals` (integer) on that group's per-cluster totals.
        """
        hit_single, hit_multi = hits
        code_single, code_multi = self.split(codes)
        singles = np.bincount(code_single.astype(np.int64) * 2 + hit_single, minlength=2 * n_labels)
        singles = singles.reshape(n_labels, 2)
        cells = code_multi.astype(np.int64) * self.n_multi + self.multi_codes
        size = n_labels * self.n_multi
        rows = np.bincount(cells, minlength=size).reshape(n_labels, self.n_multi)
        sums = np.bincount(cells, weights=hit_multi, minlength=size).reshape(n_labels, self.n_multi)
        out: dict[str, tuple[int, int, BootstrapResult]] = {}
        for key, (labels, rng) in groups.items():
            if len(labels) == 1:
                group_rows, group_sums, group_singles = rows[labels[0]], sums[labels[0]], singles[labels[0]]
            else:
                group_rows, group_sums = rows[labels].sum(axis=0), sums[labels].sum(axis=0)
                group_singles = singles[labels].sum(axis=0)
            occupied = np.flatnonzero(group_rows)
            w, s = group_rows[occupied], group_sums[occupied]
            n = int(w.sum()) + int(group_singles.sum())
            n_hit = int(round(s.sum())) + int(group_singles[1])
            out[key] = (n, n_hit, _parts_ci(w, s, group_singles, self, n_boot, rng))
        return out

    def subset_ci(
        self,
        in_single: np.ndarray,
        in_multi: np.ndarray,
        hits: tuple[np.ndarray, np.ndarray],
        n_boot: int,
        rng: np.random.Generator,
    ) -> tuple[int, int, BootstrapResult]:
        """(rows, hits, interval of the accuracy) of a subset of rows; the subset's masks and the
        hits split by :meth:`split`."""
        hit_single, hit_multi = hits
        n_single = int(np.count_nonzero(in_single))
        single_hits = int(np.count_nonzero(in_single & hit_single))
        rows = np.bincount(self.multi_codes, weights=in_multi, minlength=self.n_multi)
        sums = np.bincount(self.multi_codes, weights=in_multi & hit_multi, minlength=self.n_multi)
        occupied = np.flatnonzero(rows)
        w, s = rows[occupied], sums[occupied]
        singles = np.array([n_single - single_hits, single_hits])
        ci = _parts_ci(w, s, singles, self, n_boot, rng)
        return n_single + int(round(w.sum())), single_hits + int(round(s.sum())), ci

    def all_ci(self, values: np.ndarray, n_boot: int, rng: np.random.Generator) -> BootstrapResult:
        """Interval of the mean of non-negative integer ``values`` (one per row) over all rows."""
        value_single, value_multi = self.split(values)
        singles = np.bincount(value_single)
        sums = np.bincount(self.multi_codes, weights=value_multi, minlength=self.n_multi)
        return _parts_ci(self.multi_sizes, sums, singles, self, n_boot, rng)


def _parts_ci(
    rows: np.ndarray,
    sums: np.ndarray,
    single_hist: np.ndarray,
    clusters: Clusters,
    n_boot: int,
    rng: np.random.Generator,
) -> BootstrapResult:
    """The integer-profile interval from multi-row cluster totals and the histogram of one-row values."""
    if clusters.n_clusters == 0 or n_boot <= 0:
        return BootstrapResult(float("nan"), float("nan"), "none")
    pw, ps, counts = _parts_profiles(rows, sums, single_hist, clusters.n_clusters)
    return BootstrapResult(*_percentiles(_multinomial_stats(pw, ps, counts, n_boot, rng)), "profiles")


def _parts_profiles(
    rows: np.ndarray, sums: np.ndarray, single_hist: np.ndarray, n_clusters: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_integer_profiles` of clusters given as multi-row totals (``rows``, ``sums``) plus
    ``single_hist[v]`` one-row clusters of value ``v``: the same profiles, in the same order."""
    w = rows.astype(np.int64)
    s = sums.astype(np.int64)
    single_values = np.flatnonzero(single_hist)
    single_counts = np.asarray(single_hist)[single_values]
    occupied = len(w) + int(single_counts.sum())
    if occupied == 0:
        return np.zeros(1), np.zeros(1), np.array([n_clusters], dtype=np.int64)
    ends = [int(single_values[0]), int(single_values[-1])] if len(single_values) else []
    if len(s):
        ends += [int(s.min()), int(s.max())]
    s_min, s_max = min(ends), max(ends)
    span = s_max - s_min + 1
    keys = np.concatenate([w * span + (s - s_min), span + single_values - s_min]).astype(np.int64)
    weights = np.concatenate([np.ones(len(w)), single_counts])
    if int(keys.max()) < 4 * occupied + 1_000_000:
        histogram = np.bincount(keys, weights=weights)
        present = np.flatnonzero(histogram)
        counts = histogram[present]
    else:
        present, inverse = np.unique(keys, return_inverse=True)
        counts = np.bincount(inverse, weights=weights)
    pw = (present // span).astype(np.float64)
    ps = (present % span + s_min).astype(np.float64)
    counts = np.rint(counts).astype(np.int64)
    empty = n_clusters - occupied
    if empty:
        pw, ps = np.append(pw, 0.0), np.append(ps, 0.0)
        counts = np.append(counts, empty)
    return pw, ps, counts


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
