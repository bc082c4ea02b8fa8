"""Helpers for the scorer tests: small prepared splits and predictions files written on the fly."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from llmrg_data.schema import provenance, rows_to_table, write_table


def make_rows(n: int, frames: int | None = None, split: str = "test", **overrides: Any) -> list[dict[str, Any]]:
    """``n`` rows of a small synthetic split: target [100, 100, 100, 100] on 1600x900 images."""
    frames = frames or n
    rows = []
    for i in range(n):
        row: dict[str, Any] = {}  # (rows_to_table makes every column it does not name null)
        row.update(
            sample_id=f"s{i:05d}",
            dataset="demo",
            split=split,
            expression="follow the car",
            frame_id=f"f{i % frames:05d}",
            image_width=1600,
            image_height=900,
            target_box=[100.0, 100.0, 100.0, 100.0],
            target_category="vehicle.car",
        )
        row.update(overrides)
        rows.append(row)
    return rows


def write_split(folder: Path, rows: list[dict[str, Any]], split: str = "test", dataset: str = "demo") -> Path:
    """Write ``rows`` as ``folder/dataset/split.parquet`` (the prepare layout) and return the path."""
    path = folder / dataset / f"{split}.parquet"
    write_table(rows_to_table(rows), path, provenance(dataset, split, []))
    return path


def write_jsonl(path: Path, records: list[dict[str, Any]]) -> Path:
    """One JSON object per line."""
    path.write_text("".join(json.dumps(r) + "\n" for r in records), encoding="utf-8")
    return path


def perfect(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Predictions equal to the targets."""
    return [{"sample_id": r["sample_id"], "box": r["target_box"]} for r in rows]
