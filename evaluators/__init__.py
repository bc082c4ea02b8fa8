"""evaluators: the strict scorer for referring-expression grounding predictions.

    from evaluators import score_predictions, compare_predictions, load_predictions
    report = score_predictions("runs/llm-rg.jsonl", "prepared/", split="test")   # or a .parquet file
    report.to_dict()      # n, acc@0.5, acc@0.25, acc@0.75, acc@[0.5:0.95], mean_iou, ci95, rule,
                          # taxonomy_version, breakdowns, failures, warnings, provenance, run (+ official)
    report.per_sample     # pandas DataFrame: sample_id, frame_id, iou, hit, pred_box, target_box, tags, ...
    report.warnings       # list[str]
    cmp = compare_predictions({"A": path_a, "B": path_b}, "prepared/", split="test")
    cmp.to_dict()         # {"pairs": [{a, b, acc_a, acc_b, diff, ci95, p_value, p_holm, tied, n, a_only,
                          #   b_only}], "tied_groups": [...], "methods": [...], ...}

Actual API (the contract's names, plus keyword-only extras): ``score_predictions(pred_path, data_path,
rule="paper", box_format="xywh", missing_as_wrong=False, n_boot=1000, seed=0, tags_column=None,
split=None, dataset=None)``; ``compare_predictions(preds, data_path, n_boot=1000, seed=0, rule="paper",
box_format="xywh", missing_as_wrong=False, split=None, dataset=None, alpha=0.05, tags_column=None)``
where ``preds`` is a dict name -> path or a list of paths (named by file stem);
``load_predictions(path, box_format="xywh") -> Predictions``.

The pipeline follows pycocotools' COCOeval: a per-sample table (:mod:`evaluators.compute`), an
aggregate (:mod:`evaluators.aggregate`, intervals from :mod:`evaluators.bootstrap`), and renderers
(:mod:`evaluators.render`) that only format the aggregate. Predictions are read and validated by
:mod:`evaluators.predictions`, the ground truth by :mod:`evaluators.data`; expression types come
from :mod:`evaluators.taxonomy`, category groups from :mod:`evaluators.categories`, paired
comparisons from :mod:`evaluators.compare`. Nothing here imports methods/, torch or transformers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from evaluators.compare import Comparison, compare_predictions
    from evaluators.predictions import Predictions, load_predictions
    from evaluators.report import Report, score_predictions
    from evaluators.taxonomy import TAXONOMY_VERSION, expression_tags

__all__ = [
    "Comparison",
    "Predictions",
    "Report",
    "TAXONOMY_VERSION",
    "compare_predictions",
    "expression_tags",
    "load_predictions",
    "score_predictions",
]

_WHERE = {
    "score_predictions": "evaluators.report",
    "Report": "evaluators.report",
    "compare_predictions": "evaluators.compare",
    "Comparison": "evaluators.compare",
    "load_predictions": "evaluators.predictions",
    "Predictions": "evaluators.predictions",
    "expression_tags": "evaluators.taxonomy",
    "TAXONOMY_VERSION": "evaluators.taxonomy",
}


def __getattr__(name: str) -> Any:
    """Import the public names lazily (``import evaluators`` stays cheap)."""
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'evaluators' has no attribute {name!r}")
