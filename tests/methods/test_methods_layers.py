"""The methods package has no import circles, function-level (lazy) imports included."""

from __future__ import annotations

import pytest

grimp = pytest.importorskip("grimp")


def modules_in_cycles(package: str) -> list[str]:
    """The modules of ``package`` that reach themselves again through its imports (grimp's graph)."""
    graph = grimp.build_graph(package, cache_dir=None)
    in_cycle = []
    for module in sorted(graph.modules):
        imported = graph.find_modules_directly_imported_by(module)
        if any(graph.find_shortest_chain(importer=other, imported=module) for other in imported if other != module):
            in_cycle.append(module)
    return in_cycle


def test_methods_has_no_import_cycles() -> None:
    assert modules_in_cycles("methods") == []


def test_the_records_module_imports_no_other_methods_module() -> None:
    graph = grimp.build_graph("methods", cache_dir=None)
    assert (
        sorted(m for m in graph.find_modules_directly_imported_by("methods.records") if m.startswith("methods")) == []
    )
