"""The leaderboard's calls into the scorer (``evaluators``): scoring, paired comparisons, versions.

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

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.records import BoardConfig

BOARD_ADVICE = (
    "; a board ranks complete predictions only: predict every sample id of the split "
    "(llmrg-data score --missing-as-wrong scores a partial file on its own)"
)
PAIR_KEYS = ("a", "b", "acc_a", "acc_b", "diff", "p_value", "p_holm", "tied", "n", "a_only", "b_only")


def score(predictions: Path, data: Path, config: BoardConfig, data_files: Sequence[Path] = ()) -> dict[str, Any]:
    """Score one predictions file on one prepared split under the board's rule; bad input raises InputError.

    ``data_files``: every split the predictions are being added on (``add``'s ``data=``), so that a
    refusal says the board's fix (in ``data=``'s terms), not the scorer's ``data_path=``."""
    from evaluators import score_predictions
    from evaluators.match import MISSING_ADVICE, WRONG_SPLIT_FIX
    from llmrg_data.errors import InputError

    try:
        report = score_predictions(predictions, data, rule=config.rule, n_boot=config.n_boot, seed=config.seed)
    except InputError as error:  # a board has no missing_as_wrong, nor data_path=: say what it takes instead
        message = error.message.replace(MISSING_ADVICE, BOARD_ADVICE)
        if WRONG_SPLIT_FIX in message:
            head, _, other = message.partition(WRONG_SPLIT_FIX)
            message = head + _wrong_split_advice(Path(other), data, data_files)
        if message == error.message:
            raise
        raise InputError(error.path, message, error.record) from None
    return report.to_dict()


def _wrong_split_advice(other: Path, data: Path, data_files: Sequence[Path]) -> str:
    """What to do when the predictions belong to the split ``other`` rather than ``data``."""
    given = {path.resolve() for path in data_files}
    if other.resolve() in given:
        return (
            f"{other} is in data= already, and a board scores one file on every split it is added on: "
            f"leave {data} out of data=, or add a file that predicts every sample id of both splits"
        )
    return f"pass {other} as data= instead of {data}"


def _bucket_rows(table: Any) -> dict[str, dict[str, np.ndarray]]:
    """Rows of each bucket of the board's breakdown dimensions, as masks, from the scorer's
    per-sample table (the scorer's own :func:`evaluators.aggregate.bucket_masks`)."""
    from evaluators.aggregate import bucket_masks
    from leaderboard.formatting import BREAKDOWN_DIMENSIONS

    masks = bucket_masks(table)
    return {name: dict(sorted(masks[name].items())) for name in BREAKDOWN_DIMENSIONS if name in masks}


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
            acc = {name: _bucket_acc(r.summary, dimension, bucket) for name, r in result.reports.items()}
            pairs, groups = paired_tests({name: hit[rows] for name, hit in hits.items()}, acc)
            per_bucket[bucket] = {
                "n": int(rows.sum()),
                "pairs": [{k: pair.get(k) for k in PAIR_KEYS} for pair in pairs],
                "tied_groups": groups,
            }
        out["breakdowns"][dimension] = per_bucket
    return out


def current_versions() -> dict[str, str]:
    """The versions a stored result must match to be current (the taxonomy: the driving default;
    a dataset's own is :func:`current_taxonomy`)."""
    from evaluators.params import SCORER_VERSION
    from llmrg_data import __version__
    from llmrg_data.taxonomy import TAXONOMY_VERSION

    return {"scorer_version": SCORER_VERSION, "taxonomy_version": TAXONOMY_VERSION, "toolkit_version": __version__}


def current_taxonomy(dataset: str | None, data_file: Path | None = None) -> str:
    """The vocabulary the scorer tags a dataset's expressions with today: the data file's (its
    metadata) when it is at hand, else the dataset's default."""
    from llmrg_data.taxonomy import vocabulary_for_data, vocabulary_for_dataset

    return vocabulary_for_data(data_file) if data_file is not None else vocabulary_for_dataset(dataset)


def _bucket_acc(summary: Mapping[str, Any], dimension: str, bucket: str) -> float:
    """Acc@0.5 of one breakdown bucket of a report's summary."""
    return float(summary["breakdowns"][dimension][bucket]["acc@0.5"])
