"""Breakdowns the prepared data defines itself: its own expression tags and its own category groups.

    data_tags_of(gt)            # (codes, tag sets) of the data's expression_tags column, or None
    data_category_groups(gt)    # (codes, labels) from the metadata's category_groups, or None

``gt`` is the scorer's ground truth: anything with ``path`` (the prepared Parquet file),
``meta`` (its llmrg_data metadata) and ``sample_ids`` (the scored rows, in order; rows without a
target box are already left out). Both return None when the data carries nothing of the kind, so
a breakdown registry shows them only where they mean something, without an option:

- robot captures may give each expression tags (``"tags": ["colour"]`` in expressions.jsonl,
  stored as ``expression_tags``): :func:`data_tags_of` has the same shape as the computed
  expression types (an index per row into the distinct tag sets), so the report can show the
  data's tags and the taxonomy's side by side, each in its own breakdown. Rows without tags
  form the ``(none)`` set, as with ``--tags-column``.
- the robot loader stores ``category_groups`` {COCO category name: group} in the metadata (the
  capture's own categories, or a mapping): :func:`data_category_groups` codes each row's
  ``target_category`` into the sorted group names plus ``unknown``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

NONE = "(none)"
UNKNOWN = "unknown"


def _sample_ids(gt: Any) -> list[str]:
    ids = gt.sample_ids
    return ids.to_pylist() if hasattr(ids, "to_pylist") else list(ids)


def data_tags_of(gt: Any) -> tuple[np.ndarray, list[tuple[str, ...]]] | None:
    """Per scored row an index into the distinct tag sets of the data's ``expression_tags``
    column, and those sets; None when the file has no such column or no row carries tags."""
    import pyarrow.parquet as pq

    with pq.ParquetFile(gt.path) as handle:  # (not pq.read_table: it imports pyarrow.dataset and pandas)
        if "expression_tags" not in handle.schema_arrow.names:
            return None
        column = handle.read(columns=["expression_tags"]).column("expression_tags")
        if column.null_count == len(column):  # (the ids are read only where some row has tags)
            return None
        ids = handle.read(columns=["sample_id"]).column("sample_id")
    by_id = dict(zip(ids.to_pylist(), column.to_pylist()))
    sets: dict[tuple[str, ...], int] = {}
    codes = np.empty(len(gt.sample_ids), dtype=np.int64)
    for row, sample_id in enumerate(_sample_ids(gt)):
        tags = by_id.get(sample_id)
        codes[row] = sets.setdefault(tuple(dict.fromkeys(tags)) if tags else (NONE,), len(sets))
    return codes, list(sets)


def data_category_groups(gt: Any, categories: Any = None) -> tuple[np.ndarray, tuple[str, ...]] | None:
    """Codes per scored row into (sorted groups..., ``unknown``) from the metadata's
    ``category_groups``, or None when the metadata has none. ``categories``: the rows'
    ``target_category`` values (default ``gt.categories``)."""
    return category_groups_in(gt.meta, gt.categories if categories is None else categories)


def category_groups_in(meta: Any, values: Any) -> tuple[np.ndarray, tuple[str, ...]] | None:
    """Codes of category names ``values`` into the groups of the metadata's ``category_groups``
    (sorted, plus ``unknown``), or None when the metadata has none."""
    groups = (meta or {}).get("category_groups")
    if not isinstance(groups, dict) or not groups:
        return None
    labels = (*sorted(set(groups.values())), UNKNOWN)
    index = {name: labels.index(group) for name, group in groups.items()}
    values = values.to_pylist() if hasattr(values, "to_pylist") else list(values)
    codes = np.array([index.get(v, len(labels) - 1) for v in values], dtype=np.int64)
    return codes, labels
