"""Step 2 of 3 (accumulate): the per-sample table -> metrics, breakdowns and confidence intervals.

    summary = accumulate(table, params)      # JSON-ready dict (no provenance yet)
    summary["acc@0.5"], summary["ci95"]["acc@0.5"], summary["breakdowns"]["category"]["car"]

Metrics (fractions 0..1), their keys from the parameters (:attr:`ScoreParams.metrics`): ``acc@t``
for each of ``params.acc_thresholds`` (``acc@0.5``, the headline, is the mean of the table's
``hit``; ``acc@0.25``, ``acc@0.75``), ``acc@[0.5:0.95]`` (the mean of Acc@t over
``params.iou_thresholds``, t = 0.50, 0.55, ..., 0.95) and ``mean_iou``; every Acc@t is read from
the table by its threshold. Under the official rule the same keys use ``IoU > t`` and ``official``
holds eval.py's ``AP50``..``AP95``, ``AP50..95`` and ``mIoU``.

Breakdowns: dimension -> bucket -> ``{"n", "hits", "acc@0.5", "mean_iou", "ci95", "small_n",
"frames"}`` where ``small_n`` flags buckets with fewer than :data:`~evaluators.params.SMALL_N`
samples and ``frames`` counts the bucket's frames (its interval is rough below ``MIN_CLUSTERS``).
Expression types and the data's own tags are multi-label: an expression counts in each of its
tags' buckets. The 95 %
intervals of accuracies are :func:`evaluators.intervals.proportion_interval` (a Wilson interval
with the frames' design effect); those of mean IoU and Acc@[0.5:0.95] the frame bootstrap of
:mod:`evaluators.bootstrap`. All come from the table's hits and frames alone; intervals from fewer
than ``MIN_CLUSTERS`` frames are listed in ``interval_warnings``.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from evaluators.bootstrap import BootstrapResult, bootstrap_totals, cluster_totals, rng_for
from evaluators.buckets import DIMENSIONS
from evaluators.intervals import MIN_CLUSTERS, Interval, proportion_interval
from evaluators.params import SMALL_N, ScoreParams
from evaluators.per_sample import SampleTable
from llmrg_data.taxonomy.vocabulary import TAGS


def _bootstrap(table: SampleTable, values: np.ndarray, params: ScoreParams, key: str) -> BootstrapResult:
    """The frame bootstrap interval of ``mean(values)`` (mean IoU, the counts of Acc@[0.5:0.95]'s thresholds)."""
    weights, sums = cluster_totals(table.gt.frame_codes, values, table.gt.n_frames)
    integer = values.dtype != np.float64
    return bootstrap_totals(weights, sums, params.n_boot, rng_for(params.seed, key), integer)


def headline(table: SampleTable, params: ScoreParams) -> dict[str, Any]:
    """The headline metrics, their intervals and how they were drawn."""
    n = len(table)
    out: dict[str, Any] = {"n": n, "hits": int(np.count_nonzero(table.hit))}
    results: dict[str, BootstrapResult | Interval] = {}
    accuracies: dict[str, Interval] = {}
    for name, threshold in zip(params.metrics, params.acc_thresholds):
        hits = table.hits_at(threshold)
        out[name] = float(np.count_nonzero(hits)) / n if n else float("nan")
        results[name] = accuracies[name] = proportion_interval(hits, table.gt.frame_codes)
    averaged, n_thresholds = params.range_metric, float(len(params.iou_thresholds))
    counts = np.column_stack([table.hits_at(t) for t in params.iou_thresholds]).sum(axis=1, dtype=np.int64)
    out[averaged] = (float(np.sum(counts, dtype=np.int64)) / n if n else float("nan")) / n_thresholds
    results[averaged] = _bootstrap(table, counts, params, averaged)  # hits over the thresholds: / their count
    out["mean_iou"] = float(np.mean(table.iou)) if n else float("nan")
    results["mean_iou"] = _bootstrap(table, table.iou, params, "mean_iou")
    ci: dict[str, list[float | None]] = {}
    methods: dict[str, Any] = {}
    for name in params.metrics:
        scale = n_thresholds if name == averaged else 1.0
        result = results[name]
        ci[name] = [None if v is None else v / scale for v in result.pair()]
        grid = getattr(result, "grid", None)
        methods[name] = {"method": result.method, **({"grid": grid} if grid else {})}
    out["ci95"] = ci
    out["interval_warnings"] = [w for w in (accuracies[params.headline_metric].warning,) if w]
    clusters = {"clusters": table.gt.n_frames, "unit": "frame_id"}
    out["bootstrap"] = {"n_boot": params.n_boot, "seed": params.seed, **clusters, "metrics": methods}
    return out


def official_metrics(table: SampleTable, params: ScoreParams) -> dict[str, float]:
    """Talk2Car eval.py's result dict (the table must be scored with rule="official")."""
    n = len(table)
    aps = [float(np.mean(table.hits_at(t))) if n else float("nan") for t in params.iou_thresholds]
    result = {f"AP{int(100 * t)}": value for t, value in zip(params.iou_thresholds, aps)}  # eval.py's "AP%d"
    result["AP50..95"] = float(np.mean(aps))
    result["mIoU"] = float(np.mean(table.iou))
    return result


def _bucket(table: SampleTable, mask: np.ndarray, few: list[str], key: str) -> dict[str, Any]:
    """One bucket's entry; a bucket whose interval comes from few frames is added to ``few``."""
    rows = np.flatnonzero(mask)  # (taking by index is several times faster than by a boolean mask)
    n = len(rows)
    hits = table.hit.take(rows)
    n_hit = int(np.count_nonzero(hits))
    interval = proportion_interval(hits, table.gt.frame_codes.take(rows))
    if interval.warning:
        few.append(f"{key} ({interval.n_clusters})")
    return {
        "n": n,
        "hits": n_hit,
        table.params.headline_metric: n_hit / n if n else None,
        "mean_iou": float(table.iou.take(rows).sum()) / n if n else None,
        "ci95": interval.pair(),
        "small_n": n < SMALL_N,
        "frames": interval.n_clusters,
    }


def tag_masks(table: SampleTable, name: str = "expression_type") -> dict[str, np.ndarray]:
    """Tag -> its rows (``(none)``: rows without a tag) of a multi-label dimension (expression
    types in the taxonomy's order, other tags sorted)."""
    codes, sets = table.codes[name], table.labels[name]
    present = {tag for tags in sets for tag in tags} | ({"(none)"} if () in sets else set())
    known = TAGS if name == "expression_type" else ()
    order = [t for t in known if t in present] + sorted(t for t in present if t not in known)
    carriers = {tag: np.array([tag in tags or (tag == "(none)" and not tags) for tags in sets]) for tag in order}
    masks = {tag: carriers[tag][codes] for tag in order}
    return {tag: mask for tag, mask in masks.items() if mask.any()}


def bucket_masks(table: SampleTable) -> dict[str, dict[str, np.ndarray]]:
    """Every breakdown dimension of the table -> bucket -> its rows, in the registry's order."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for dimension in DIMENSIONS:
        if dimension.name not in table.codes:
            continue
        if dimension.multi_label:
            out[dimension.name] = tag_masks(table, dimension.name)
            continue
        codes, labels = table.codes[dimension.name], table.labels[dimension.name]
        present = np.flatnonzero(np.bincount(codes, minlength=len(labels)))
        out[dimension.name] = {labels[code]: codes == code for code in present}
    return out


def breakdowns(table: SampleTable, few: list[str]) -> dict[str, Any]:
    """Every breakdown dimension -> bucket -> counts, accuracy, interval, frames (buckets whose
    interval comes from fewer than MIN_CLUSTERS frames are added to ``few``)."""
    return {
        name: {bucket: _bucket(table, mask, few, f"{name}/{bucket}") for bucket, mask in buckets.items()}
        for name, buckets in bucket_masks(table).items()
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
        counts = Counter(v for v in table.fields[name].to_pylist() if v) if name in table.fields else Counter()
        out[key] = dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))
    return out


def accumulate(table: SampleTable, params: ScoreParams) -> dict[str, Any]:
    """Metrics, intervals, breakdowns and failure counts of a per-sample table."""
    out = headline(table, params)
    if table.rule == "official":
        out["official"] = official_metrics(table, params)
    few: list[str] = []
    out["breakdowns"] = breakdowns(table, few)
    if few:
        out["interval_warnings"].append(
            f"{len(few)} breakdown bucket(s) have intervals from fewer than {MIN_CLUSTERS} frames, so treat them "
            f"as rough: {', '.join(few[:8])}{', ...' if len(few) > 8 else ''} (frames in brackets)"
        )
    out["failures"] = failures(table)
    return out
