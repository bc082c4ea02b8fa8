"""What a result may show: server paths removed always; on a hidden split, aggregates only.

    public_result(report, hidden=True, min_bucket=20, names={...})   # the dict a route may return
    scrub(line, names)                                             # server paths -> the names a team knows

The stored report is the scorer's full ``report.to_dict()``. It holds no per-sample rows, but
its breakdowns go down to buckets of a handful of samples, which on a hidden split would tell a
team about single labels: those buckets are withheld (their count is said), and the file paths
of the server (the upload's stored name, the prepared data) are replaced everywhere.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

PROVENANCE_PATHS = ("predictions_file", "data_file", "run_metadata")


def scrub(text: str, names: Mapping[str, str]) -> str:
    """``text`` with each server path (a key of ``names``) replaced by its public name (longest first)."""
    for path in sorted(names, key=len, reverse=True):
        if path:
            text = text.replace(path, names[path])
    return text


def _scrub_all(value: Any, names: Mapping[str, str]) -> Any:
    if isinstance(value, str):
        return scrub(value, names)
    if isinstance(value, list):
        return [_scrub_all(v, names) for v in value]
    if isinstance(value, dict):
        return {k: _scrub_all(v, names) for k, v in value.items()}
    return value


def public_result(report: Mapping[str, Any], hidden: bool, min_bucket: int, names: Mapping[str, str]) -> dict[str, Any]:
    """The report a team may see: no server paths; on a hidden split no bucket under ``min_bucket`` samples."""
    out: dict[str, Any] = copy.deepcopy(dict(report))
    provenance = dict(out.get("provenance") or {})
    for key in PROVENANCE_PATHS:
        provenance.pop(key, None)
    out["provenance"] = provenance
    out = dict(_scrub_all(out, names))
    out["hidden_split"] = hidden
    if hidden:
        withheld: list[str] = []
        kept: dict[str, Any] = {}
        for dimension, buckets in (out.get("breakdowns") or {}).items():
            kept[dimension] = {}
            for bucket, values in buckets.items():
                if isinstance(values, dict) and int(values.get("n") or 0) >= min_bucket:
                    kept[dimension][bucket] = values
                else:
                    withheld.append(f"{dimension}/{bucket}")
        out["breakdowns"] = kept
        out["withheld_buckets"] = {"count": len(withheld), "min_samples": min_bucket}
        # a warning naming a withheld bucket (e.g. its frame count) is withheld with it
        shown = [w for w in out.get("warnings") or [] if not any(name in w for name in withheld)]
        if len(shown) < len(out.get("warnings") or []):
            shown.append(f"{len(out['warnings']) - len(shown)} warning(s) about withheld buckets are not shown")
        out["warnings"] = shown
    return out
