"""Qualitative figures and error galleries from the scorer's per-sample table.

    from leaderboard.viz import load_samples, select_samples, render_grid, build_gallery

    samples = load_samples("runs/llm-rg.jsonl", "prepared/talk2car/val.parquet")   # one row per sample
    chosen = select_samples(samples.frame, "worst", n=8)                            # ids, random, best, ...
    render_grid(chosen, images="Talk2Car-Slim/", out_dir="figs", rows=2, cols=4, dpi=300)
    build_gallery("runs/llm-rg.jsonl", "prepared/talk2car/val.parquet", "Talk2Car-Slim/", "gallery/")

Ground truth is drawn in red, the prediction in green (the LLM-RG paper's convention). The modules
import matplotlib and the scorer lazily, inside the functions that need them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = [
    "ERROR_KINDS",
    "SampleSet",
    "build_gallery",
    "classify_errors",
    "join_samples",
    "load_samples",
    "render_grid",
    "resolve_image",
    "select_samples",
]

if TYPE_CHECKING:
    from leaderboard.viz.figures import render_grid
    from leaderboard.viz.gallery import build_gallery
    from leaderboard.viz.images import resolve_image
    from leaderboard.viz.kinds import ERROR_KINDS, classify_errors
    from leaderboard.viz.samples import SampleSet, join_samples, load_samples
    from leaderboard.viz.selection import select_samples

_HOMES = {
    "render_grid": "figures",
    "build_gallery": "gallery",
    "resolve_image": "images",
    "ERROR_KINDS": "kinds",
    "classify_errors": "kinds",
    "SampleSet": "samples",
    "join_samples": "samples",
    "load_samples": "samples",
    "select_samples": "selection",
}


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        import importlib

        return getattr(importlib.import_module(f"leaderboard.viz.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'leaderboard.viz' has no attribute {name!r}")
