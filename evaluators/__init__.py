"""evaluators: the strict scorer for referring-expression grounding predictions.

    from evaluators import score_predictions, compare_predictions, load_predictions
    report = score_predictions("runs/llm-rg.jsonl", "prepared/", split="test")   # or .json/.csv/.parquet
    report.to_dict()      # n, hits, acc@0.5, acc@0.25, acc@0.75, acc@[0.5:0.95], mean_iou, ci95, rule,
                          # taxonomy_version, buckets, breakdowns, failures, warnings, bootstrap, provenance, run
    report.per_sample     # pandas DataFrame: sample_id, frame_id, iou, hit, pred_box, target_box, tags, ...
    report.breakdown("expression_type")   # DataFrame, one row per bucket: acc, ci_low, ci_high, n, frames, ...
    cmp = compare_predictions({"A": path_a, "B": path_b}, "prepared/", split="test")
    cmp.to_dict()         # {"methods": [...], "pairs": [{a, b, diff, ci95, p_value, p_holm, tied, ...}], "tied_groups"}
    cmp.pairs()           # the pairs as a DataFrame; repr(report), repr(cmp): one line each (notebook.py)

Parameters and their defaults (:class:`evaluators.params.ScoreParams`): ``rule="paper"`` (IoU >= t;
``"official"``: Talk2Car eval.py, IoU > t), ``box_format="xywh"`` (or ``"xyxy"``),
``missing_as_wrong=False``, ``n_boot=1000``, ``seed=0``, ``tags_column=None``, ``taxonomy=None``
(the expression-type vocabulary: by default the data's, robot -> tabletop-v1, else driving-v2;
the bucket edges follow its domain); ``split``/``dataset`` pick the file in a prepare folder;
``compare_predictions`` also takes ``alpha=0.05``.

The steps follow pycocotools' COCOeval, each reading only what the one before produced:

1. evaluate: :mod:`~evaluators.predictions` reads and validates the predictions (formats in
   :mod:`~evaluators.formats`), :mod:`~evaluators.ground_truth` the prepared split,
   :mod:`~evaluators.match` joins them, and :mod:`~evaluators.per_sample` computes the per-sample
   table (IoU, hits, bucket codes from :mod:`~evaluators.buckets`, tags from
   :mod:`llmrg_data.taxonomy`, failure flags);
2. accumulate: :mod:`~evaluators.aggregate` computes metrics, breakdowns and intervals
   (:mod:`~evaluators.intervals`; :mod:`~evaluators.bootstrap` for mean IoU) from that table alone; :mod:`~evaluators.compare` the paired tests;
3. summarize: :mod:`~evaluators.report` assembles the result with its provenance, and
   :mod:`llmrg_data.cli.render` (the CLI) prints it; neither recomputes anything.

Nothing here imports methods/, torch or transformers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from evaluators.compare import Comparison, compare_predictions
    from evaluators.predictions import Predictions, load_predictions
    from evaluators.report import Report, score_predictions
    from llmrg_data.taxonomy import TAXONOMY_VERSION, expression_tags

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
    "expression_tags": "llmrg_data.taxonomy",
    "TAXONOMY_VERSION": "llmrg_data.taxonomy",
}


def __getattr__(name: str) -> Any:
    """Import the public names lazily (``import evaluators`` stays cheap)."""
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'evaluators' has no attribute {name!r}")
