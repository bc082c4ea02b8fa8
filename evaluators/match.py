"""The id join of predictions to data rows: missing, extra and wrong-split ids.

    matched = match_predictions(preds, gt, missing_as_wrong=False)
    matched.pred_index      # per data row: index into the predictions, -1 where missing
    matched.warnings        # ids without a prediction (with missing_as_wrong), predictions not in the data

By default a data id without a prediction is an error that says why it may be so: predictions of
a sibling split, or ids that would match with spaces trimmed and case ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from evaluators.ground_truth import GroundTruth
from evaluators.predictions import Predictions
from llmrg_data.arrow import bool_array, integers, one_array
from llmrg_data.errors import InputError

MISSING_ADVICE = "; pass missing_as_wrong=True to score them as misses"  # (the leaderboard says its own)
WRONG_SPLIT_FIX = "Score them with data_path="  # + the sibling split's path (the leaderboard says its own)


@dataclass
class Matched:
    """How predictions line up with the data rows."""

    pred_index: np.ndarray  # per data row: index into the predictions, -1 where missing
    missing: int
    extra: int
    warnings: list[str] = field(default_factory=list)


def _examples(values: list[str], total: int) -> str:
    shown = ", ".join(values[:3])
    return f"{shown}, ..." if total > 3 else shown


def _count_in(values: pa.Array, value_set: pa.Array) -> int:
    import pyarrow.compute as pc

    return int(pc.sum(pc.is_in(values, value_set=value_set)).as_py() or 0)


def match_predictions(preds: Predictions, gt: GroundTruth, missing_as_wrong: bool = False) -> Matched:
    """Join predictions to data rows by sample_id (ids are unique on both sides); raise InputError
    when data ids have no prediction, unless ``missing_as_wrong``."""
    import pyarrow.compute as pc

    n = len(gt)
    if len(preds) == n and pc.all(pc.equal(gt.sample_ids, preds.sample_ids)).as_py():  # the data's own order
        return Matched(pred_index=np.arange(n, dtype=np.int64), missing=0, extra=0)
    pred_index = integers(pc.index_in(gt.sample_ids, value_set=preds.sample_ids), fill=-1)
    present = pred_index >= 0
    missing = int((~present).sum())
    in_data = np.zeros(len(preds), dtype=bool)
    in_data[pred_index[present]] = True
    extra = int((~in_data).sum())
    where = _where(gt)
    warnings: list[str] = []
    if missing and not missing_as_wrong:
        ids = gt.sample_ids.filter(bool_array(~present)).slice(0, 3).to_pylist()
        overlap = int(in_data.sum())
        hint = _split_hint(preds, gt, overlap) or _id_format_hint(preds, gt, overlap)
        advice = MISSING_ADVICE if overlap and not hint else ""
        raise InputError(
            preds.path,
            f"{missing:,} of the {n:,} sample ids in {where} have no prediction "
            f"(e.g. {_examples(ids, missing)}){hint}{advice}",
        )
    if missing:
        warnings.append(f"{missing:,} of {n:,} sample ids in {where} have no prediction: scored as misses")
    if extra:
        ids = preds.sample_ids.filter(bool_array(~in_data)).slice(0, 3).to_pylist()
        warnings.append(
            f"{extra:,} of {len(preds):,} predictions have sample ids not in {where} and are ignored "
            f"(e.g. {_examples(ids, extra)})"
        )
    return Matched(pred_index=pred_index, missing=missing, extra=extra, warnings=warnings)


def _where(gt: GroundTruth) -> str:
    parts = [p for p in (gt.dataset, gt.split) if p]
    label = " ".join(parts) if parts else gt.path.name
    return f"the data ({label}, {gt.path.name})"


def _id_format_hint(preds: Predictions, gt: GroundTruth, overlap: int) -> str:
    """Say so when more ids would match with spaces trimmed and case ignored (a formatting slip)."""
    import pyarrow.compute as pc

    def normal(ids: pa.Array) -> pa.Array:
        return pc.utf8_lower(pc.utf8_trim_whitespace(ids))

    count = _count_in(normal(preds.sample_ids), normal(gt.sample_ids))
    if count <= overlap:
        return ""
    return (
        f"; {count:,} of the {len(preds):,} prediction ids would match with spaces trimmed and case "
        "ignored: sample ids must match the data's exactly"
    )


def _split_hint(preds: Predictions, gt: GroundTruth, overlap: int) -> str:
    """Say which sibling split the predictions belong to when they do not fit this one."""
    import pyarrow.parquet as pq

    from llmrg_data.schema import provenance_in

    best: tuple[int, str, Path] | None = None
    for name, path in gt.other_splits.items():
        try:
            if provenance_in(pq.read_metadata(path).metadata).get("schema_version") is None:
                continue  # a Parquet file beside the data that is not a prepared split (predictions, ...)
            ids = one_array(pq.ParquetFile(path).read(columns=["sample_id"]).column("sample_id"))
        except (pa.ArrowException, OSError, KeyError, ValueError):
            continue
        count = _count_in(preds.sample_ids, ids)
        if count > overlap and (best is None or count > best[0]):
            best = (count, name, path)
    if best is not None:
        return (
            f"; {best[0]:,} of the {len(preds):,} predictions are sample ids of split {best[1]!r} "
            f"({best[1]}.parquet beside it) and only {overlap:,} of this one: wrong split? "
            f"{WRONG_SPLIT_FIX}{best[2]}"
        )
    if overlap == 0:
        return f"; none of the {len(preds):,} prediction ids is in this data: predictions for another split or dataset?"
    return ""
