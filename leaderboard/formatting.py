"""How numbers and names are written in every output: one precision per column, datasets as their authors
write them, rules in short.

    column_digits([(67.91, True), (71.0, True)])   # 2: a column prints every value with the most any needs
    format_value(71.0, reported=True, digits=2)    # "71.00"
    format_value(0.3651, digits=3)                 # "0.365" (mean IoU is a fraction, as the terminal prints it)
    dataset_name("talk2car")                       # "Talk2Car"
    short_rule("official: IoU > t")                # "IoU > 0.5"
"""

from __future__ import annotations

import re
from typing import Any

METRICS = ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
METRIC_LABELS = {
    "acc@0.5": "Acc@0.5",
    "acc@0.25": "Acc@0.25",
    "acc@0.75": "Acc@0.75",
    "acc@[0.5:0.95]": "Acc@[.5:.95]",
    "mean_iou": "mean IoU",
}
# Dataset names as their authors write them (captions, headings); other names are shown as they are.
DATASET_NAMES = {"talk2car": "Talk2Car", "talk2car-nuscenes": "Talk2Car on nuScenes", "robot": "Robot capture"}
FRACTION_METRICS = ("mean_iou",)  # shown as fractions, 3 decimals
BREAKDOWN_DIMENSIONS = ("expression_type", "data_tags", "category")  # data_tags: only where the data has its own
DIMENSION_LABELS = {
    "expression_type": "expression type",
    "data_tags": "the data's own expression tags",
    "category": "category",
    "distance": "distance",
    "size": "box size",
    "length": "expression length",
    "same_category_candidates": "same-category candidates",
}


def percent(value: Any) -> float | None:
    """A scorer fraction as a percentage, ``None`` for missing values."""
    return None if value is None else 100.0 * float(value)


def dataset_name(dataset: str) -> str:
    """``talk2car`` -> ``Talk2Car``: a dataset's name as its authors write it."""
    return DATASET_NAMES.get(dataset, dataset)


def published_digits(value: float) -> int:
    """The decimals a published value was printed with (71.0 -> 1, 33.71 -> 2), at most 4."""
    text = repr(round(float(value), 4))
    return len(text.split(".", 1)[1]) if "." in text and "e" not in text else 0


def value_digits(value: float | None, reported: bool, metric: str = "acc@0.5") -> int:
    """The decimals one value needs: 2 for re-scored percentages, 3 for fractions, as published for reported ones."""
    if metric in FRACTION_METRICS:
        return 3
    if value is None:
        return 0
    return max(1, published_digits(value)) if reported else 2


def column_digits(values: list[tuple[float | None, bool]], metric: str = "acc@0.5") -> int:
    """One precision for a column of ``(value, reported)`` pairs: the most any of its values needs (default 2)."""
    digits = [value_digits(v, r, metric) for v, r in values if v is not None]
    return max(digits) if digits else 2


def format_value(value: float | None, reported: bool = False, digits: int | None = None) -> str:
    """A value with ``digits`` decimals (a column's, :func:`column_digits`); alone: its own precision."""
    if value is None:
        return "—"
    return f"{value:.{value_digits(value, reported) if digits is None else digits}f}"


def short_rule(rule: str, threshold: float = 0.5) -> str:
    """``official: IoU > t`` -> ``IoU > 0.5`` (the scorer's ``t`` at ``threshold``); other text unchanged."""
    text = rule.split(":", 1)[1].strip() if ":" in rule else rule
    return re.sub(r"\bt\b", f"{threshold:g}", text) if re.fullmatch(r"IoU [<>]=? t", text) else text
