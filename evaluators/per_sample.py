"""Step 1 of 3 (evaluate): the per-sample table, one row per scored expression.

    table = per_sample(preds, gt, matched, params)   # SampleTable of numpy arrays, data order
    table.hit, table.iou, table.hits_at(0.75), table.codes["distance"], table.to_arrow()

This is where Acc@t is decided: ``hits`` holds, per row, IoU >= t under the paper rule (IoU > t
under ``official``, with the ground truth truncated to integers as eval.py does) at every
threshold of :attr:`evaluators.params.ScoreParams.threshold_columns`, and ``hit`` is its column
at the headline threshold (0.5). IoU is
:func:`llmrg_data.boxes.iou_xywh` (eval.py's arithmetic). A missing prediction (with
``missing_as_wrong``) or a null box (with an ``error``) has IoU 0. Each row also carries its bucket code in every dimension of
:data:`evaluators.buckets.DIMENSIONS`, its expression-type tags and its failure flags.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from evaluators.buckets import DIMENSIONS, target_area, word_counts
from evaluators.ground_truth import GroundTruth
from evaluators.match import Matched
from evaluators.params import ScoreParams, hits_at
from evaluators.predictions import Predictions
from llmrg_data.arrow import bool_array, box_array, float_array, int_array, string_array

FIELD_TYPES = {"error": pa.string(), "fallback": pa.string(), "object_id": pa.string(), "score": pa.float64()}
FIELD_TYPES |= {"raw_output": pa.string(), "reasoning": pa.string()}


@dataclass
class SampleTable:
    """Step 1's output: per-sample arrays, all of length n (data order)."""

    rule: str
    gt: GroundTruth
    iou: np.ndarray
    hit: np.ndarray  # each row's hit at the headline threshold (Acc@0.5)
    thresholds: tuple[float, ...]  # the columns of ``hits`` (params.threshold_columns)
    hits: np.ndarray  # (n, len(thresholds)) bool: the row's hit at each threshold
    has_prediction: np.ndarray
    has_box: np.ndarray
    pred_box: np.ndarray  # NaN rows where there is no box
    outside_image: np.ndarray
    fully_outside: np.ndarray
    codes: dict[str, np.ndarray]  # dimension -> per row an index into its labels (multi-label: its tag sets)
    labels: dict[str, Any]  # dimension -> its labels (multi-label: its distinct tag sets), in this data
    fields: dict[str, pa.Array] = field(default_factory=dict)  # error, fallback, score, ... (null where absent)
    params: ScoreParams = field(default_factory=ScoreParams)  # resolved: taxonomy and domain set

    def __len__(self) -> int:
        return len(self.iou)

    def hits_at(self, threshold: float) -> np.ndarray:
        """Each row's hit at ``threshold`` (one of :attr:`thresholds`, looked up by value)."""
        column = ScoreParams.column(threshold, self.thresholds)
        if column is None:
            raise KeyError(f"no hits at IoU threshold {threshold:g} (computed at {self.thresholds})")
        return self.hits[:, column]

    def _column(self, name: str) -> pa.Array:
        """A dimension's labels per row: a string per row, or a list of tags (multi-label)."""
        import pyarrow.compute as pc

        codes, labels = self.codes[name], self.labels[name]
        if not next(d.multi_label for d in DIMENSIONS if d.name == name):
            return pc.take(string_array(list(labels)), int_array(codes))
        set_sizes = np.array([len(tags) for tags in labels], dtype=np.int64)
        set_starts = np.concatenate([[0], np.cumsum(set_sizes)])[:-1]
        sizes = set_sizes[codes]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
        flat = np.repeat(set_starts[codes] - offsets[:-1], sizes) + np.arange(offsets[-1])  # row i's k-th tag
        values = pc.take(string_array([tag for tags in labels for tag in tags]), int_array(flat))
        return pa.ListArray.from_arrays(int_array(offsets).cast(pa.int32()), values)

    def to_arrow(self) -> pa.Table:
        """The per-sample table as pyarrow (what ``--per-sample`` writes)."""
        gt, n = self.gt, len(self)
        buckets = {d.column: self._column(d.name) for d in DIMENSIONS if d.name in self.codes}
        same, distance = gt.same_category, gt.distance
        columns: dict[str, Any] = {  # each dimension's value beside its labels; a new dimension's labels go last
            "sample_id": gt.sample_ids,
            "frame_id": gt.frame_ids,
            "expression": _plain(gt.expressions),
            "iou": float_array(self.iou),
            "hit": bool_array(self.hit),
            "pred_box": box_array(np.nan_to_num(self.pred_box), self.has_box),
            "target_box": box_array(gt.boxes),
            "has_prediction": bool_array(self.has_prediction),
            "outside_image": bool_array(self.outside_image),
            "tags": buckets.pop("tags"),
            **({"data_tags": buckets.pop("data_tags")} if "data_tags" in buckets else {}),
            "target_category": _plain(gt.categories),
            "category_group": buckets.pop("category_group"),
            "distance": float_array(np.nan_to_num(distance), ~np.isnan(distance)),
            "distance_bucket": buckets.pop("distance_bucket"),
            "area": float_array(target_area(gt)),
            "size_bucket": buckets.pop("size_bucket"),
            "n_words": int_array(word_counts(gt)),
            "length_bucket": buckets.pop("length_bucket"),
            "same_category_candidates": int_array(np.maximum(same, 0), same >= 0),
            "same_category_bucket": buckets.pop("same_category_bucket"),
            **buckets,
        }
        for name, kind in FIELD_TYPES.items():
            columns[name] = self.fields.get(name, pa.nulls(n, kind))
        return pa.table(columns)


def _plain(array: pa.Array) -> pa.Array:
    """A dictionary-encoded string array as plain strings."""
    return array.dictionary_decode() if pa.types.is_dictionary(array.type) else array


def _outside(boxes: np.ndarray, has_box: np.ndarray, gt: GroundTruth) -> tuple[np.ndarray, np.ndarray]:
    """Boxes partly outside the image, and wholly outside it (``boxes``: finite in every row)."""
    from llmrg_data.boxes import outside_image_xywh

    x, y, w, h = boxes.T
    fully = (x >= gt.width) | (y >= gt.height) | (x + w <= 0) | (y + h <= 0)
    partly = outside_image_xywh(boxes, gt.width, gt.height)
    return partly & has_box, fully & has_box


def per_sample(preds: Predictions, gt: GroundTruth, matched: Matched, params: ScoreParams) -> SampleTable:
    """IoU, hits, buckets, tags and failure flags of every data row (see the module docstring)."""
    import pyarrow.compute as pc

    from llmrg_data.boxes import iou_xywh

    index = matched.pred_index
    has_prediction = index >= 0
    safe = np.where(has_prediction, index, 0)
    has_box = preds.has_box[safe] & has_prediction
    pred_box = preds.boxes.take(safe, axis=0)  # (a row gather: several times faster than boxes[safe])
    pred_box[~has_box] = np.nan
    target = np.trunc(gt.boxes) if params.rule == "official" else gt.boxes
    # IoU and the outside-image flags want a finite box in every row: any one where there is none
    finite = pred_box if has_box.all() else np.where(has_box[:, None], pred_box, (-2.0, -2.0, 1.0, 1.0))
    iou = iou_xywh(finite, target)
    iou[~has_box] = 0.0
    thresholds = params.threshold_columns
    hits = np.empty((len(iou), len(thresholds)), dtype=bool)  # whether each row's IoU reaches each threshold
    for column, threshold in enumerate(thresholds):
        hits[:, column] = hits_at(iou, threshold, params.rule)
    outside, fully = _outside(finite, has_box, gt)
    take = int_array(safe, valid=has_prediction)
    fields = {name: pc.take(array, take) for name, array in preds.fields.items()}
    found: dict[str, tuple[np.ndarray, Any]] = {}  # dimension -> (codes, labels), where the data has it
    for dimension in DIMENSIONS:
        value = dimension.buckets(gt, params)
        if value is not None:
            found[dimension.name] = value
    return SampleTable(
        rule=params.rule,
        gt=gt,
        iou=iou,
        hit=hits[:, params.column(params.headline_threshold, thresholds)],
        thresholds=thresholds,
        hits=hits,
        has_prediction=has_prediction,
        has_box=has_box,
        pred_box=pred_box,
        outside_image=outside,
        fully_outside=fully,
        codes={name: value[0] for name, value in found.items()},
        labels={name: value[1] for name, value in found.items()},
        fields=fields,
        params=params,
    )
