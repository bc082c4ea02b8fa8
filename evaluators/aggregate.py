"""Step 2 of 3: the per-sample table -> metrics, breakdowns and confidence intervals.

    summary = aggregate(table, n_boot=1000, seed=0)     # JSON-ready dict (no provenance yet)
    summary["acc@0.5"], summary["ci95"]["acc@0.5"], summary["breakdowns"]["category"]["car"]

Metrics (fractions 0..1): ``acc@0.5`` (the headline), ``acc@0.25``, ``acc@0.75``,
``acc@[0.5:0.95]`` (the mean of Acc@t over t = 0.50, 0.55, ..., 0.95) and ``mean_iou``. Under
the official rule the same keys use ``IoU > t`` and ``official`` holds eval.py's
``AP50``..``AP95``, ``AP50..95`` and ``mIoU``.

Breakdowns: dimension -> bucket -> ``{"n", "hits", "acc@0.5", "mean_iou", "ci95", "small_n"}``
where ``small_n`` flags buckets with fewer than :data:`SMALL_N` samples. Expression types are
multi-label, so an expression counts in each of its tags' buckets. Every interval is the
95 % frame-cluster bootstrap of :mod:`evaluators.bootstrap`.
"""

from __future__ import annotations

from collections import Counter
from concurrent.futures import Executor, Future
from typing import Any

import numpy as np

from evaluators.bootstrap import BootstrapResult, Clusters, CodesLayout, MaskLayout, rng_for
from evaluators.compute import (
    OFFICIAL_THRESHOLDS,
    BreakdownLayout,
    RowScores,
    SampleTable,
    breakdown_layout,
    tag_carriers,
)
from evaluators.taxonomy import TAGS

SMALL_N = 30
METRICS = ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
DIMENSIONS = ("expression_type", "category", "distance", "size", "length", "same_category_candidates")


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def mean_iou_ci(iou: np.ndarray, n_boot: int, seed: int, clusters: Clusters) -> BootstrapResult:
    """The mean-IoU interval of the rows' IoUs (continuous totals: up to 256 binned profiles,
    the slowest draw); the scorer starts it as soon as the IoUs exist."""
    return clusters.mean_ci(iou, n_boot, rng_for(seed, "mean_iou"))


def _accuracy_values(scores: RowScores | SampleTable) -> dict[str, np.ndarray]:
    counts = scores.thresholds_hit
    return {"acc@0.5": scores.hit, "acc@0.25": scores.hit_025, "acc@0.75": counts > 5, "acc@[0.5:0.95]": counts}


def accuracy_intervals(
    scores: RowScores | SampleTable, n_boot: int, seed: int, clusters: Clusters, executor: Executor | None = None
) -> dict[str, Any]:
    """The intervals of the headline accuracies (Acc@0.5, @0.25, @0.75, @[0.5:0.95] x 10): they
    need the rows' hits and frames only, so the scorer draws them while the row features are built
    (``executor``: draw them there; the intervals are then futures)."""
    return {
        name: clusters.all_ci(value, n_boot, rng_for(seed, name), executor)
        for name, value in _accuracy_values(scores).items()
    }


def headline(
    table: RowScores | SampleTable,
    n_boot: int,
    seed: int,
    clusters: Clusters | None = None,
    mean_iou: Future[BootstrapResult] | None = None,
    accuracy: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The headline metrics and their intervals.

    ``mean_iou``: the mean-IoU interval already being drawn on another thread (see
    :func:`aggregate`); ``accuracy``: :func:`accuracy_intervals`, already drawn. Each interval
    has its own random stream, so where and when it is drawn changes nothing.
    """
    n = len(table)
    clusters = clusters or Clusters.of(table.frame_codes, table.n_frames)
    values = _accuracy_values(table)
    out: dict[str, Any] = {"n": n, "hits": int(np.count_nonzero(table.hit))}
    results = dict(accuracy) if accuracy is not None else accuracy_intervals(table, n_boot, seed, clusters)
    results = {name: _resolved(ci) for name, ci in results.items()}
    for name, value in values.items():
        scale = 10.0 if name == "acc@[0.5:0.95]" else 1.0
        out[name] = (float(np.sum(value, dtype=np.int64)) / n if n else float("nan")) / scale
    out["mean_iou"] = _mean(table.iou)
    results["mean_iou"] = mean_iou.result() if mean_iou is not None else mean_iou_ci(table.iou, n_boot, seed, clusters)
    ci: dict[str, list[float | None]] = {}
    methods: dict[str, Any] = {}
    for name in METRICS:
        scale = 10.0 if name == "acc@[0.5:0.95]" else 1.0
        result = results[name]
        ci[name] = [None if v is None else v / scale for v in result.pair()]
        methods[name] = {"method": result.method, **({"grid": result.grid} if result.grid else {})}
    out = {key: out[key] for key in ("n", "hits", *METRICS)}
    out["ci95"] = ci
    out["bootstrap"] = {
        "n_boot": n_boot,
        "seed": seed,
        "clusters": table.n_frames,
        "unit": "frame_id",
        "metrics": methods,
    }
    return out


def official_metrics(table: SampleTable) -> dict[str, float]:
    """Talk2Car eval.py's result dict (the table must be scored with rule="official")."""
    result: dict[str, float] = {}
    n = len(table)
    reached = np.bincount(table.thresholds_hit, minlength=len(OFFICIAL_THRESHOLDS) + 1)
    at_least = np.cumsum(reached[::-1])[::-1]  # at_least[k]: rows hitting k or more thresholds
    aps = []
    for k, t in enumerate(OFFICIAL_THRESHOLDS):
        value = float(at_least[k + 1] / n) if n else float("nan")  # eval.py: np.mean of 0/1 ints
        result[f"AP{int(100 * t)}"] = value  # eval.py: "AP%d" % int(100 * thresh)
        aps.append(value)
    result["AP50..95"] = float(np.mean(aps))
    result["mIoU"] = float(np.mean(table.iou))
    return result


def _resolved(ci: Any) -> BootstrapResult:
    """An interval, waited for when it is still being drawn (a future)."""
    return ci.result() if isinstance(ci, Future) else ci


def _entry(n: int, hits: int, iou_sum: float, ci: Any) -> dict[str, Any]:
    ci = _resolved(ci)
    return {
        "n": n,
        "hits": hits,
        "acc@0.5": hits / n if n else None,
        "mean_iou": iou_sum / n if n else None,
        "ci95": ci.pair(),
        "small_n": n < SMALL_N,
    }


def _layout(table: SampleTable) -> tuple[Clusters, BreakdownLayout]:
    """The table's clusters and breakdown layout (built here when the table has none)."""
    if table.features is not None:
        return table.features.clusters, table.features.layouts
    clusters = Clusters.of(table.frame_codes, table.n_frames)
    codes = {name: (table.dimension(name)[0], len(table.dimension(name)[1])) for name in DIMENSIONS[1:]}
    return clusters, breakdown_layout(clusters, codes, table.tag_codes, table.tag_sets)


_Bucket = tuple[int, int, float, Any]  # rows, hits, IoU sum, interval (or its future)


def _categorical(
    table: SampleTable,
    clusters: Clusters,
    layout: CodesLayout,
    hits: tuple[np.ndarray, np.ndarray],
    dimension: str,
    n_boot: int,
    seed: int,
    sums: tuple[np.ndarray, np.ndarray] | None = None,
    executor: Executor | None = None,
) -> dict[str, _Bucket]:
    """One dimension's buckets (``sums``: its one-row-cluster hits and IoU sums per label, from
    the joint tables of :func:`breakdowns`; counted here when None)."""
    codes, labels = table.dimension(dimension)
    single_hits, iou_sums = sums if sums is not None else (None, None)
    if iou_sums is None:
        iou_sums = np.bincount(codes, weights=table.iou, minlength=len(labels))
    rngs = {code: rng_for(seed, f"{dimension}/{labels[code]}") for code in sorted(layout.groups)}
    cis = clusters.codes_cis(layout, hits, n_boot, rngs, single_hits, executor)
    return {
        labels[code]: (layout.groups[code].n, n_hit, float(iou_sums[code]), ci) for code, (n_hit, ci) in cis.items()
    }


def _tag_breakdown(
    table: SampleTable,
    clusters: Clusters,
    layouts: dict[str, MaskLayout],
    hits: tuple[np.ndarray, np.ndarray],
    n_boot: int,
    seed: int,
    sums: tuple[np.ndarray, np.ndarray] | None = None,
    executor: Executor | None = None,
) -> dict[str, _Bucket]:
    """Expression types (multi-label): each tag's rows are those whose tag set carries it
    (``sums``: one-row-cluster hits and IoU sums per tag set, as for :func:`_categorical`)."""
    order = [t for t in TAGS if t in layouts] + sorted(t for t in layouts if t not in TAGS)
    set_hits, set_iou = sums if sums is not None else (None, None)
    if set_iou is None:
        set_iou = np.bincount(table.tag_codes, weights=table.iou, minlength=len(table.tag_sets))
    carriers = tag_carriers(table.tag_sets)
    out: dict[str, _Bucket] = {}
    for tag in order:
        layout = layouts[tag]
        if layout.group.n:
            single_hit = None if set_hits is None else int(round(set_hits[carriers[tag]].sum()))
            rng = rng_for(seed, f"expression_type/{tag}")
            n_hit, ci = clusters.mask_ci(layout, hits, n_boot, rng, single_hit, executor)
            out[tag] = (layout.group.n, n_hit, float(set_iou[carriers[tag]].sum()), ci)
    return out


DRAW_THREADS = 2  # the buckets' resamples (numpy's multinomial releases the GIL) beside their profiles


def breakdowns(
    table: SampleTable, n_boot: int, seed: int, layout: tuple[Clusters, BreakdownLayout] | None = None
) -> dict[str, Any]:
    """Every breakdown dimension -> bucket -> counts, accuracy, interval (``layout``: :func:`_layout`'s).

    The buckets' profiles are built here while :data:`DRAW_THREADS` threads draw the resamples
    of those already built."""
    from concurrent.futures import ThreadPoolExecutor

    clusters, layout = layout or _layout(table)
    hits = clusters.split(table.hit)
    joint = layout.joint
    marginals: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if joint is not None:  # every dimension's one-row-cluster hits and IoU sums from two bincounts
        hit_cells, iou_cells = joint.sums(hits[0], single=True), joint.sums(table.iou)
        marginals = {name: (joint.marginal(hit_cells, name), joint.marginal(iou_cells, name)) for name in joint.names}
    with ThreadPoolExecutor(max_workers=DRAW_THREADS) as pool:
        buckets = {
            "expression_type": _tag_breakdown(
                table, clusters, layout.tags, hits, n_boot, seed, marginals.get("tag_set"), pool
            )
        }
        for dimension in DIMENSIONS[1:]:
            dimension_layout = layout.dimensions[dimension]
            sums = marginals.get(dimension)
            buckets[dimension] = _categorical(
                table, clusters, dimension_layout, hits, dimension, n_boot, seed, sums, pool
            )
        return {
            dimension: {label: _entry(*bucket) for label, bucket in parts.items()}
            for dimension, parts in buckets.items()
        }


def failures(table: SampleTable) -> dict[str, Any]:
    """Counts of rows that did not get a usable box, and of boxes outside the image."""
    out: dict[str, Any] = {
        "missing_scored_as_wrong": int((~table.has_prediction).sum()),
        "null_box_with_error": int((table.has_prediction & ~table.has_box).sum()),
        "outside_image": int(table.outside_image.sum()),
        "fully_outside_image": int(table.fully_outside.sum()),
    }
    for name, key in (("error", "errors"), ("fallback", "fallbacks")):
        array = table.fields.get(name)
        counts: Counter[str] = Counter()
        if array is not None:
            counts.update(v for v in array.to_pylist() if v)
        out[key] = dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))
    return out


def aggregate(
    table: SampleTable,
    n_boot: int = 1000,
    seed: int = 0,
    mean_iou: Future[BootstrapResult] | None = None,
    accuracy: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Metrics, intervals, breakdowns and failure counts of a scored per-sample table.

    ``mean_iou``: :func:`mean_iou_ci` of this table already being computed (the scorer starts
    it as soon as the IoUs are known); else it is drawn here on a second thread. ``accuracy``:
    :func:`accuracy_intervals` of this table, already drawn.
    """
    from concurrent.futures import ThreadPoolExecutor

    layout = _layout(table)  # built once here when the table has no features
    clusters = layout[0]
    with ThreadPoolExecutor(max_workers=1) as pool:  # numpy's multinomial draws release the GIL
        if mean_iou is None:
            mean_iou = pool.submit(mean_iou_ci, table.iou, n_boot, seed, clusters)
        parts = breakdowns(table, n_boot, seed, layout)
        out = headline(table, n_boot, seed, clusters, mean_iou, accuracy)
    if table.rule == "official":
        out["official"] = official_metrics(table)
    out["breakdowns"] = parts
    out["failures"] = failures(table)
    return out
