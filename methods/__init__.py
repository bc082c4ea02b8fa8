"""methods: grounding methods as plugins, their model backends, and the resumable runner.

    from methods import run_method, available, load_method
    available()                                   # {"category-match": ..., "llm-rg": ..., ...}
    summary = run_method("largest", "prepared/talk2car/val.parquet", "runs/largest.jsonl")
    summary.rows, summary.errors, summary.fallbacks, summary.alerts()
    # Ctrl-C raises RunInterrupted (a KeyboardInterrupt) whose .summary counts the rows saved

A method is a :class:`methods.base.Method` subclass registered under the entry-point group
``llmrg_data.methods`` (see :mod:`methods.registry`). The runner writes JSON Lines predictions
plus a ``.meta.json`` sidecar (see :mod:`methods.runner`); ``llmrg-data run`` is its CLI.
"""

from __future__ import annotations

from methods.base import Method, MethodInfo, Option
from methods.output import merge_predictions
from methods.records import Prediction
from methods.registry import ENTRY_POINT_GROUP, available, load_method, method_infos
from methods.runner import RunInterrupted, RunSummary, run_method

__all__ = [
    "ENTRY_POINT_GROUP",
    "Method",
    "MethodInfo",
    "Option",
    "Prediction",
    "RunInterrupted",
    "RunSummary",
    "available",
    "load_method",
    "merge_predictions",
    "method_infos",
    "run_method",
]
