"""Choosing the samples a figure shows.

    select_samples(frame, "ids", ids=["4175173f...", "..."])      # explicit ids, in the order given
    select_samples(frame, "random", n=12, seed=0)                 # a seeded random sample
    select_samples(frame, "worst", n=8)                           # lowest IoU first (ties: sample_id)
    select_samples(frame, "best", n=8)                            # highest IoU first
    select_samples(frame, "by-type", n=2)                         # n per expression type (the scorer's tags)
    select_samples(frame, "by-category", n=2, groups=["car"])     # n per target category group
    select_samples(frame, "a-right", n=8, other=frame_b)          # A hit, B missed (seeded random)
    select_samples(frame, "b-right", n=8, other=frame_b)          # B hit, A missed

``only="misses"`` (or ``"hits"``) filters first. The result is a copy of the chosen rows with a
``group`` column (the panel's group label, ``""`` when there is none) and, for the disagreement
modes, B's ``iou_b``, ``hit_b``, ``pred_box_b`` and ``error_b``. The same arguments always give
the same rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

SELECT_MODES = ("ids", "random", "worst", "best", "by-type", "by-category", "a-right", "b-right")
ONLY = ("all", "hits", "misses")
UNTAGGED = "(none)"  # the scorer's name for rows without an expression-type tag


def _seeded(frame: pd.DataFrame, n: int, seed: int) -> pd.DataFrame:
    """``n`` rows drawn without replacement by a seeded generator, in drawn order."""
    import numpy as np

    if len(frame) <= n:
        order = np.random.default_rng(seed).permutation(len(frame))
    else:
        order = np.random.default_rng(seed).choice(len(frame), size=n, replace=False)
    return frame.iloc[order]


def _by_iou(frame: pd.DataFrame, n: int, ascending: bool) -> pd.DataFrame:
    ranked = frame.assign(_iou=frame["iou"].fillna(0.0))
    ranked = ranked.sort_values(["_iou", "sample_id"], ascending=[ascending, True], kind="mergesort")
    return ranked.drop(columns="_iou").head(n)


def _group_labels(frame: pd.DataFrame, mode: str) -> list[list[str]]:
    if mode == "by-type":
        return [list(tags) or [UNTAGGED] for tags in frame["tags"]]
    groups = frame["category_group"] if "category_group" in frame.columns else None
    labels = []
    for index, category in enumerate(frame["target_category"]):
        group = None if groups is None else groups.iloc[index]
        value = group if isinstance(group, str) and group else category
        labels.append([value if isinstance(value, str) and value else "unknown"])
    return labels


def _per_group(frame: pd.DataFrame, mode: str, n: int, seed: int, groups: Sequence[str] | None) -> pd.DataFrame:
    import pandas as pd

    labels = _group_labels(frame, mode)
    members: dict[str, list[int]] = {}
    for position, names in enumerate(labels):
        for name in names:
            members.setdefault(name, []).append(position)
    if groups:
        unknown = [g for g in groups if g not in members]
        if unknown:
            known = ", ".join(sorted(members)) or "none"
            raise InputError(None, f"no samples in group(s) {', '.join(unknown)} (groups present: {known})")
        order = list(dict.fromkeys(groups))
    else:
        order = sorted(members, key=lambda g: (-len(members[g]), g))
    parts = []
    for offset, name in enumerate(order):
        rows = frame.iloc[members[name]]
        part = _seeded(rows, n, seed + offset).copy()
        part["group"] = name
        parts.append(part)
    return pd.concat(parts) if parts else frame.iloc[0:0].assign(group="")


def _disagreements(frame: pd.DataFrame, other: pd.DataFrame, mode: str, n: int, seed: int) -> pd.DataFrame:
    columns = [c for c in ("sample_id", "iou", "hit", "pred_box", "error", "object_id") if c in other.columns]
    joined = frame.merge(other[columns], on="sample_id", how="inner", suffixes=("", "_b"), validate="one_to_one")
    if joined.empty:
        raise InputError(None, "the two predictions files share no scored sample")
    if mode == "a-right":
        chosen = joined[joined["hit"] & ~joined["hit_b"].astype(bool)]
        label = "A right, B wrong"
    else:
        chosen = joined[~joined["hit"] & joined["hit_b"].astype(bool)]
        label = "B right, A wrong"
    chosen = _seeded(chosen, n, seed).copy()
    chosen["group"] = label
    return chosen


def select_samples(
    frame: pd.DataFrame,
    mode: str,
    n: int = 8,
    seed: int = 0,
    ids: Sequence[str] | None = None,
    groups: Sequence[str] | None = None,
    other: pd.DataFrame | None = None,
    only: str = "all",
) -> pd.DataFrame:
    """The rows of a samples frame that a figure shows (see the module docstring for the modes).

    ``n`` is the number of panels (per group for ``by-type`` and ``by-category``); ``other`` is B's
    samples frame for ``a-right`` / ``b-right``. Unknown ids or groups raise :class:`InputError`.
    """
    if mode not in SELECT_MODES:
        raise InputError(None, f"unknown selection {mode!r} (expected one of {', '.join(SELECT_MODES)})")
    if only not in ONLY:
        raise InputError(None, f"only must be one of {', '.join(ONLY)}, got {only!r}")
    if mode != "ids" and n < 1:
        raise InputError(None, f"the number of samples must be at least 1, got {n}")
    pool = frame
    if only == "hits":
        pool = frame[frame["hit"]]
    elif only == "misses":
        pool = frame[~frame["hit"]]
    if mode == "ids":
        if not ids:
            raise InputError(None, "selection 'ids' needs sample ids (--ids ID,ID,...)")
        wanted = list(dict.fromkeys(ids))
        position = {sample_id: index for index, sample_id in enumerate(pool["sample_id"])}
        unknown = [sample_id for sample_id in wanted if sample_id not in position]
        if unknown:
            where = "" if only == "all" else f" among the {only}"
            shown = ", ".join(unknown[:3])
            raise InputError(None, f"{len(unknown)} sample id(s) not found{where} in the scored samples: {shown}")
        chosen = pool.iloc[[position[s] for s in wanted]].copy()
        chosen["group"] = ""
        return chosen.reset_index(drop=True)
    if mode in ("a-right", "b-right"):
        if other is None:
            raise InputError(None, f"selection {mode!r} needs a second predictions file (--compare B)")
        return _disagreements(pool, other, mode, n, seed).reset_index(drop=True)
    if mode in ("by-type", "by-category"):
        return _per_group(pool, mode, n, seed, groups).reset_index(drop=True)
    if mode == "random":
        chosen = _seeded(pool, n, seed).copy()
    else:
        chosen = _by_iou(pool, n, ascending=mode == "worst").copy()
    chosen["group"] = ""
    return chosen.reset_index(drop=True)
