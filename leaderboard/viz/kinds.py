"""Error kinds of the misses, from the scorer's per-sample table and the row's candidates.

    frame["error_kind"] = classify_errors(frame, rule="paper: IoU >= 0.5")

A sample the scorer counts as a hit has no error kind. A miss gets the first kind that applies:

``parse_failure``
    the method gave no usable answer: the prediction row has an ``error`` (parse failure, id out of
    range, backend error, ...), whatever box a fallback produced.
``no_candidate_matched``
    the prediction is one of the row's candidates (its ``object_id`` names one, or its box equals
    one), and no candidate of the row reaches the hit threshold with the target: choosing among
    the candidates could not have scored (the detector or proposal stage missed the target).
``loose_box``
    the right object with a loose box: the chosen candidate is the one flagged ``is_target``, or the
    predicted box still reaches the looser threshold (IoU 0.25, the scorer's Acc@0.25) with the target.
``wrong_object``
    every other miss: the method chose (or drew a box around) another object.

The hit threshold and its comparison (``>=`` for the paper rule, ``>`` for Talk2Car's official
one) come from the scorer's rule string, so the candidates are judged by the same rule as the
predictions. The IoU of the prediction is the scorer's; only the candidates' IoU with the target
is computed here.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

ERROR_KINDS: dict[str, str] = {
    "parse_failure": "Parse failure (no usable answer)",
    "wrong_object": "Wrong object chosen",
    "no_candidate_matched": "No candidate matched the target",
    "loose_box": "Right object, loose box",
}
LOOSE_THRESHOLD = 0.25
_RULE_RE = re.compile(r"IoU\s*(>=|>)\s*([0-9]*\.?[0-9]+|t\b)")
HIT_THRESHOLD = 0.5  # the threshold of the scorer's hit (Acc@0.5) when the rule says "t"
_BOX_TOLERANCE = 1e-3


def parse_rule(rule: str) -> tuple[Callable[[float, float], bool], float]:
    """The comparison and threshold of a scorer rule string (``"paper: IoU >= t"``, ``"official: IoU > 0.5"``).

    ``t`` stands for the hit threshold, 0.5; a bare ``"paper"`` or ``"official"`` is accepted too.
    """
    text = (rule or "").strip()
    if text in ("paper", "official"):
        return (operator.ge if text == "paper" else operator.gt), HIT_THRESHOLD
    match = _RULE_RE.search(text)
    if not match:
        raise InputError(None, f"cannot read the hit rule {rule!r} (expected e.g. 'paper: IoU >= t')")
    compare = operator.ge if match.group(1) == ">=" else operator.gt
    value = match.group(2)
    return compare, HIT_THRESHOLD if value == "t" else float(value)


def as_box(value: Any) -> list[float] | None:
    """A box value from a table cell (list, tuple, numpy array or null) as 4 floats, or ``None``."""
    if value is None:
        return None
    try:
        box = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    if len(box) != 4 or not all(math.isfinite(v) for v in box):
        return None
    return box


def is_missing(value: Any) -> bool:
    """True for ``None``, NaN and empty strings (the ways a table cell says "nothing")."""
    if value is None:
        return True
    if isinstance(value, float) and math.isnan(value):
        return True
    return isinstance(value, str) and not value.strip()


def candidate_list(value: Any) -> list[Mapping[str, Any]]:
    """A row's candidates as a list of mappings (empty for null)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return []
    return [c for c in value if c is not None]


def chosen_candidate(
    candidates: Sequence[Mapping[str, Any]], object_id: Any, pred_box: list[float] | None
) -> Mapping[str, Any] | None:
    """The candidate the prediction chose: named by ``object_id``, else the one whose box equals the prediction."""
    if not is_missing(object_id):
        wanted = str(object_id)
        for candidate in candidates:
            if str(candidate.get("id")) == wanted:
                return candidate
    if pred_box is not None:
        for candidate in candidates:
            box = as_box(candidate.get("box"))
            if box is not None and all(abs(a - b) <= _BOX_TOLERANCE for a, b in zip(box, pred_box)):
                return candidate
    return None


def _iou(a: list[float], b: list[float]) -> float:
    from llmrg_data.boxes import iou_xywh

    return float(iou_xywh([a], [b])[0])


def classify_row(row: Mapping[str, Any], compare: Callable[[float, float], bool], threshold: float) -> str | None:
    """The error kind of one joined sample row (``None`` for a hit or a row without a target)."""
    target = as_box(row.get("target_box"))
    if target is None or bool(row.get("hit")):
        return None
    if not is_missing(row.get("error")):
        return "parse_failure"
    pred_box = as_box(row.get("pred_box"))
    candidates = candidate_list(row.get("candidates"))
    chosen = chosen_candidate(candidates, row.get("object_id"), pred_box) if candidates else None
    if chosen is not None:
        boxes = [as_box(c.get("box")) for c in candidates]
        if not any(box is not None and compare(_iou(box, target), threshold) for box in boxes):
            return "no_candidate_matched"
        if chosen.get("is_target") is True:
            return "loose_box"
    iou = row.get("iou")
    if iou is not None and not (isinstance(iou, float) and math.isnan(iou)) and compare(float(iou), LOOSE_THRESHOLD):
        return "loose_box"
    return "wrong_object"


def classify_errors(frame: pd.DataFrame, rule: str) -> pd.Series:
    """The error kind of every row of a joined samples frame (``None`` for hits), indexed like ``frame``."""
    import pandas as pd

    compare, threshold = parse_rule(rule)
    kinds = [classify_row(row, compare, threshold) for row in frame.to_dict("records")]
    return pd.Series(kinds, index=frame.index, dtype=object, name="error_kind")
