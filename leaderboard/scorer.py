"""The leaderboard's only door to the scorer (``evaluators``): scoring, paired comparisons, versions.

    report = score(pred_path, data_path, config)       # report.to_dict() of evaluators.score_predictions
    cmp = compare({"id-a": path_a, "id-b": path_b}, data_path, config)
    cmp["comparison"]                                  # compare_predictions(...).to_dict() on the whole split
    cmp["breakdowns"]["expression_type"]["spatial"]    # the same comparison on the split's spatial expressions
    current_versions()                                 # {"scorer_version", "taxonomy_version", "toolkit_version"}

Per-bucket comparisons (for the underline in the breakdown tables) are the scorer's paired tests
(``evaluators.compare.paired_tests``) on the per-sample hits of one bucket's rows, kept in memory:
the bucket of each row (its expression-type tags, its category group) comes from the scorer's
per-sample table.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.board import BoardConfig

PAIR_KEYS = ("a", "b", "acc_a", "acc_b", "diff", "p_value", "p_holm", "tied", "n", "a_only", "b_only")


def score(predictions: Path, data: Path, config: BoardConfig) -> dict[str, Any]:
    """Score one predictions file on one prepared split under the board's rule; bad input raises InputError."""
    from evaluators import score_predictions

    report = score_predictions(predictions, data, rule=config.rule, n_boot=config.n_boot, seed=config.seed)
    return report.to_dict()


def _bucket_rows(table: Any) -> dict[str, dict[str, np.ndarray]]:
    """Rows of each bucket, per dimension, as masks, from the scorer's per-sample table
    (expression types from each row's tags, categories from its category group)."""
    from evaluators.buckets import DIMENSIONS

    tags = sorted({tag for tags in table.tag_sets for tag in tags})
    carried = {tag: np.array([tag in tags for tags in table.tag_sets])[table.tag_codes] for tag in tags}
    codes = table.codes["category"]
    labels = next(d.labels for d in DIMENSIONS if d.name == "category")
    categories = {labels[code]: codes == code for code in sorted(set(codes.tolist()))}
    return {"expression_type": carried, "category": dict(sorted(categories.items()))}


def compare(paths: Mapping[str, Path], data: Path, config: BoardConfig, buckets: bool = True) -> dict[str, Any]:
    """The scorer's paired comparisons of every pair of ``paths`` on ``data`` (and on each bucket's rows)."""
    from evaluators import compare_predictions
    from evaluators.compare import paired_tests

    result = compare_predictions(dict(paths), data, n_boot=config.n_boot, seed=config.seed, rule=config.rule)
    out: dict[str, Any] = {"comparison": result.to_dict(), "breakdowns": {}}
    if not buckets or not result.reports:
        return out
    hits = {name: report.table.hit for name, report in result.reports.items()}
    first = next(iter(result.reports.values())).table
    for dimension, members in _bucket_rows(first).items():
        per_bucket: dict[str, Any] = {}
        for bucket, rows in members.items():
            acc = {name: r.summary["breakdowns"][dimension][bucket]["acc@0.5"] for name, r in result.reports.items()}
            pairs, groups = paired_tests({name: hit[rows] for name, hit in hits.items()}, acc)
            per_bucket[bucket] = {
                "n": int(rows.sum()),
                "pairs": [{k: pair.get(k) for k in PAIR_KEYS} for pair in pairs],
                "tied_groups": groups,
            }
        out["breakdowns"][dimension] = per_bucket
    return out


def current_versions() -> dict[str, str]:
    """The versions a stored result must match to be current."""
    from evaluators.params import SCORER_VERSION
    from evaluators.taxonomy import TAXONOMY_VERSION
    from llmrg_data import __version__

    return {"scorer_version": SCORER_VERSION, "taxonomy_version": TAXONOMY_VERSION, "toolkit_version": __version__}
