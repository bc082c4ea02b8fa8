"""The breakdown dimensions: one registry entry per dimension (adding one is one entry).

    for dim in DIMENSIONS:
        codes = dim.codes(gt)            # int per row, an index into dim.labels
    tag_codes, tag_sets = expression_tags_of(gt)   # expression types (multi-label)

Each dimension names its breakdown key, its per-sample column of labels, the labels, and a
function of the ground truth: a numeric value binned by the edges of
:data:`evaluators.params.BUCKET_EDGES` (``unknown`` where the value is NaN or negative), or codes
computed directly (the target's category group).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from evaluators.ground_truth import GroundTruth
from evaluators.params import BUCKET_EDGES
from llmrg_data.arrow import integers


@dataclass(frozen=True)
class Dimension:
    """One breakdown dimension."""

    name: str  # the key under ``breakdowns``
    column: str  # the per-sample column of its labels
    labels: tuple[str, ...]
    codes: Callable[[GroundTruth], np.ndarray]


def word_counts(gt: GroundTruth) -> np.ndarray:
    """Words per expression (whitespace-separated), counted once per distinct text."""

    encoded = _encoded(gt.expressions)
    counts = np.array([len(text.split()) for text in encoded.dictionary.to_pylist()] or [0], dtype=np.int64)
    return counts[integers(encoded.indices, fill=0)]


def _encoded(texts: pa.Array) -> pa.DictionaryArray:
    import pyarrow.compute as pc

    return texts if pa.types.is_dictionary(texts.type) else pc.dictionary_encode(texts)


def target_area(gt: GroundTruth) -> np.ndarray:
    """The target box's area ``w * h`` in pixels."""
    return gt.boxes[:, 2] * gt.boxes[:, 3]


def _binned(name: str, value: Callable[[GroundTruth], np.ndarray]) -> Callable[[GroundTruth], np.ndarray]:
    edges, labels = BUCKET_EDGES[name]

    def codes(gt: GroundTruth) -> np.ndarray:
        values = np.asarray(value(gt), dtype=np.float64)
        out = np.digitize(values, edges).astype(np.int8)
        if len(labels) > len(edges) + 1:  # a last "unknown" label
            out[np.isnan(values) | (values < 0)] = len(labels) - 1
        return out

    return codes


def _category_codes(gt: GroundTruth) -> np.ndarray:
    from llmrg_data.categories import group_codes

    return group_codes(gt.categories)


def _dimensions() -> tuple[Dimension, ...]:
    from llmrg_data.categories import BREAKDOWN_GROUPS

    def binned(name: str, column: str, value: Callable[[GroundTruth], np.ndarray]) -> Dimension:
        return Dimension(name, column, BUCKET_EDGES[name][1], _binned(name, value))

    return (
        Dimension("category", "category_group", BREAKDOWN_GROUPS, _category_codes),
        binned("distance", "distance_bucket", lambda gt: gt.distance),
        binned("size", "size_bucket", target_area),
        binned("length", "length_bucket", word_counts),
        binned("same_category_candidates", "same_category_bucket", lambda gt: gt.same_category),
    )


DIMENSIONS = _dimensions()


def expression_tags_of(gt: GroundTruth) -> tuple[np.ndarray, list[tuple[str, ...]]]:
    """Per row: an index into the distinct tag sets, and those sets (from the data's tags column
    when asked, else from :func:`evaluators.taxonomy.expression_tags`, once per distinct text)."""

    from evaluators.taxonomy import expression_tags

    sets: dict[tuple[str, ...], int] = {}
    if gt.tags is not None:
        return np.array([sets.setdefault(tuple(t), len(sets)) for t in gt.tags], dtype=np.int64), list(sets)
    encoded = _encoded(gt.expressions)
    texts = encoded.dictionary.to_pylist()
    per_text = np.array([sets.setdefault(tuple(expression_tags(t)), len(sets)) for t in texts], dtype=np.int64)
    indices = integers(encoded.indices, fill=0)
    return (per_text[indices] if len(texts) else np.zeros(len(indices), dtype=np.int64)), list(sets)
