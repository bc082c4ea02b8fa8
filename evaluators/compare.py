"""Paired comparison of several predictions files on the same samples.

    cmp = compare_predictions({"llm-rg": "runs/a.jsonl", "c4av": "c4av.json"}, "prepared/", split="test")
    cmp.to_dict()["pairs"][0]    # {"a", "b", "acc_a", "acc_b", "diff", "ci95", "p_value", "n", "a_only",
                                 #  "b_only", "p_holm", "tied"}
    cmp.to_dict()["tied_groups"] # [["llm-rg", "c4av"], ...] connected groups of tied methods
    cmp.pairs()                  # the pairs as a DataFrame (diff, ci_low, ci_high, p_value, p_holm, ...)
    pairs, groups = paired_tests({"a": hits_a, "b": hits_b}, {"a": acc_a, "b": acc_b})   # from hit arrays

Every file is scored against the same data rows (the same strict validation as ``score``), so
each pair is paired sample by sample. For each pair (A, B):

- ``diff`` = Acc@0.5(A) - Acc@0.5(B), with the 95 % interval of
  :func:`evaluators.intervals.paired_difference_interval` (per-sample ``hit_A - hit_B``, widened
  by the frames' design effect);
- ``p_value``: the exact McNemar test on the discordant samples (``a_only`` = A right and B
  wrong, ``b_only`` the reverse), :func:`evaluators.intervals.mcnemar_exact`;
- ``p_holm``: Holm's step-down adjustment over all pairs; ``tied``: ``p_holm >= alpha`` (0.05).

``intervals`` names the methods (accuracy and difference intervals, test) as stored names
(:mod:`evaluators.intervals` gives their human names). ``tied_groups`` are the connected components of the "tied" graph, best accuracy first, each
listed best first (a method tied with nobody is a group of one); ``methods[i]["group"]`` is
the 1-based index of its group. These are the leaderboard's rank groups.

``warnings`` holds what the comparison shows: each report's warnings about its files and ids, one
line when the accuracies' intervals come from few frames, and the first such paired interval. The
reports' warnings about breakdown buckets (which a comparison does not show) stay in
``reports[name].warnings``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from evaluators.intervals import (
    DIFFERENCE_METHOD,
    TEST_METHOD,
    few_clusters_warning,
    holm,
    mcnemar_exact,
    paired_difference_interval,
    stored_interval_method,
)
from evaluators.params import ScoreParams, rule_text
from llmrg_data.errors import InputError
from llmrg_data.fileio import JSONObject

if TYPE_CHECKING:
    import pandas as pd

    from evaluators.report import Report

PROVENANCE_KEYS = ("data_file", "data_sha256", "dataset", "split", "scorer_version", "toolkit_version")


@dataclass
class Comparison:
    """The result of :func:`compare_predictions`."""

    summary: JSONObject
    reports: dict[str, Report] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> JSONObject:
        """The JSON-ready comparison."""
        import copy

        return copy.deepcopy(self.summary)

    def _interval_method(self) -> str:
        from evaluators.notebook import interval_method

        return interval_method(next(iter(self.reports.values())).summary) if self.reports else "?"

    def __repr__(self) -> str:
        """One line: split, n, each method's Acc@0.5 with its interval (the first few), rule."""
        from evaluators.notebook import comparison_line

        return comparison_line(self.summary, self._interval_method())

    def _repr_html_(self) -> str:
        """The methods table (a notebook's display of the comparison)."""
        from evaluators.notebook import comparison_html

        return comparison_html(self.summary, self._interval_method())

    def pairs(self) -> pd.DataFrame:
        """The paired comparisons as a DataFrame, one row per pair: ``a``, ``b``, numeric ``acc_a``,
        ``acc_b``, ``diff``, ``ci_low``, ``ci_high``, ``p_value``, ``p_holm``, ``tied``, ``n``,
        ``a_only``, ``b_only``."""
        from evaluators.notebook import pairs_frame

        return pairs_frame(self.summary)


def _names(preds: Mapping[str, str | Path] | Sequence[str | Path]) -> dict[str, Path]:
    if isinstance(preds, Mapping):
        items = [(str(k), Path(v)) for k, v in preds.items()]
    else:
        paths = [Path(p) for p in preds]
        stems = [p.stem for p in paths]
        names = stems if len(set(stems)) == len(stems) else [str(p) for p in paths]
        items = list(zip(names, paths))
    if len(items) < 2:
        raise InputError(None, "compare needs at least two predictions files")
    out: dict[str, Path] = {}
    for name, path in items:
        if name in out:
            raise InputError(path, f"the name {name!r} is used twice")
        out[name] = path
    return out


def _components(names: list[str], tied: set[tuple[str, str]], acc: Mapping[str, float]) -> list[list[str]]:
    parent = {n: n for n in names}

    def find(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in tied:
        parent[find(a)] = find(b)
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(find(n), []).append(n)
    ordered = [sorted(g, key=lambda n: (-acc[n], n)) for g in groups.values()]
    return sorted(ordered, key=lambda g: (-acc[g[0]], g[0]))


def paired_tests(
    hits: Mapping[str, np.ndarray], acc: Mapping[str, float], alpha: float = 0.05
) -> tuple[list[dict[str, Any]], list[list[str]]]:
    """Every pair's exact McNemar test with Holm's adjustment, and the tied groups, from per-sample
    hit arrays of the same rows (name -> bool array) and their Acc@0.5 (as the reports give it)."""
    names = list(hits)
    pairs: list[dict[str, Any]] = []
    for a, b in combinations(names, 2):
        a_only = int((hits[a] & ~hits[b]).sum())
        b_only = int((hits[b] & ~hits[a]).sum())
        p_value = mcnemar_exact(a_only, b_only)
        pair: dict[str, Any] = {
            "a": a,
            "b": b,
            "acc_a": acc[a],
            "acc_b": acc[b],
            "diff": acc[a] - acc[b],
            "p_value": p_value,
        }
        pairs.append(pair | {"n": len(hits[a]), "a_only": a_only, "b_only": b_only})
    tied_pairs: set[tuple[str, str]] = set()
    for pair, p_holm in zip(pairs, holm([p["p_value"] for p in pairs])):
        pair["p_holm"] = p_holm
        pair["tied"] = bool(p_holm >= alpha)
        if pair["tied"]:
            tied_pairs.add((pair["a"], pair["b"]))
    return pairs, _components(names, tied_pairs, acc)


def compare_predictions(
    preds: Mapping[str, str | Path] | Sequence[str | Path],
    data_path: str | Path,
    n_boot: int = 1000,
    seed: int = 0,
    rule: str = "paper",
    box_format: str = "xywh",
    missing_as_wrong: bool = False,
    split: str | None = None,
    dataset: str | None = None,
    alpha: float = 0.05,
    tags_column: str | None = None,
    taxonomy: str | None = None,
) -> Comparison:
    """Score every file on the same data rows and compare every pair (see the module docstring)."""
    from evaluators.ground_truth import load_ground_truth
    from evaluators.predictions import load_predictions
    from evaluators.report import score_loaded, warn_all

    if not 0 < alpha < 1:
        raise InputError(None, f"alpha must be between 0 and 1, got {alpha}")
    params = ScoreParams(rule, box_format, missing_as_wrong, n_boot, seed, tags_column, taxonomy)
    named = _names(preds)
    gt = load_ground_truth(data_path, split=split, dataset=dataset, tags_column=tags_column)
    reports = {name: score_loaded(load_predictions(path, box_format), gt, params) for name, path in named.items()}
    names = list(named)
    hits = {name: reports[name].table.hit for name in names}
    headline = params.headline_metric  # acc@0.5
    acc = {name: cast(float, reports[name].summary[headline]) for name in names}
    n = len(gt)
    pairs, groups = paired_tests(hits, acc, alpha)
    interval_warnings = []
    difference_method = DIFFERENCE_METHOD
    for index, pair in enumerate(pairs):
        interval = paired_difference_interval(hits[pair["a"]], hits[pair["b"]], gt.frame_codes)
        difference_method = interval.method
        items = list(pair.items())
        pairs[index] = dict(items[:5] + [("ci95", interval.pair())] + items[5:])  # (after diff, as always)
        if interval.warning:
            interval_warnings.append(f"{pair['a']} - {pair['b']}: {interval.warning}")
    group_of = {name: index + 1 for index, group in enumerate(groups) for name in group}
    methods = [
        {
            "name": name,
            "file": str(named[name]),
            headline: acc[name],
            "ci95": cast(JSONObject, reports[name].summary["ci95"])[headline],
            "mean_iou": reports[name].summary["mean_iou"],
            "hits": int(hits[name].sum()),
            "group": group_of[name],
            "predictions_sha256": cast(JSONObject, reports[name].summary["provenance"])["predictions_sha256"],
        }
        for name in sorted(names, key=lambda x: (-acc[x], x))
    ]
    warnings = [
        f"{name}: {w}" for name in names for w in reports[name].warnings if w not in reports[name].interval_warnings
    ]
    accuracy_interval = few_clusters_warning(len(np.unique(gt.frame_codes)))
    warnings += [f"accuracies: {accuracy_interval}"] if accuracy_interval else []
    warnings += interval_warnings[:1]
    first = cast(JSONObject, reports[names[0]].summary["provenance"])
    summary: JSONObject = {
        "n": n,
        "rule": rule_text(rule),
        "alpha": alpha,
        "n_boot": n_boot,
        "seed": seed,
        "intervals": {
            "accuracy": stored_interval_method(reports[names[0]].summary),
            "difference": difference_method,
            "test": TEST_METHOD,
        },
        "methods": methods,
        "pairs": pairs,
        "tied_groups": groups,
        "warnings": warnings,
        "provenance": {key: first[key] for key in PROVENANCE_KEYS},
    }
    warn_all(warnings)
    return Comparison(summary=summary, reports=reports, warnings=warnings)
