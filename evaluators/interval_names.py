"""The human name of every interval and test method the scorer stores, in one place (a leaf module).

    interval_name("cluster-wilson")            # "frame-adjusted Wilson"
    stored_interval_method(result)             # "cluster-wilson": result["bootstrap"]["metrics"]["acc@0.5"]["method"]
    stored_test_method(comparison)             # "exact-mcnemar-holm": comparison["intervals"]["test"]
    interval_phrase(["cluster-wilson"])        # "95 % confidence interval (frame-adjusted Wilson)"
    names_of(["cluster-wilson", "profiles"])   # "frame-adjusted Wilson or frame bootstrap"

Every caption, tooltip, legend and note that says how an interval was computed reads the method
stored with the result and names it through :func:`interval_name`, so a result scored another way
is described as it was scored. A method this module does not know is shown by its stored name;
a result that stores none is described as such (:data:`UNRECORDED`), never guessed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

# Stored method name -> what a reader calls it. The bootstrap's names are evaluators.bootstrap's
# BootstrapResult.method values (the bootstrap's exact or binned resampling of frames).
INTERVAL_NAMES = {
    "cluster-wilson": "frame-adjusted Wilson",
    "cluster-agresti-min": "frame-adjusted Agresti\u2013Min",
    "profiles": "frame bootstrap",
    "clusters": "frame bootstrap",
    "binned-profiles": "frame bootstrap (binned)",
    "none": "no interval (no bootstrap resamples)",
}
TEST_METHOD = "exact-mcnemar-holm"  # the paired test of evaluators.compare, as stored in a comparison
TEST_NAMES = {TEST_METHOD: "exact McNemar test on the same samples, Holm-corrected"}
UNRECORDED = "method not recorded"


def interval_name(method: object) -> str:
    """The human name of a stored interval (or test) method; an unknown one as stored, a missing one as such."""
    if not isinstance(method, str) or not method:
        return UNRECORDED
    return INTERVAL_NAMES.get(method) or TEST_NAMES.get(method) or method


def names_of(methods: Iterable[object]) -> str:
    """The distinct human names of ``methods`` in their first order, joined with "or"."""
    return " or ".join(dict.fromkeys(interval_name(m) for m in methods)) or UNRECORDED


def stored_interval_method(result: Mapping[str, Any], metric: str = "acc@0.5") -> str | None:
    """The interval method a scorer result stores for ``metric`` (``bootstrap.metrics.METRIC.method``), or None."""
    metrics = (result.get("bootstrap") or {}).get("metrics") or {}
    method = (metrics.get(metric) or {}).get("method") if isinstance(metrics, Mapping) else None
    return method if isinstance(method, str) and method else None


def stored_test_method(comparison: Mapping[str, Any] | None) -> str | None:
    """The paired test a stored comparison (``compare_predictions(...).to_dict()``, or a board's comparison file
    holding it under ``comparison``) names in ``intervals.test``, or None."""
    if not comparison:
        return None
    summary = comparison.get("comparison", comparison)
    method = ((summary.get("intervals") if isinstance(summary, Mapping) else None) or {}).get("test")
    return method if isinstance(method, str) and method else None


def interval_phrase(methods: Iterable[object]) -> str:
    """``95 % confidence interval (frame-adjusted Wilson)`` for the stored interval methods of a set of values."""
    return f"95 % confidence interval ({names_of(methods)})"


def paired_test_phrase(methods: Iterable[object]) -> str:
    """``exact McNemar test on the same samples, Holm-corrected`` for stored test methods (or says none is stored)."""
    names = names_of(methods)
    return "paired test (method not recorded)" if names == UNRECORDED else names
