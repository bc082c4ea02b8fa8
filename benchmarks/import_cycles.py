"""Count the import circles among the project's modules, and print each one.

    python benchmarks/import_cycles.py            # exit status 1 when there is a circle

The graph is grimp's (the library import-linter is built on) over the four top-level packages,
``llmrg_data``, ``methods``, ``evaluators`` and ``leaderboard``: every ``import`` statement of
every module, imports inside function bodies (the lazy ones) and under ``if TYPE_CHECKING:``
included (a type checker follows those too). A circle is a strongly connected component of that
graph with more than one module (Tarjan's algorithm); for each, one shortest loop through it is
printed, so the imports to cut can be read off.

Figures: before issue 27 (commit 777f12f), 5 circles among 130 modules: the taxonomy trio
(``evaluators/taxonomy``, ``taxonomy_rules``, ``taxonomy_phrases``); ``leaderboard`` board /
entry_file / sources; ``llmrg_data`` (its ``__init__``) / ``api`` / ``schema`` (schema imported the
package for ``__version__``); ``methods`` base / context / config / parsing / box_answers;
``methods`` runner / engine_ray / ray_worker. The current count: see benchmarks/README.md.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("llmrg_data", "methods", "evaluators", "leaderboard")


def import_graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports (function-level imports included)."""
    import grimp

    sys.path.insert(0, str(REPO))
    graph = grimp.build_graph(*PACKAGES, exclude_type_checking_imports=False, cache_dir=None)
    return {module: set(graph.find_modules_directly_imported_by(module)) for module in sorted(graph.modules)}


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(start: str) -> None:  # (iterative: a deep import chain would exceed the recursion limit)
        work: list[tuple[str, Iterable[str]]] = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, targets = work[-1]
            target = next(iter(targets), None)
            if target is not None:
                if target not in index:
                    index[target] = low[target] = len(index)
                    stack.append(target)
                    on_stack.add(target)
                    work.append((target, iter(sorted(graph[target]))))
                elif target in on_stack:
                    low[node] = min(low[node], index[target])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return sorted(found)


def shortest_loop(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """One shortest import loop through the component's first module (breadth-first)."""
    members, start = set(component), component[0]
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for target in sorted(graph[node] & members):
                if target == start:
                    loop = [node]
                    while loop[-1] != start:
                        loop.append(previous[loop[-1]])
                    return [start, *reversed(loop[:-1]), start]
                if target not in previous:
                    previous[target] = node
                    following.append(target)
        frontier = following
    return component


def main() -> int:
    """Print the circles and their count; 1 when there is any."""
    graph = import_graph()
    circles = strongly_connected(graph)
    for number, component in enumerate(circles, start=1):
        print(f"{number}. {len(component)} modules: {', '.join(component)}")
        print(f"   e.g. {' -> '.join(shortest_loop(graph, component))}")
    print(f"{len(circles)} import circle(s) among {len(graph)} modules (grimp; function-level imports included)")
    return 1 if circles else 0


if __name__ == "__main__":
    sys.exit(main())
