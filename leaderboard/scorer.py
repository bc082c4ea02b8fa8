"""The leaderboard's only door to the scorer (``evaluators``): scoring, paired comparisons, versions.

    report = score(pred_path, data_path, config)       # report.to_dict() of evaluators.score_predictions
    cmp = compare({"id-a": path_a, "id-b": path_b}, data_path, config)
    cmp["comparison"]                                  # compare_predictions(...).to_dict() on the whole split
    cmp["breakdowns"]["expression_type"]["spatial"]    # the same comparison on the split's spatial expressions
    current_versions()                                 # {"scorer_version", "taxonomy_version", "toolkit_version"}

Per-bucket comparisons (for the underline in the breakdown tables) are the scorer's own
``compare_predictions`` run on the split's rows of one bucket: the bucket of each row (its
expression-type tags, its category group) comes from the scorer's per-sample table, and the rows
are written to a temporary Parquet file with the split's metadata.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from leaderboard.board import BoardConfig

BUCKET_DIMENSIONS = {"expression_type": "tags", "category": "category_group"}
PAIR_KEYS = ("a", "b", "acc_a", "acc_b", "diff", "p_value", "p_holm", "tied", "n", "a_only", "b_only")


def score(predictions: Path, data: Path, config: BoardConfig) -> dict[str, Any]:
    """Score one predictions file on one prepared split under the board's rule; bad input raises InputError."""
    from evaluators import score_predictions

    report = score_predictions(predictions, data, rule=config.rule, n_boot=config.n_boot, seed=config.seed)
    return report.to_dict()


def _bucket_rows(per_sample: Any) -> dict[str, dict[str, list[int]]]:
    """Row positions of each bucket, per dimension, from the scorer's per-sample DataFrame."""
    out: dict[str, dict[str, list[int]]] = {}
    for dimension, column in BUCKET_DIMENSIONS.items():
        if column not in per_sample.columns:
            continue
        buckets: dict[str, list[int]] = {}
        for position, value in enumerate(per_sample[column].tolist()):
            labels = list(value) if column == "tags" and value is not None else [value]
            for label in labels:
                if label is not None:
                    buckets.setdefault(str(label), []).append(position)
        out[dimension] = buckets
    return out


def compare(paths: Mapping[str, Path], data: Path, config: BoardConfig, buckets: bool = True) -> dict[str, Any]:
    """The scorer's paired comparisons of every pair of ``paths`` on ``data`` (and on each bucket's rows)."""
    from evaluators import compare_predictions
    from llmrg_data.schema import read_table, write_table

    result = compare_predictions(dict(paths), data, n_boot=config.n_boot, seed=config.seed, rule=config.rule)
    out: dict[str, Any] = {"comparison": result.to_dict(), "breakdowns": {}}
    if not buckets or not result.reports:
        return out
    first = next(iter(result.reports.values()))
    per_sample = first.per_sample
    rows = _bucket_rows(per_sample)
    if not rows:
        return out
    table, meta = read_table(data)
    position = {sample_id: index for index, sample_id in enumerate(table.column("sample_id").to_pylist())}
    order = [position[sample_id] for sample_id in per_sample["sample_id"].tolist()]
    with tempfile.TemporaryDirectory(prefix="leaderboard-buckets-") as tmp:
        for dimension, members in rows.items():
            per_bucket: dict[str, Any] = {}
            for index, (bucket, sample_rows) in enumerate(sorted(members.items())):
                subset = table.take([order[row] for row in sample_rows])
                path = Path(tmp) / f"{dimension}-{index}" / data.name
                write_table(subset, path, meta)
                bucket_result = compare_predictions(
                    dict(paths), path, n_boot=config.n_boot, seed=config.seed, rule=config.rule
                ).to_dict()
                per_bucket[bucket] = {
                    "n": bucket_result.get("n"),
                    "pairs": [{k: pair.get(k) for k in PAIR_KEYS} for pair in bucket_result.get("pairs", [])],
                    "tied_groups": bucket_result.get("tied_groups", []),
                }
            out["breakdowns"][dimension] = per_bucket
    return out


def current_versions() -> dict[str, str]:
    """The versions a stored result must match to be current."""
    from evaluators.report import SCORER_VERSION
    from evaluators.taxonomy import TAXONOMY_VERSION
    from llmrg_data import __version__

    return {"scorer_version": SCORER_VERSION, "taxonomy_version": TAXONOMY_VERSION, "toolkit_version": __version__}
