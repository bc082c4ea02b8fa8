"""Step 2 of 3 (accumulate): the per-sample table -> metrics, breakdowns and confidence intervals.

    summary = accumulate(table, params)      # JSON-ready dict (no provenance yet)
    summary["acc@0.5"], summary["ci95"]["acc@0.5"], summary["breakdowns"]["category"]["car"]

Metrics (fractions 0..1): ``acc@0.5`` (the headline: the mean of the table's ``hit``),
``acc@0.25``, ``acc@0.75``, ``acc@[0.5:0.95]`` (the mean of Acc@t over t = 0.50, 0.55, ...,
0.95) and ``mean_iou``. Under the official rule the same keys use ``IoU > t`` and ``official``
holds eval.py's ``AP50``..``AP95``, ``AP50..95`` and ``mIoU``.

Breakdowns: dimension -> bucket -> ``{"n", "hits", "acc@0.5", "mean_iou", "ci95", "small_n"}``
where ``small_n`` flags buckets with fewer than :data:`~evaluators.params.SMALL_N` samples.
Expression types are multi-label, so an expression counts in each of its tags' buckets. Every
interval is the 95 % frame-cluster bootstrap of :mod:`evaluators.bootstrap`, computed from the
table's hits and frames alone.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from evaluators.bootstrap import BootstrapResult, bootstrap_totals, cluster_totals, rng_for
from evaluators.buckets import DIMENSIONS
from evaluators.params import METRICS, OFFICIAL_THRESHOLDS, SMALL_N, ScoreParams
from evaluators.per_sample import SampleTable
from evaluators.taxonomy import TAGS


def _interval(table: SampleTable, values: np.ndarray, params: ScoreParams, key: str, mask: Any = None) -> Any:
    """The bootstrap interval of ``mean(values[mask])`` over the table's frames."""
    gt = table.gt
    weights, sums = cluster_totals(gt.frame_codes, values, gt.n_frames, mask)
    integer = values.dtype != np.float64
    return bootstrap_totals(weights, sums, params.n_boot, rng_for(params.seed, key), integer)


def headline(table: SampleTable, params: ScoreParams) -> dict[str, Any]:
    """The headline metrics, their intervals and how they were drawn."""
    n = len(table)
    values = {
        "acc@0.5": table.hit,
        "acc@0.25": table.hit_025,
        "acc@0.75": table.thresholds_hit > 5,
        "acc@[0.5:0.95]": table.thresholds_hit,  # hits over the 10 thresholds: / 10 below
    }
    out: dict[str, Any] = {"n": n, "hits": int(np.count_nonzero(table.hit))}
    results: dict[str, BootstrapResult] = {}
    for name, value in values.items():
        scale = 10.0 if name == "acc@[0.5:0.95]" else 1.0
        out[name] = (float(np.sum(value, dtype=np.int64)) / n if n else float("nan")) / scale
        results[name] = _interval(table, value.astype(np.int64), params, name)
    out["mean_iou"] = float(np.mean(table.iou)) if n else float("nan")
    results["mean_iou"] = _interval(table, table.iou, params, "mean_iou")
    ci: dict[str, list[float | None]] = {}
    methods: dict[str, Any] = {}
    for name in METRICS:
        scale = 10.0 if name == "acc@[0.5:0.95]" else 1.0
        result = results[name]
        ci[name] = [None if v is None else v / scale for v in result.pair()]
        methods[name] = {"method": result.method, **({"grid": result.grid} if result.grid else {})}
    out["ci95"] = ci
    clusters = {"clusters": table.gt.n_frames, "unit": "frame_id"}
    out["bootstrap"] = {"n_boot": params.n_boot, "seed": params.seed, **clusters, "metrics": methods}
    return out


def official_metrics(table: SampleTable) -> dict[str, float]:
    """Talk2Car eval.py's result dict (the table must be scored with rule="official")."""
    n = len(table)
    aps = [float(np.mean(table.thresholds_hit > k)) if n else float("nan") for k in range(len(OFFICIAL_THRESHOLDS))]
    result = {f"AP{int(100 * t)}": value for t, value in zip(OFFICIAL_THRESHOLDS, aps)}  # eval.py's "AP%d"
    result["AP50..95"] = float(np.mean(aps))
    result["mIoU"] = float(np.mean(table.iou))
    return result


def _bucket(table: SampleTable, mask: np.ndarray, hits: np.ndarray, params: ScoreParams, key: str) -> dict:
    n = int(np.count_nonzero(mask))
    n_hit = int(np.count_nonzero(hits[mask]))
    return {
        "n": n,
        "hits": n_hit,
        "acc@0.5": n_hit / n if n else None,
        "mean_iou": float(table.iou[mask].sum()) / n if n else None,
        "ci95": _interval(table, hits, params, key, mask).pair(),
        "small_n": n < SMALL_N,
    }


def tag_masks(table: SampleTable) -> dict[str, np.ndarray]:
    """Expression type -> its rows (``(none)``: rows without a tag), in the taxonomy's order."""
    present = {tag for tags in table.tag_sets for tag in tags} | ({"(none)"} if () in table.tag_sets else set())
    order = [t for t in TAGS if t in present] + sorted(t for t in present if t not in TAGS)
    carriers = {
        tag: np.array([tag in tags or (tag == "(none)" and not tags) for tags in table.tag_sets]) for tag in order
    }
    return {tag: carriers[tag][table.tag_codes] for tag in order if carriers[tag][table.tag_codes].any()}


def breakdowns(table: SampleTable, params: ScoreParams) -> dict[str, Any]:
    """Every breakdown dimension -> bucket -> counts, accuracy, interval."""
    hits = table.hit.astype(np.int64)
    out: dict[str, Any] = {
        "expression_type": {
            tag: _bucket(table, mask, hits, params, f"expression_type/{tag}") for tag, mask in tag_masks(table).items()
        }
    }
    for dimension in DIMENSIONS:
        codes = table.codes[dimension.name]
        present = np.flatnonzero(np.bincount(codes, minlength=len(dimension.labels)))
        out[dimension.name] = {
            dimension.labels[code]: _bucket(
                table, codes == code, hits, params, f"{dimension.name}/{dimension.labels[code]}"
            )
            for code in present
        }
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
        counts = Counter(v for v in table.fields[name].to_pylist() if v) if name in table.fields else Counter()
        out[key] = dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))
    return out


def accumulate(table: SampleTable, params: ScoreParams) -> dict[str, Any]:
    """Metrics, intervals, breakdowns and failure counts of a per-sample table."""
    out = headline(table, params)
    if table.rule == "official":
        out["official"] = official_metrics(table)
    out["breakdowns"] = breakdowns(table, params)
    out["failures"] = failures(table)
    return out
