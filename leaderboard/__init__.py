"""leaderboard: a registry of submissions, a static HTML leaderboard, LaTeX and Markdown tables.

    import leaderboard
    leaderboard.init_board("board", title="Talk2Car", rule="official", exists_ok=True)
    leaderboard.add("board", "runs/llm-rg.jsonl", ["prepared/talk2car/val.parquet", "prepared/talk2car/test.parquet"],
                    name="LLM-RG", paper_url="https://...", code_url="https://...", replace=True)
                                                    # predictions kept by sha256 and path (copy_predictions=True copies)
    leaderboard.add_reported("board", "MAC", [leaderboard.ReportedResult("talk2car", "test", 50.51,
                             "official: IoU > 0.5", source="Talk2Car leaderboard")])
    leaderboard.rescore("board", data=[...])        # re-score every entry with the installed scorer
    index = leaderboard.build_site("board", "site", ci="pm")  # site/index.html, tables.tex, leaderboard.md, ...

    leaderboard.build_talk2car("/tmp/talk2car-site", shared_data="../shared/data")   # the real Talk2Car board

A board is a folder of JSON files (see :mod:`leaderboard.board`); the scorer is ``evaluators``
(called through :mod:`leaderboard.evaluator_calls`). Documentation: ``docs/leaderboard.md``.
"""

from __future__ import annotations

from leaderboard.board import load_board, rule_text
from leaderboard.records import Board, BoardConfig, Entry, ReportedResult
from leaderboard.registry import add, init_board, remove
from leaderboard.reported import add_reported
from leaderboard.rescore import data_by_split, rescore
from leaderboard.site import BuildResult, build, build_site
from leaderboard.stale import find_stale
from leaderboard.talk2car import build_talk2car

__all__ = [
    "Board",
    "BoardConfig",
    "BuildResult",
    "Entry",
    "ReportedResult",
    "add",
    "add_reported",
    "build",
    "build_site",
    "build_talk2car",
    "data_by_split",
    "find_stale",
    "init_board",
    "load_board",
    "remove",
    "rescore",
    "rule_text",
]
