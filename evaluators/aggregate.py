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
from typing import Any

import numpy as np

from evaluators.bootstrap import bootstrap_totals, cluster_ci, rng_for
from evaluators.compute import OFFICIAL_THRESHOLDS, SampleTable
from evaluators.taxonomy import TAGS

SMALL_N = 30
METRICS = ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
DIMENSIONS = ("expression_type", "category", "distance", "size", "length", "same_category_candidates")


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def headline(table: SampleTable, n_boot: int, seed: int) -> dict[str, Any]:
    """The headline metrics and their intervals."""
    n = len(table)
    counts = table.threshold_hits.sum(axis=1).astype(np.float64)  # thresholds hit per row, 0..10
    values = {
        "acc@0.5": table.hit.astype(np.float64),
        "acc@0.25": table.hit_025.astype(np.float64),
        "acc@0.75": table.threshold_hits[:, 5].astype(np.float64),
        "acc@[0.5:0.95]": counts,
        "mean_iou": table.iou,
    }
    out: dict[str, Any] = {"n": n, "hits": int(table.hit.sum())}
    ci: dict[str, list[float | None]] = {}
    methods: dict[str, Any] = {}
    for name in METRICS:
        scale = 10.0 if name == "acc@[0.5:0.95]" else 1.0
        out[name] = _mean(values[name]) / scale
        result = cluster_ci(
            table.frame_codes, values[name], table.n_frames, n_boot, seed, key=name, integer=name != "mean_iou"
        )
        pair = result.pair()
        ci[name] = [None if v is None else v / scale for v in pair]
        methods[name] = {"method": result.method, **({"grid": result.grid} if result.grid else {})}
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
    aps = []
    for k, t in enumerate(OFFICIAL_THRESHOLDS):
        value = float(np.mean(table.threshold_hits[:, k].astype(np.int64)))
        result[f"AP{int(100 * t)}"] = value  # eval.py: "AP%d" % int(100 * thresh)
        aps.append(value)
    result["AP50..95"] = float(np.mean(aps))
    result["mIoU"] = float(np.mean(table.iou))
    return result


def _entry(n: int, hits: int, iou_sum: float, ci: Any) -> dict[str, Any]:
    return {
        "n": n,
        "hits": hits,
        "acc@0.5": hits / n if n else None,
        "mean_iou": iou_sum / n if n else None,
        "ci95": ci.pair(),
        "small_n": n < SMALL_N,
    }


def _bucket(table: SampleTable, rows: np.ndarray, n_boot: int, seed: int, key: str) -> dict[str, Any]:
    """One bucket given its row indices."""
    frames = table.frame_codes[rows]
    hits = table.hit[rows]
    weights = np.bincount(frames, minlength=table.n_frames)
    sums = np.bincount(frames, weights=hits, minlength=table.n_frames)
    ci = bootstrap_totals(weights, sums, n_boot, rng_for(seed, key), integer=True)
    return _entry(len(rows), int(hits.sum()), float(table.iou[rows].sum()), ci)


def _categorical(table: SampleTable, dimension: str, n_boot: int, seed: int) -> dict[str, Any]:
    codes, labels = table.dimension(dimension)
    k = table.n_frames
    counts = np.bincount(codes, minlength=len(labels))
    hit_counts = np.bincount(codes, weights=table.hit, minlength=len(labels))
    iou_sums = np.bincount(codes, weights=table.iou, minlength=len(labels))
    # per (bucket, frame) totals in one pass: row b of the matrices is bucket b's cluster totals
    key = codes * k + table.frame_codes
    weights = np.bincount(key, minlength=len(labels) * k).reshape(len(labels), k)
    sums = np.bincount(key, weights=table.hit, minlength=len(labels) * k).reshape(len(labels), k)
    out: dict[str, Any] = {}
    for code, label in enumerate(labels):
        if counts[code]:
            rng = rng_for(seed, f"{dimension}/{label}")
            ci = bootstrap_totals(weights[code], sums[code], n_boot, rng, integer=True)
            out[label] = _entry(int(counts[code]), int(hit_counts[code]), float(iou_sums[code]), ci)
    return out


def _tag_breakdown(table: SampleTable, n_boot: int, seed: int) -> dict[str, Any]:
    present = {tag for tags in table.tag_sets for tag in tags}
    if any(not tags for tags in table.tag_sets):
        present.add("(none)")
    order = [t for t in TAGS if t in present] + sorted(t for t in present if t not in TAGS)
    out: dict[str, Any] = {}
    for tag in order:
        rows = np.flatnonzero(table.tag_mask(tag))
        if len(rows):
            out[tag] = _bucket(table, rows, n_boot, seed, f"expression_type/{tag}")
    return out


def breakdowns(table: SampleTable, n_boot: int, seed: int) -> dict[str, Any]:
    """Every breakdown dimension -> bucket -> counts, accuracy, interval."""
    out = {"expression_type": _tag_breakdown(table, n_boot, seed)}
    for dimension in DIMENSIONS[1:]:
        out[dimension] = _categorical(table, dimension, n_boot, seed)
    return out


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


def aggregate(table: SampleTable, n_boot: int = 1000, seed: int = 0) -> dict[str, Any]:
    """Metrics, intervals, breakdowns and failure counts of a scored per-sample table."""
    out = headline(table, n_boot, seed)
    if table.rule == "official":
        out["official"] = official_metrics(table)
    out["breakdowns"] = breakdowns(table, n_boot, seed)
    out["failures"] = failures(table)
    return out
