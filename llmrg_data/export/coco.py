"""A prepared split -> COCO/RefCOCO-style JSON that pycocotools' ``COCO`` and REFER-style code read.

    payload, stats = table_to_coco(table)            # dict, counts
    stats = export_coco("val.parquet", "val.json")   # atomic write

    from pycocotools.coco import COCO
    coco = COCO("val.json")                          # images, annotations, categories
    refs = coco.dataset["refs"]                      # one ref per expression

Layout:

- ``images``: one per ``frame_id`` (ids 1..N in order of first appearance): ``file_name`` (the
  row's ``image_path``, else the frame id), ``width``, ``height``, ``frame_id``.
- ``annotations``: the frame's candidates, once per frame (ids 1..M): ``bbox`` xywh float px,
  ``area`` = w*h, ``iscrowd`` 0, ``category_id``, plus ``candidate_id``, ``source``, ``score``
  (and ``center_3d`` where known). A target box that matches no candidate (rows without
  candidates, or candidates that are proposals) becomes its own annotation with
  ``source="target"`` (one per distinct target id, category and box in a frame); a target
  that is a candidate (``is_target`` with the same box) reuses that candidate's annotation.
- ``categories``: sorted category names (candidates' and targets'), ids 1..K; a missing
  category is ``"object"``.
- ``refs``: one per expression (RefCOCO's ref records): ``ref_id``, ``ann_id``, ``image_id``,
  ``category_id``, ``split``, ``file_name``, ``sent_ids`` and ``sentences``
  (``[{sent_id, sent, raw, tokens}]``), plus ``sample_id``. Rows without a target box are
  skipped by default (REFER-style readers need an ``ann_id``); ``keep_unlabelled=True`` keeps
  them with ``ann_id: null``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from llmrg_data.fileio import write_json_atomic

UNKNOWN_CATEGORY = "object"
_TOKEN = re.compile(r"[a-z0-9]+(?:'[a-z]+)?")


@dataclass
class CocoExportStats:
    """Counts of what was exported."""

    images: int = 0
    annotations: int = 0
    categories: int = 0
    refs: int = 0
    skipped_unlabelled: int = 0
    target_annotations: int = 0


def tokenize(sentence: str) -> list[str]:
    """Lower-case word tokens, as RefCOCO's ``tokens`` (punctuation dropped)."""
    return _TOKEN.findall(sentence.lower())


def _same_box(a: list[float], b: list[float]) -> bool:
    return all(abs(x - y) <= 1e-6 for x, y in zip(a, b))


def table_to_coco(
    table: pa.Table, keep_unlabelled: bool = False, info: Mapping[str, Any] | None = None
) -> tuple[dict[str, Any], CocoExportStats]:
    """The COCO/RefCOCO dict of a prepared table (see the module docstring) and its counts."""
    columns = ["sample_id", "split", "expression", "frame_id", "image_path", "image_width", "image_height"]
    columns += ["target_box", "target_category", "target_id", "candidates"]
    rows = table.select(columns).to_pylist()
    stats = CocoExportStats()
    names: set[str] = set()
    for row in rows:
        for candidate in row["candidates"] or []:
            names.add(candidate["category"] or UNKNOWN_CATEGORY)
        if row["target_box"] is not None:
            names.add(row["target_category"] or UNKNOWN_CATEGORY)
    category_ids = {name: index for index, name in enumerate(sorted(names), start=1)}
    images: list[dict[str, Any]] = []
    image_ids: dict[str, int] = {}
    annotations: list[dict[str, Any]] = []
    frame_anns: dict[str, dict[str, dict[str, Any]]] = {}  # frame -> candidate id -> annotation
    refs: list[dict[str, Any]] = []

    def add_annotation(image_id: int, box: list[float], category: str | None, **extra: Any) -> dict[str, Any]:
        annotation = {
            "id": len(annotations) + 1,
            "image_id": image_id,
            "category_id": category_ids[category or UNKNOWN_CATEGORY],
            "bbox": [float(v) for v in box],
            "area": float(box[2] * box[3]),
            "iscrowd": 0,
            **{k: v for k, v in extra.items() if v is not None},
        }
        annotations.append(annotation)
        return annotation

    for row in rows:
        frame = row["frame_id"]
        if frame not in image_ids:
            image_ids[frame] = len(images) + 1
            images.append(
                {
                    "id": image_ids[frame],
                    "file_name": row["image_path"] or frame,
                    "width": int(row["image_width"]),
                    "height": int(row["image_height"]),
                    "frame_id": frame,
                }
            )
            frame_anns[frame] = {}
            for candidate in row["candidates"] or []:
                frame_anns[frame][candidate["id"]] = add_annotation(
                    image_ids[frame],
                    candidate["box"],
                    candidate["category"],
                    candidate_id=candidate["id"],
                    source=candidate["source"],
                    score=candidate["score"],
                    center_3d=candidate.get("center_3d"),
                )
        image_id = image_ids[frame]
        target_box = row["target_box"]
        if target_box is None:
            if not keep_unlabelled:
                stats.skipped_unlabelled += 1
                continue
            ann_id, category = None, row["target_category"]
        else:
            match = None
            for candidate in row["candidates"] or []:
                if candidate.get("is_target") and _same_box(candidate["box"], target_box):
                    match = frame_anns[frame][candidate["id"]]
                    break
            if match is None:
                key = f"target:{row['target_id'] or ''}:{row['target_category']}:{','.join(f'{v:.6f}' for v in target_box)}"
                match = frame_anns[frame].get(key)
                if match is None:
                    match = add_annotation(
                        image_id, target_box, row["target_category"], source="target", target_id=row["target_id"]
                    )
                    frame_anns[frame][key] = match
                    stats.target_annotations += 1
            ann_id, category = match["id"], row["target_category"]
        if category is None and ann_id is not None:
            category_id = annotations[ann_id - 1]["category_id"]
        else:
            category_id = category_ids.get(category or UNKNOWN_CATEGORY)
        sent_id = len(refs) + 1
        refs.append(
            {
                "ref_id": len(refs) + 1,
                "ann_id": ann_id,
                "image_id": image_id,
                "category_id": category_id,
                "split": row["split"],
                "file_name": images[image_id - 1]["file_name"],
                "sent_ids": [sent_id],
                "sentences": [
                    {
                        "sent_id": sent_id,
                        "sent": " ".join(tokenize(row["expression"])),
                        "raw": row["expression"],
                        "tokens": tokenize(row["expression"]),
                    }
                ],
                "sample_id": row["sample_id"],
            }
        )
    categories = [{"id": i, "name": n, "supercategory": n.split(".")[0]} for n, i in category_ids.items()]
    stats.images, stats.annotations, stats.categories, stats.refs = (
        len(images),
        len(annotations),
        len(categories),
        len(refs),
    )
    payload = {
        "info": dict(info or {}),
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": categories,
        "refs": refs,
    }
    return payload, stats


def export_coco(data: str | Path, out: str | Path, keep_unlabelled: bool = False) -> CocoExportStats:
    """Read a prepared Parquet file and write its COCO/RefCOCO JSON to ``out`` atomically."""
    from llmrg_data.schema import read_table
    from llmrg_data.version import __version__

    table, meta = read_table(data)
    info = {
        "description": f"{meta.get('dataset', '')} {meta.get('split', '')} exported by llmrg-data".strip(),
        "version": __version__,
        "dataset": meta.get("dataset"),
        "split": meta.get("split"),
        "source": Path(data).name,
        "schema_version": meta.get("schema_version"),
        "bbox": "xywh float pixels, top-left origin",
    }
    payload, stats = table_to_coco(table, keep_unlabelled=keep_unlabelled, info=info)
    write_json_atomic(out, payload, indent=None)
    return stats
