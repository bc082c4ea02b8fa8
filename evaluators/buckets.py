"""The breakdown dimensions: one registry entry per dimension (adding one is one entry).

    for dim in DIMENSIONS:
        found = dim.buckets(gt, params)    # None: the data has nothing of the kind
        codes, labels = found              # int per row, an index into labels (multi-label: into tag sets)

Each dimension names its breakdown key, its per-sample column of labels and a function of the
ground truth and the (resolved) parameters that gives per row an index into its labels: a numeric
value binned by the edges of :func:`evaluators.params.bucket_edges` in the parameters' domain
(``unknown`` where the value is NaN or negative), codes computed directly (the target's category
group: the capture's own groups when its metadata has them), or, for a ``multi_label``
dimension, an index into the distinct tag sets (an expression counts in each of its tags'
buckets): the taxonomy's expression types, and the data's own tags where it carries them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from evaluators.ground_truth import GroundTruth
from evaluators.params import ScoreParams, bucket_edges
from llmrg_data.arrow import integers, string_array

Found = tuple[np.ndarray, tuple[str, ...]] | tuple[np.ndarray, list[tuple[str, ...]]] | None
NONE = "(none)"  # the tag set of a row without tags
SEPARATOR = "\x1f"  # joins a row's tags into one string (a control character no tag holds)


@dataclass(frozen=True)
class Dimension:
    """One breakdown dimension."""

    name: str  # the key under ``breakdowns``
    column: str  # the per-sample column of its labels
    buckets: Callable[[GroundTruth, ScoreParams], Found]
    multi_label: bool = False  # buckets gives (index per row into tag sets, the sets)


def per_text(texts: pa.Array, function: Callable[[str], object]) -> tuple[list[object], np.ndarray]:
    """``function`` of each distinct text, and per row the index of its text's value."""
    import pyarrow.compute as pc

    encoded = texts if pa.types.is_dictionary(texts.type) else pc.dictionary_encode(texts)
    values = [function(text) for text in encoded.dictionary.to_pylist()]
    return values, integers(encoded.indices, fill=0)


def word_counts(gt: GroundTruth) -> np.ndarray:
    """Words per expression (whitespace-separated), counted once per distinct text."""
    counts, rows = per_text(gt.expressions, lambda text: len(text.split()))
    return np.array(counts or [0], dtype=np.int64)[rows]


def target_area(gt: GroundTruth) -> np.ndarray:
    """The target box's area ``w * h`` in pixels."""
    return gt.boxes[:, 2] * gt.boxes[:, 3]


def binned(name: str, value: Callable[[GroundTruth], np.ndarray]) -> Callable[[GroundTruth, ScoreParams], Found]:
    """A dimension's codes: ``value`` binned by the edges of dimension ``name`` in the parameters' domain."""

    def codes(gt: GroundTruth, params: ScoreParams) -> Found:
        edges, labels = bucket_edges(params.domain or "driving")[name]
        values = np.asarray(value(gt), dtype=np.float64)
        out = np.digitize(values, edges).astype(np.int8)
        if len(labels) > len(edges) + 1:  # a last "unknown" label
            out[np.isnan(values) | (values < 0)] = len(labels) - 1
        return out, labels

    return codes


def category_codes(gt: GroundTruth, params: ScoreParams | None = None) -> tuple[np.ndarray, tuple[str, ...]]:
    """The target's category group: the capture's own groups (metadata ``category_groups``), else
    the shared vocabulary's (:data:`llmrg_data.categories.BREAKDOWN_GROUPS`)."""
    from llmrg_data.categories import group_codes

    return group_codes(gt.categories, gt.category_groups)


def expression_tags_of(gt: GroundTruth, params: ScoreParams | None = None) -> Found:
    """Per row: an index into the distinct tag sets, and those sets (from the data's tags column
    when asked; else the types prepare stored when they are of the parameters' vocabulary; else
    from :func:`llmrg_data.taxonomy.expression_tags` in that vocabulary, once per distinct text)."""
    sets: dict[tuple[str, ...], int] = {}
    if gt.tags is not None:
        return np.array([sets.setdefault(tuple(t), len(sets)) for t in gt.tags], dtype=np.int64), list(sets)
    taxonomy = params.taxonomy if params else None
    if gt.expression_types is not None and gt.expression_types_vocabulary == taxonomy:
        return stored_tag_sets(gt.expression_types)  # tagged by prepare in this vocabulary: not again
    from llmrg_data.taxonomy import expression_tags

    per_set, rows = per_text(gt.expressions, lambda t: sets.setdefault(tuple(expression_tags(t, taxonomy)), len(sets)))
    return np.array(per_set or [0], dtype=np.int64)[rows], list(sets)


def stored_tag_sets(types: pa.Array) -> tuple[np.ndarray, list[tuple[str, ...]]]:
    """Per row an index into the distinct tag sets of a ``list<string>`` column, and those sets
    (vectorised: each row's tags joined, the joined strings dictionary-encoded)."""
    import pyarrow.compute as pc

    separator = string_array([SEPARATOR])[0]  # (a Python str here would make pyarrow import pandas)
    joined = pc.dictionary_encode(pc.binary_join(types, separator))
    sets = [tuple(text.split(SEPARATOR)) if text else () for text in joined.dictionary.to_pylist()]
    return integers(joined.indices, fill=0), sets


def data_tags_of(gt: GroundTruth, params: ScoreParams | None = None) -> Found:
    """Per row an index into the distinct tag sets of the data's own ``expression_tags`` (robot
    captures may tag their expressions; rows without tags form the ``(none)`` set), and those sets;
    None when the data has none, or they already are the expression types (``tags_column``)."""
    if gt.data_tags is None or gt.tags_column == "expression_tags":
        return None
    sets: dict[tuple[str, ...], int] = {}
    codes = [sets.setdefault(tuple(dict.fromkeys(tags)) if tags else (NONE,), len(sets)) for tags in gt.data_tags]
    return np.array(codes, dtype=np.int64), list(sets)


DIMENSIONS = (
    Dimension("expression_type", "tags", expression_tags_of, multi_label=True),
    Dimension("data_tags", "data_tags", data_tags_of, multi_label=True),
    Dimension("category", "category_group", category_codes),
    Dimension("distance", "distance_bucket", binned("distance", lambda gt: gt.distance)),
    Dimension("size", "size_bucket", binned("size", target_area)),
    Dimension("length", "length_bucket", binned("length", word_counts)),
    Dimension(
        "same_category_candidates",
        "same_category_bucket",
        binned("same_category_candidates", lambda gt: gt.same_category),
    ),
)
