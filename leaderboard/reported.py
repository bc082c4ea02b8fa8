"""Published numbers on a board: entries of kind ``reported`` (no predictions, never a CI or a test).

results = parse_reported("talk2car", ["val=64.72", "test=67.91"], rule="paper", source="LLM-RG paper")
add_reported("board", "LLM-RG", results, paper_url="https://...")
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from leaderboard.escape import latex_problem
from leaderboard.records import RULES, Entry, ReportedResult, check_name
from leaderboard.registry import (
    _choose_id,
    _clean_meta,
    _ensure_config,
    _entry_head,
    _open_or_new,
    _today,
    _write_entry,
    describe_entry,
)
from llmrg_data.errors import InputError


def add_reported(
    board_dir: str | Path,
    name: str,
    results: Sequence[ReportedResult],
    *,
    entry_id: str | None = None,
    authors: str | None = None,
    team: str | None = None,
    paper_url: str | None = None,
    code_url: str | None = None,
    date: str | None = None,
    description: str | None = None,
    baseline: bool = False,
    models: Mapping[str, str] | None = None,
    replace: bool = False,
) -> Entry:
    """Record published numbers (no predictions): shown apart, never with a CI or a significance test."""
    board = _open_or_new(board_dir)
    chosen = _choose_id(board, name, entry_id, replace)
    if not results:
        raise InputError(None, "a reported entry needs at least one --result SPLIT=VALUE")
    for result in results:
        problem = latex_problem(result.rule)
        if problem is not None:
            raise InputError(None, f"rule {result.rule!r} cannot be printed in the LaTeX tables: {problem}")
    described = _clean_meta(
        {
            "authors": authors,
            "team": team,
            "paper_url": paper_url,
            "code_url": code_url,
            "date": date,
            "description": description,
        }
    )
    meta = _entry_head(chosen, name, "reported", described, baseline, models or {})
    meta["added"] = _today()
    meta["reported"] = [r.to_dict() for r in results]
    old = board.entry(chosen)
    _ensure_config(board)
    entry = _write_entry(board, chosen, meta, {})
    if old is not None:
        entry.replaced = describe_entry(old)
    return entry


def reported_rule(rule: str, metric: str = "acc@0.5") -> str:
    """The rule text stored for a reported number: ``official``/``paper`` expand to the scorer's wording."""
    text = rule.strip()
    if text not in RULES:
        if not text:
            raise InputError(None, "--rule must say how a hit was counted (official, paper, or your own words)")
        return text
    from evaluators.params import rule_text

    if metric.startswith("acc@") and metric[4:].replace(".", "", 1).isdigit():
        return rule_text(text, float(metric[4:]))
    if metric == "acc@[0.5:0.95]":
        return rule_text(text) + ", t = 0.5:0.05:0.95"
    return f"{text} rule (no IoU threshold for {metric})"


def parse_reported(
    dataset: str,
    items: Sequence[str],
    rule: str,
    metric: str = "acc@0.5",
    source: str = "",
    note: str = "",
) -> list[ReportedResult]:
    """``["val=63.12", "test=63.78"]`` -> reported results (values in percent, as published)."""
    from leaderboard.records import REPORTED_METRICS

    check_name(dataset, "dataset")
    if metric not in REPORTED_METRICS:
        raise InputError(None, f"--metric {metric!r} must be one of {', '.join(REPORTED_METRICS)}")
    rule_text = reported_rule(rule, metric)
    out: list[ReportedResult] = []
    seen: set[str] = set()
    for item in items:
        split, sep, raw = item.partition("=")
        split = split.strip()
        if not sep or not split:
            raise InputError(None, f"--result {item!r} must be SPLIT=PERCENT, e.g. test=63.1")
        check_name(split, "split")
        try:
            value = float(raw.strip().rstrip("%"))
        except ValueError:
            raise InputError(None, f"--result {item!r}: {raw.strip()!r} is not a number") from None
        if not 0 <= value <= 100 or value != value:
            raise InputError(None, f"--result {item!r}: {value:g} is not a percentage in [0, 100]")
        if split in seen:
            raise InputError(None, f"--result gives {split} twice")
        seen.add(split)
        out.append(ReportedResult(dataset, split, value, rule_text, metric, source.strip(), note.strip()))
    if not out:
        raise InputError(None, "pass at least one --result SPLIT=PERCENT")
    return out
