"""Step 3 of 3 (summarize): one predictions file scored into a :class:`Report`, and its outputs.

load (:mod:`~evaluators.predictions`, :mod:`~evaluators.ground_truth`) -> per-sample table
(:mod:`~evaluators.per_sample`) -> aggregate (:mod:`~evaluators.aggregate`) -> this report, which
the renderers (:mod:`llmrg_data.cli.render`, the JSON, the per-sample Parquet) only format.

report = score_predictions("runs/llm-rg.jsonl", "prepared/", split="test")
report.to_dict()["acc@0.5"]          # 0.4405...
report.per_sample                    # pandas DataFrame, one row per scored expression
report.per_sample_table()            # the same as a pyarrow Table
report.write(json_path=..., per_sample_path=...)   # both written atomically, or neither
report.warnings                      # ids not in the data, normalised-looking boxes, ...
report.breakdown("expression_type")  # DataFrame: one row per bucket (acc, ci_low, ci_high, n, frames, ...)
report                               # one line in a notebook; the headline table as HTML (_repr_html_)

score_predictions raises each warning with ``warnings.warn`` (:class:`llmrg_data.errors.ScoreWarning`)
as well, so a notebook shows it.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from evaluators.ground_truth import GroundTruth
from evaluators.params import SCORER_VERSION, ScoreParams, rule_text
from evaluators.per_sample import SampleTable
from evaluators.predictions import Predictions
from llmrg_data.errors import InputError
from llmrg_data.fileio import JSONObject, JSONValue

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

    from evaluators.match import Matched

__all__ = ["SCORER_VERSION", "Report", "score_loaded", "score_predictions"]


@dataclass
class Report:
    """A scored predictions file: the summary dict, the per-sample table and the warnings."""

    summary: JSONObject
    table: SampleTable
    warnings: list[str] = field(default_factory=list)  # every warning, interval_warnings included
    interval_warnings: list[str] = field(default_factory=list)  # intervals from few frames

    def to_dict(self) -> JSONObject:
        """The JSON-ready result (what ``--json`` writes)."""
        return copy.deepcopy(self.summary)

    def per_sample_table(self) -> pa.Table:
        """Per-sample rows as a pyarrow Table (sample_id, iou, hit, tags, buckets, ...)."""
        return self.table.to_arrow()

    @property
    def per_sample(self) -> pd.DataFrame:
        """Per-sample rows as a pandas DataFrame."""
        return self.per_sample_table().to_pandas()

    def write(self, json_path: str | Path | None = None, per_sample_path: str | Path | None = None) -> None:
        """Write the JSON result and/or the per-sample Parquet so that either all of them appear or none
        (temporary files, then renames)."""
        import contextlib
        import json

        import pyarrow.parquet as pq

        from llmrg_data.fileio import atomic_path

        with contextlib.ExitStack() as stack:
            if per_sample_path is not None:
                pq.write_table(
                    self.per_sample_table(), stack.enter_context(atomic_path(per_sample_path)), compression="zstd"
                )
            if json_path is not None:
                text = json.dumps(self.summary, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
                stack.enter_context(atomic_path(json_path)).write_text(text, "utf-8")

    def __repr__(self) -> str:
        """One line: split, n, Acc@0.5 with its interval and the interval's method, rule."""
        from evaluators.notebook import report_line

        return report_line(self.summary)

    def _repr_html_(self) -> str:
        """The headline table (a notebook's display of the report)."""
        from evaluators.notebook import report_html

        return report_html(self.summary)

    @property
    def dimensions(self) -> list[str]:
        """The breakdown dimensions this report has (each a valid argument of :meth:`breakdown`)."""
        return list(cast(JSONObject, self.summary.get("breakdowns", {})))

    def breakdown(self, dimension: str) -> pd.DataFrame:
        """One breakdown as a DataFrame, one row per bucket: numeric ``acc``, ``ci_low``, ``ci_high``
        (fractions), ``n``, ``hits``, ``frames``, ``mean_iou`` and ``small_n``."""
        from evaluators.notebook import breakdown_frame

        return breakdown_frame(self.summary, dimension)


def _looks_normalised(preds: Predictions) -> bool:
    boxes = preds.boxes  # (NaN rows where there is no box: the NaN-ignoring max and min skip them)
    return bool(np.count_nonzero(preds.has_box) >= 5 and np.nanmax(boxes) <= 1.5 and np.nanmin(boxes) >= -1.5)


def _xyxy_reading(preds: Predictions, table: SampleTable) -> tuple[float, float] | None:
    """(mean IoU as given, mean IoU read as [x1, y1, x2, y2]) when xywh boxes look like corners:
    every box has w > x and h > y and the corner reading fits the targets far better. Only a
    warning: the score is always the box format the user gave."""
    from llmrg_data.boxes import iou_xywh

    box, has_box = table.pred_box, table.has_box
    if preds.box_format != "xywh" or np.count_nonzero(has_box) < 20:
        return None
    if not (((box[:, 2] > box[:, 0]) & (box[:, 3] > box[:, 1])) | ~has_box).all():
        return None  # (a real xywh file fails this: some box lies right of or below its own size)
    rows = np.flatnonzero(has_box)
    boxes = box.take(rows, axis=0)
    corners = boxes.copy()
    corners[:, 2:] -= boxes[:, :2]
    as_given, as_corners = float(table.iou[rows].mean()), float(iou_xywh(corners, table.gt.boxes[rows]).mean())
    return (as_given, as_corners) if as_corners > 2 * as_given and as_corners - as_given > 0.1 else None


def score_predictions(
    pred_path: str | Path,
    data_path: str | Path,
    rule: str = "paper",
    box_format: str = "xywh",
    missing_as_wrong: bool = False,
    n_boot: int = 1000,
    seed: int = 0,
    tags_column: str | None = None,
    split: str | None = None,
    dataset: str | None = None,
    taxonomy: str | None = None,
) -> Report:
    """Score a predictions file against a prepared split (a file, or a prepare folder + ``split``).

    ``rule="paper"``: hit when IoU >= 0.5; ``rule="official"``: Talk2Car eval.py (IoU > t).
    ``taxonomy``: the expression-type vocabulary (default: the data's, see
    :func:`llmrg_data.taxonomy.vocabulary_for_dataset`); the bucket edges follow its domain.
    Raises :class:`~llmrg_data.errors.InputError` for any problem in either file (the
    predictions' first).
    """
    from evaluators.ground_truth import read_ground_truth
    from evaluators.predictions import load_predictions
    from llmrg_data.api import resolve_split_path

    params = ScoreParams(rule, box_format, missing_as_wrong, n_boot, seed, tags_column, taxonomy)
    data_file = resolve_split_path(data_path, split, dataset)
    preds = load_predictions(pred_path, box_format=box_format)
    report = score_loaded(preds, read_ground_truth(data_file, tags_column), params)
    warn_all(report.warnings)
    return report


def warn_all(messages: Iterable[str], stacklevel: int = 3) -> None:
    """Raise each message as a :class:`~llmrg_data.errors.ScoreWarning`, so a notebook shows it
    (the CLI prints the same messages itself and ignores these)."""
    import warnings

    from llmrg_data.errors import ScoreWarning

    for message in messages:
        warnings.warn(message, ScoreWarning, stacklevel=stacklevel)


def resolve_params(params: ScoreParams, gt: GroundTruth) -> ScoreParams:
    """``params`` with the vocabulary (``taxonomy``, else the data's) and the bucket domain (else the vocabulary's) filled in; an unknown
    vocabulary raises InputError."""
    import dataclasses

    from llmrg_data.taxonomy.vocabulary import load_vocabulary, vocabulary_for_dataset

    name = params.taxonomy or vocabulary_for_dataset(gt.dataset, gt.meta)
    try:
        vocabulary = load_vocabulary(name)
    except KeyError as error:
        if params.taxonomy:
            raise InputError(None, f"taxonomy=: {error.args[0]}") from None
        raise InputError(gt.path, f"its metadata names an {error.args[0]}") from None
    return dataclasses.replace(params, taxonomy=vocabulary.name, domain=params.domain or vocabulary.domain)


def score_loaded(preds: Predictions, gt: GroundTruth, params: ScoreParams) -> Report:
    """Score already loaded predictions: evaluate (the per-sample table), accumulate, and the report."""
    from evaluators.aggregate import accumulate
    from evaluators.match import match_predictions
    from evaluators.per_sample import per_sample

    params = resolve_params(params, gt)
    matched = match_predictions(preds, gt, missing_as_wrong=params.missing_as_wrong)
    table = per_sample(preds, gt, matched, params)
    summary = accumulate(table, params)
    warnings, run = _run_warnings(preds, gt, table, matched)
    intervals = summary.pop("interval_warnings")
    report = _report(preds, gt, table, matched, summary, warnings + intervals, run, params)
    report.interval_warnings = intervals
    return report


def _run_warnings(
    preds: Predictions, gt: GroundTruth, table: SampleTable, matched: Matched
) -> tuple[list[str], dict[str, Any]]:
    """The report's warnings (data, join, box formats, data hash) and the run metadata."""
    warnings = [*gt.warnings, *matched.warnings]
    if _looks_normalised(preds):
        warnings.append(
            "every predicted box lies within [0, 1.5]: normalised coordinates? The scorer never rescales; "
            "boxes must be pixels [x, y, w, h]"
        )
    corners = _xyxy_reading(preds, table)
    if corners is not None:
        warnings.append(
            f"every predicted box has w > x and h > y, and read as [x1, y1, x2, y2] the boxes would have "
            f"mean IoU {corners[1]:.3f} instead of {corners[0]:.3f}: were they written as xyxy? Pass "
            'box_format="xyxy" if so (this score reads them as [x, y, w, h], as given)'
        )
    run = preds.meta or {}
    data_sha = gt.sha256
    recorded = run.get("data_sha256") if isinstance(run, dict) else None
    recorded_list = recorded if isinstance(recorded, list) else [recorded]  # merged runs list every part's data
    if recorded and data_sha not in recorded_list:
        shown = ", ".join(f"{str(sha)[:12]}..." for sha in recorded_list)
        warnings.append(
            f"the run metadata says the predictions were made on data sha256 {shown} "
            f"but {gt.path.name} has sha256 {data_sha[:12]}..."
        )
    return warnings, run


def _report(
    preds: Predictions,
    gt: GroundTruth,
    table: SampleTable,
    matched: Matched,
    summary: dict[str, Any],
    warnings: list[str],
    run: dict[str, Any],
    params: ScoreParams,
) -> Report:
    """The :class:`Report`: the summary's keys in their documented order, with provenance."""
    from evaluators.params import bucket_edges
    from llmrg_data import __version__
    from llmrg_data.schema import SCHEMA_VERSION

    data_sha = gt.sha256
    ordered: dict[str, Any] = {key: summary[key] for key in ("n", "hits", *params.metrics)}
    ordered["ci95"] = summary["ci95"]
    ordered["rule"] = rule_text(params.rule)
    if "official" in summary:
        ordered["official"] = summary["official"]
    ordered["taxonomy_version"] = f"column:{gt.tags_column}" if gt.tags_column else params.taxonomy
    edges = {name: list(values[0]) for name, values in bucket_edges(str(params.domain)).items()}
    ordered["buckets"] = {"domain": params.domain, "edges": edges}
    ordered["breakdowns"] = summary["breakdowns"]
    ordered["failures"] = {**summary["failures"], "ignored_not_in_data": matched.extra}
    ordered["failures"]["data_rows_without_target"] = gt.dropped_null_targets
    ordered["warnings"] = warnings
    ordered["bootstrap"] = summary["bootstrap"]
    ordered["provenance"] = {
        "predictions_file": str(preds.path),
        "predictions_format": preds.format,
        "predictions_sha256": preds.sha256,
        "box_format": preds.box_format,
        "data_file": str(gt.path),
        "data_sha256": data_sha,
        "dataset": gt.dataset,
        "split": gt.split,
        "schema_version": gt.meta.get("schema_version", SCHEMA_VERSION),
        "toolkit_version": __version__,
        "scorer_version": SCORER_VERSION,
        "run_metadata": preds.meta_source,
    }
    ordered["run"] = run
    return Report(summary=cast(JSONObject, _json_clean(ordered)), table=table, warnings=warnings)


def _json_clean(value: Any) -> JSONValue:
    """NaN/inf -> None, numpy scalars -> Python (so the dict is strict JSON)."""
    if isinstance(value, dict):
        return {k: _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
