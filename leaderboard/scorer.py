"""The leaderboard's only door to the scorer (``evaluators``): scoring, paired comparisons, versions.

report = score(pred_path, data_path, config)          # report.to_dict() of evaluators.score_predictions
cmp = compare({"id-a": path_a, "id-b": path_b}, data_path, config)   # compare_predictions(...).to_dict()
current_versions()                                    # {"scorer_version", "taxonomy_version", "toolkit_version"}
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from leaderboard.board import BoardConfig


def score(predictions: Path, data: Path, config: BoardConfig) -> dict[str, Any]:
    """Score one predictions file on one prepared split under the board's rule; bad input raises InputError."""
    from evaluators import score_predictions

    report = score_predictions(predictions, data, rule=config.rule, n_boot=config.n_boot, seed=config.seed)
    return report.to_dict()


def compare(paths: Mapping[str, Path], data: Path, config: BoardConfig) -> dict[str, Any]:
    """The scorer's paired comparisons of every pair of ``paths`` on ``data``."""
    from evaluators import compare_predictions

    result = compare_predictions(dict(paths), data, n_boot=config.n_boot, seed=config.seed)
    return result.to_dict()


def current_versions() -> dict[str, str]:
    """The versions a stored result must match to be current."""
    import evaluators
    from llmrg_data import __version__

    return {
        "scorer_version": str(getattr(evaluators, "SCORER_VERSION", getattr(evaluators, "__version__", "?"))),
        "taxonomy_version": str(getattr(evaluators, "TAXONOMY_VERSION", "?")),
        "toolkit_version": __version__,
    }
