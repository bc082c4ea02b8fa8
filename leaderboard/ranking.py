"""Rank groups from the scorer's paired comparisons.

    ranks = ranks_from_groups(cmp.to_dict()["tied_groups"], ids)   # {"a": 1, "b": 1, "c": 3}
    ranks = rank_groups({"a": 64.7, "b": 63.8, "c": 44.1}, cmp.to_dict()["pairs"])   # the same, from pairs

The scorer's ``tied_groups`` (methods joined by statistically tied pairs, best group first) give
the ranks: every method of a group shares the rank 1 + the number of methods in the groups
before it (competition ranking: 1, 1, 3). Where a stored comparison has no groups, the ranks come
from its pairs: one plus the number of methods *significantly* better (higher accuracy and not
``tied`` in the scorer's Holm-corrected paired test), kept monotone in accuracy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any


def _pair_index(pairs: Iterable[Mapping[str, Any]]) -> dict[frozenset[str], bool]:
    index: dict[frozenset[str], bool] = {}
    for pair in pairs:
        a, b = pair.get("a"), pair.get("b")
        if isinstance(a, str) and isinstance(b, str):
            index[frozenset((a, b))] = bool(pair.get("tied"))
    return index


def significantly_better(accuracy: Mapping[str, float], pairs: Iterable[Mapping[str, Any]]) -> dict[str, set[str]]:
    """For each method, the methods significantly better than it (a missing pair counts as tied)."""
    tied = _pair_index(pairs)
    better: dict[str, set[str]] = {name: set() for name in accuracy}
    for name, value in accuracy.items():
        for other, other_value in accuracy.items():
            if other == name or other_value <= value:
                continue
            if not tied.get(frozenset((name, other)), True):
                better[name].add(other)
    return better


def rank_groups(accuracy: Mapping[str, float], pairs: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """Rank = 1 + the number of methods significantly better (statistically tied methods share a rank)."""
    pair_list = list(pairs)
    better = significantly_better(accuracy, pair_list)
    ranks = {name: 1 + len(better[name]) for name in accuracy}
    # Keep ranks monotone in accuracy: a less accurate method never ranks above a more accurate one.
    ordered = sorted(accuracy, key=lambda name: -accuracy[name])
    floor = 1
    for name in ordered:
        floor = max(floor, ranks[name])
        ranks[name] = floor
    return ranks


def ranks_from_groups(groups: Iterable[Iterable[str]], names: Iterable[str]) -> dict[str, int] | None:
    """Competition ranks from the scorer's ordered ``tied_groups``; ``None`` unless they cover ``names`` exactly."""
    wanted = set(names)
    ranks: dict[str, int] = {}
    seen = 0
    for group in groups:
        members = [name for name in group if isinstance(name, str)]
        for name in members:
            ranks[name] = seen + 1
        seen += len(members)
    if set(ranks) != wanted or seen != len(wanted):
        return None
    return ranks


def tied_with(name: str, pairs: Iterable[Mapping[str, Any]]) -> set[str]:
    """The methods the scorer found not significantly different from ``name``."""
    out: set[str] = set()
    for pair in pairs:
        if not pair.get("tied"):
            continue
        if pair.get("a") == name and isinstance(pair.get("b"), str):
            out.add(pair["b"])
        elif pair.get("b") == name and isinstance(pair.get("a"), str):
            out.add(pair["a"])
    return out
