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
to leave at most ``MAX_PROFILES`` (256) profiles, and the interval is shifted by the rounding's
effect on the point estimate (the grid is reported). The rounding moves each frame's sum by at
most half a grid step (0.02 for frames of 1-4 rows), far below the interval's own Monte Carlo
error: both ends match direct frame resampling as closely as two resampling runs match each
other (``tests/test_scorer.py``); 1,024 profiles cost four times the draws for no visible change.

Every (seed, key) pair has its own random stream (``SeedSequence([seed, crc32(key)])``), so
adding a bucket or a metric never changes the others' intervals.

The scorer builds the profiles from :class:`Clusters` (one-row frames as a histogram, multi-row
frames in a small dense table), whose layouts are computed once before any hit is known; the
intervals are those of :func:`bootstrap_totals` on the per-cluster totals, bit for bit.

    clusters = Clusters.of(frame_codes, n_frames)
    layout = clusters.codes_layout(bucket_codes, n_labels)          # data only
    cis = clusters.codes_cis(layout, clusters.split(hits), 1000, {b: rng_for(0, key_b)})
"""

from __future__ import annotations

import zlib
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_PROFILES = 256
INDEX_MAX_CLUSTERS = 20_000
_CHUNK = 250
_DRAW_BLOCK = 4096  # resamples drawn at a time: (block x profiles) int64, at most 32 MB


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


WRITTEN_COUNTS_MIN = 1 << 15  # minlength from which bincount() writes its zeros before adding


def bincount(codes: np.ndarray, weights: np.ndarray | None = None, minlength: int = 0) -> np.ndarray:
    """``np.bincount(codes, weights, minlength)``, the same values in the same order, without the
    copy-on-write faults of a large output.

    ``np.bincount`` adds into fresh memory from ``calloc``: its first read of each page maps the
    kernel's shared zero page and its first write then copies it, a fault that also flushes the
    TLB of every core running the process (~20 µs on a 2-core VM, against ~1 µs for a page that
    is written first). With a ``minlength`` of ``WRITTEN_COUNTS_MIN`` bins or more (the scorer's
    per-frame and per-cell sums; its other counts have a few hundred bins at most) the zeros are
    written, then ``np.add.at`` adds in the same row order (as fast as bincount since numpy 1.25).
    """
    if minlength < WRITTEN_COUNTS_MIN:
        return np.bincount(codes, weights=weights, minlength=minlength)
    codes = np.asarray(codes)
    if codes.dtype.kind not in "iu":
        raise TypeError(f"bincount needs integer codes, got {codes.dtype}")
    if len(codes) and int(codes.min()) < 0:
        raise ValueError("bincount needs non-negative codes")
    size = max(minlength, int(codes.max()) + 1 if len(codes) else 0)
    out = np.empty(size, dtype=np.intp if weights is None else np.float64)
    out.fill(0)
    np.add.at(out, codes, 1 if weights is None else np.asarray(weights, dtype=np.float64))
    return out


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
    weights = bincount(codes, minlength=n_clusters).astype(np.float64)
    sums = bincount(codes, weights=values, minlength=n_clusters)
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
            return np.flatnonzero(bincount(as_int)).astype(values.dtype)
    return np.unique(values)


def _multinomial_stats(
    pw: np.ndarray, ps: np.ndarray, counts: np.ndarray, n_boot: int, rng: np.random.Generator, scale: float = 1.0
) -> np.ndarray:
    """Resampled ratios ``(draws @ ps) * scale / (draws @ pw)`` for multinomial profile draws.

    Integer totals (row counts, hits, grid steps) are multiplied as integers, which is exact and
    does not go through BLAS: a BLAS matrix-vector product wakes its spinning worker threads for
    each of the scorer's ~40 intervals (about 0.1 s of system time at a million rows, for nothing).
    """
    k = int(counts.sum())
    p = counts / k
    num, den = np.empty(n_boot), np.empty(n_boot)
    for start in range(0, n_boot, _DRAW_BLOCK):  # the same draws as one call, in bounded memory
        stop = min(n_boot, start + _DRAW_BLOCK)
        draws = rng.multinomial(k, p, size=stop - start)
        den[start:stop] = _integer_dot(draws, pw)
        num[start:stop] = _integer_dot(draws, ps)
    return _ratio(num * scale if scale != 1.0 else num, den)


def _integer_dot(draws: np.ndarray, totals: np.ndarray) -> np.ndarray:
    """``draws @ totals`` as float64: integer arithmetic when ``totals`` are whole numbers (exact,
    so equal to the floating product while the sums stay below 2**53), ``einsum`` (no BLAS) otherwise."""
    if totals.size and np.all(np.abs(totals) < 2**31):
        as_int = totals.astype(np.int64)
        if np.array_equal(as_int, totals):
            return (draws @ as_int).astype(np.float64)
    return np.einsum("ij,j->i", draws.astype(np.float64), totals)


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
    stats = _multinomial_stats(pw, ps, counts, n_boot, rng, scale=grid)
    total_w = weights.sum()
    shift = (sums.sum() - (steps * grid).sum()) / total_w if total_w > 0 else 0.0
    lo, hi = _percentiles(stats)
    return BootstrapResult(lo + shift, hi + shift, "binned-profiles", grid)


@dataclass
class GroupLayout:
    """A group of rows (a :class:`MaskLayout`'s) as the bootstrap sees it: the multi-row clusters
    it occupies, its rows in each, and how many one-row clusters it holds."""

    occupied: np.ndarray  # indices of the multi-row clusters it occupies
    rows: np.ndarray  # its rows in each of them
    n_single: int  # one-row clusters in the group
    n: int  # rows in the group


@dataclass
class BucketSize:
    """The rows of one bucket of a :class:`CodesLayout`, and how many of them are one-row clusters."""

    n_single: int
    n: int


@dataclass
class CodesLayout:
    """The buckets of one code per row: what is known before any hit (see :meth:`Clusters.codes_layout`).

    A *cell* is one (code, multi-row cluster) pair that holds rows; cells are numbered in order
    of code, then cluster.
    """

    n_labels: int
    single_codes: np.ndarray  # the code of each one-row cluster's row
    cells: np.ndarray  # per row of a multi-row cluster: code * n_multi + cluster
    groups: dict[int, BucketSize]  # the codes that occur
    cell_ids: np.ndarray  # per cell: code * n_multi + cluster, ascending
    cell_key: np.ndarray  # per cell: (code * base + its rows) * base, its profile key before the hits
    base: int  # more than the most rows of any cell (and at least 2)


@dataclass
class MaskLayout:
    """One bucket given by a row mask (a multi-label tag), split like :meth:`Clusters.split`."""

    in_single: np.ndarray
    in_multi: np.ndarray
    group: GroupLayout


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
    codes: np.ndarray  # the cluster of each row
    single_rows: np.ndarray  # rows that are the only row of their cluster
    multi_rows: np.ndarray  # rows of clusters with 2+ rows
    multi_codes: np.ndarray  # their clusters, renumbered 0..n_multi-1
    multi_sizes: np.ndarray  # rows per multi-row cluster
    n_multi: int

    @classmethod
    def of(cls, codes: np.ndarray, n_clusters: int) -> Clusters:
        """The structure of cluster ``codes`` (0..n_clusters-1, one per row)."""
        codes = np.asarray(codes)
        sizes = bincount(codes, minlength=n_clusters)
        single = sizes[codes] == 1
        single_rows, multi_rows = np.flatnonzero(single), np.flatnonzero(~single)
        is_multi = sizes > 1
        renumber = np.cumsum(is_multi) - 1
        multi_sizes = sizes[is_multi]
        multi_codes = renumber.take(codes.take(multi_rows))
        return cls(n_clusters, codes, single_rows, multi_rows, multi_codes, multi_sizes, len(multi_sizes))

    def split(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``values`` (one per row) of the one-row clusters and of the multi-row clusters' rows.

        (``take`` with row indices: several times faster than a boolean mask.)
        """
        values = np.asarray(values)
        return values.take(self.single_rows), values.take(self.multi_rows)

    def codes_layout(self, codes: np.ndarray, n_labels: int) -> CodesLayout:
        """The data-only half of the intervals of the buckets ``codes == b`` (see :class:`CodesLayout`)."""
        code_single, code_multi = self.split(codes)
        single_codes = code_single.astype(np.int64)
        cells = code_multi.astype(np.int64) * self.n_multi + self.multi_codes
        single_counts = bincount(single_codes, minlength=n_labels)
        rows = bincount(cells, minlength=n_labels * self.n_multi)
        cell_ids = np.flatnonzero(rows != 0)  # in order of code, then cluster (nonzero is 2x faster on booleans)
        cell_rows = rows.take(cell_ids)
        base = max(int(cell_rows.max()) if len(cell_rows) else 0, 1) + 1
        cell_key = cell_rows * base
        bounds = np.searchsorted(cell_ids, np.arange(n_labels + 1) * self.n_multi)
        groups: dict[int, BucketSize] = {}
        for label in range(n_labels):
            lo, hi = int(bounds[label]), int(bounds[label + 1])
            cell_key[lo:hi] += label * base * base
            n = int(cell_rows[lo:hi].sum()) + int(single_counts[label])
            if n:
                groups[label] = BucketSize(int(single_counts[label]), n)
        return CodesLayout(n_labels, single_codes, cells, groups, cell_ids, cell_key, base)

    def mask_layout(self, mask: np.ndarray) -> MaskLayout:
        """The data-only half of the interval of the rows where ``mask`` (one per row) is True."""
        return self.split_mask_layout(*self.split(np.asarray(mask, dtype=bool)))

    def split_mask_layout(self, in_single: np.ndarray, in_multi: np.ndarray) -> MaskLayout:
        """:meth:`mask_layout` of a mask already split by :meth:`split` (many masks of one code
        array: split the codes once, then look each mask up on the halves)."""
        rows = bincount(self.multi_codes, weights=in_multi, minlength=self.n_multi)
        occupied = np.flatnonzero(rows != 0)
        w = rows.take(occupied)
        n_single = int(np.count_nonzero(in_single))
        return MaskLayout(in_single, in_multi, GroupLayout(occupied, w, n_single, n_single + int(round(w.sum()))))

    def codes_cis(
        self,
        layout: CodesLayout,
        hits: tuple[np.ndarray, np.ndarray],
        n_boot: int,
        rngs: dict[int, np.random.Generator],
        single_hits: np.ndarray | None = None,
        executor: Executor | None = None,
    ) -> dict[int, tuple[int, Any]]:
        """(hits, interval of the accuracy) of each bucket of ``layout`` named in ``rngs``.

        ``hits``: the 0/1 hits split by :meth:`split`. Each interval equals, bit for bit,
        :func:`bootstrap_totals` (integer) on that bucket's per-cluster totals.
        ``single_hits``: the hits of the one-row clusters per label, when already counted.
        ``executor``: draw the resamples there; the intervals are then futures.

        The profiles of every bucket come from one histogram of the cells' (code, rows, hits)
        keys (a cell's hits never exceed its rows), in the order of :func:`_parts_profiles`.
        """
        hit_single, hit_multi = hits
        if hit_multi.dtype != bool:
            raise TypeError(f"codes_cis needs boolean hits, got {hit_multi.dtype}")
        if single_hits is None:
            single_hits = bincount(layout.single_codes, weights=hit_single, minlength=layout.n_labels)
        sums = bincount(layout.cells, weights=hit_multi, minlength=layout.n_labels * self.n_multi)
        keys = sums.take(layout.cell_ids).astype(np.int64)  # a cell's hits, at most its rows
        keys += layout.cell_key
        square = layout.base * layout.base
        histogram = np.bincount(keys, minlength=layout.n_labels * square)
        hits_at = np.arange(square) % layout.base  # the hits of each profile index (rows * base + hits)
        out: dict[int, tuple[int, Any]] = {}
        for label, rng in rngs.items():
            group = layout.groups[label]
            single_hit = int(round(single_hits[label]))
            profile = histogram[label * square : (label + 1) * square].copy()
            n_hit = single_hit + int(profile @ hits_at)
            profile[layout.base] += group.n_single - single_hit  # one-row clusters: rows 1, hits 0 or 1
            profile[layout.base + 1] += single_hit
            if self.n_clusters == 0 or n_boot <= 0:
                out[label] = (n_hit, BootstrapResult(float("nan"), float("nan"), "none"))
                continue
            present = np.flatnonzero(profile)
            empty = self.n_clusters - int(profile.sum())
            pw, ps, counts = _profile_arrays(present // layout.base, present % layout.base, profile[present], empty)
            out[label] = (n_hit, _drawn(executor, pw, ps, counts, n_boot, rng))
        return out

    def mask_ci(
        self,
        layout: MaskLayout,
        hits: tuple[np.ndarray, np.ndarray],
        n_boot: int,
        rng: np.random.Generator,
        single_hit: int | None = None,
        executor: Executor | None = None,
    ) -> tuple[int, Any]:
        """(hits, interval of the accuracy) of the rows of a :meth:`mask_layout` (``single_hit``:
        the hits among its one-row clusters, when already counted; ``executor``: as for
        :meth:`codes_cis`)."""
        hit_single, hit_multi = hits
        group = layout.group
        if single_hit is None:
            single_hit = int(np.count_nonzero(layout.in_single & hit_single))
        sums = bincount(self.multi_codes, weights=layout.in_multi & hit_multi, minlength=self.n_multi)
        s = sums.take(group.occupied)
        singles = np.array([group.n_single - single_hit, single_hit])
        return single_hit + int(round(s.sum())), _parts_ci(group.rows, s, singles, self, n_boot, rng, executor)

    def all_ci(
        self, values: np.ndarray, n_boot: int, rng: np.random.Generator, executor: Executor | None = None
    ) -> Any:
        """Interval of the mean of non-negative integer ``values`` (one per row) over all rows
        (``executor``: as for :meth:`codes_cis`)."""
        value_single, value_multi = self.split(values)
        singles = bincount(value_single)
        sums = bincount(self.multi_codes, weights=value_multi, minlength=self.n_multi)
        return _parts_ci(self.multi_sizes, sums, singles, self, n_boot, rng, executor)

    def mean_ci(self, values: np.ndarray, n_boot: int, rng: np.random.Generator) -> BootstrapResult:
        """Interval of the mean of continuous ``values`` (mean IoU): :func:`bootstrap_totals`
        (``integer=False``), with the binned profiles built from the clusters' parts."""
        value_single, value_multi = self.split(np.asarray(values, dtype=np.float64))
        multi_sums = bincount(self.multi_codes, weights=value_multi, minlength=self.n_multi)
        n_empty = self.n_clusters - len(self.single_rows) - self.n_multi
        if self.n_clusters <= INDEX_MAX_CLUSTERS or n_boot <= 0:  # few clusters: the general path
            weights, sums = cluster_totals(self.codes, np.asarray(values, dtype=np.float64), self.n_clusters)
            return bootstrap_totals(weights, sums, n_boot, rng, integer=False)
        present = ([0] if n_empty else []) + ([1] if len(value_single) else [])
        sizes = np.union1d(present, self.multi_sizes).astype(np.float64)
        span = float(np.sum(sizes[sizes > 0])) if np.any(sizes > 0) else 1.0
        grid = max(span / max(MAX_PROFILES - len(sizes), 1), 1e-12)
        single_steps = np.round(value_single / grid)
        multi_steps = np.round(multi_sums / grid)
        single_hist = bincount(single_steps.astype(np.int64)) if len(single_steps) else np.zeros(0, np.int64)
        pw, ps, counts = _parts_profiles(self.multi_sizes, multi_steps, single_hist, self.n_clusters)
        stats = _multinomial_stats(pw, ps, counts, n_boot, rng, scale=grid)
        total = len(value_single) + float(self.multi_sizes.sum())
        rounded = (single_steps.sum() + multi_steps.sum()) * grid
        shift = (value_single.sum() + multi_sums.sum() - rounded) / total if total > 0 else 0.0
        lo, hi = _percentiles(stats)
        return BootstrapResult(lo + shift, hi + shift, "binned-profiles", grid)


def _parts_ci(
    rows: np.ndarray,
    sums: np.ndarray,
    single_hist: np.ndarray,
    clusters: Clusters,
    n_boot: int,
    rng: np.random.Generator,
    executor: Executor | None = None,
) -> Any:
    """The integer-profile interval from multi-row cluster totals and the histogram of one-row
    values (a future of it when drawn on ``executor``)."""
    if clusters.n_clusters == 0 or n_boot <= 0:
        return BootstrapResult(float("nan"), float("nan"), "none")
    pw, ps, counts = _parts_profiles(rows, sums, single_hist, clusters.n_clusters)
    return _drawn(executor, pw, ps, counts, n_boot, rng)


def _profile_interval(
    pw: np.ndarray, ps: np.ndarray, counts: np.ndarray, n_boot: int, rng: np.random.Generator
) -> BootstrapResult:
    return BootstrapResult(*_percentiles(_multinomial_stats(pw, ps, counts, n_boot, rng)), "profiles")


def _drawn(
    executor: Executor | None, pw: np.ndarray, ps: np.ndarray, counts: np.ndarray, n_boot: int, rng: np.random.Generator
) -> Any:
    """The profiles' interval, or a future of it drawn on ``executor`` (each bucket has its own
    random stream, so where it is drawn changes nothing)."""
    if executor is None:
        return _profile_interval(pw, ps, counts, n_boot, rng)
    return executor.submit(_profile_interval, pw, ps, counts, n_boot, rng)


def _parts_profiles(
    rows: np.ndarray, sums: np.ndarray, single_hist: np.ndarray, n_clusters: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_integer_profiles` of clusters given as multi-row totals (``rows``, ``sums``) plus
    ``single_hist[v]`` one-row clusters of value ``v``: the same profiles, in the same order
    (by rows, then sum), the empty clusters last."""
    w = np.asarray(rows).astype(np.int64, copy=False)
    s = np.asarray(sums).astype(np.int64)
    single_values = np.flatnonzero(single_hist)
    single_counts = np.asarray(single_hist)[single_values].astype(np.int64)
    occupied = len(w) + int(single_counts.sum())
    if occupied == 0:
        return np.zeros(1), np.zeros(1), np.array([n_clusters], dtype=np.int64)
    ends = [int(single_values[0]), int(single_values[-1])] if len(single_values) else []
    if len(s):
        ends += [int(s.min()), int(s.max())]
    s_min, s_max = min(ends), max(ends)
    span = s_max - s_min + 1
    keys = w * span  # key = w * span + (s - s_min): sorting keys sorts by (rows, sum)
    keys += s
    keys -= s_min
    single_keys = span + single_values - s_min  # one-row clusters: rows 1
    top = max(int(keys.max()) if len(keys) else 0, int(single_keys.max()) if len(single_keys) else 0)
    if top < 4 * occupied + 1_000_000:
        histogram = np.bincount(keys, minlength=top + 1)
        histogram[single_keys] += single_counts
        present = np.flatnonzero(histogram)
        counts = histogram[present]
    else:
        present, inverse = np.unique(np.concatenate([keys, single_keys]), return_inverse=True)
        weights = np.concatenate([np.ones(len(keys)), single_counts])
        counts = np.rint(bincount(inverse, weights=weights)).astype(np.int64)
    return _profile_arrays(present // span, present % span + s_min, counts, n_clusters - occupied)


def _profile_arrays(
    rows: np.ndarray, sums: np.ndarray, counts: np.ndarray, empty: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Profiles as the draws take them: float rows and sums, int64 counts, the empty clusters last."""
    pw, ps, counts = rows.astype(np.float64), sums.astype(np.float64), counts.astype(np.int64, copy=False)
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
