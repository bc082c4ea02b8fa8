"""Model-free reference methods: they need no model, no images and no extra install.

- ``oracle``: the candidate with the best IoU with the target, the upper bound the candidates allow.
- ``largest``: the candidate with the largest box area.
- ``center``: the candidate whose box centre is nearest the image centre.
- ``category-match``: the highest-scoring candidate of a category the expression names
  (nuScenes word lists in :mod:`llmrg_data.categories`; ties and missing scores go to the larger box).

    from methods import run_method
    summary = run_method("largest", "prepared/talk2car/val.parquet", "runs/largest.jsonl")
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from llmrg_data.boxes import iou_matrix_xywh
from llmrg_data.categories import category_group, mentioned_groups, mentioned_labels
from methods.base import Method
from methods.context import candidate_area, fallback_candidate
from methods.records import NO_CANDIDATES, NO_CATEGORY_MATCH, NO_TARGET, Prediction


class _ModelFree(Method):
    version = "1"
    thread_safe = True

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        return False

    def pick(self, row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]]) -> tuple[Any, str | None]:
        raise NotImplementedError

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        predictions = []
        for row in rows:
            candidates = row.get("candidates") or []
            if not candidates:
                predictions.append(Prediction(row["sample_id"], None, error=NO_CANDIDATES))
                continue
            chosen, error = self.pick(row, candidates)
            predictions.append(self.choose(row, candidates, chosen, error=error))
        return predictions


class Oracle(_ModelFree):
    """The candidate with the highest IoU with the target box (rows without a target get an error)."""

    name = "oracle"
    description = "Upper bound of the candidates: the candidate with the best IoU with the target."

    def pick(self, row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]]) -> tuple[Any, str | None]:
        target = row.get("target_box")
        if target is None:
            return None, NO_TARGET
        ious = iou_matrix_xywh([c["box"] for c in candidates], [target])[:, 0]
        best = max(range(len(candidates)), key=lambda i: (ious[i], candidate_area(candidates[i])))
        return candidates[best], None


class Largest(_ModelFree):
    """The candidate with the largest box."""

    name = "largest"
    description = "The candidate with the largest box area."

    def pick(self, row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]]) -> tuple[Any, str | None]:
        return fallback_candidate(candidates, "largest"), None


class Center(_ModelFree):
    """The candidate whose box centre is nearest the image centre (ties: the larger box)."""

    name = "center"
    description = "The candidate whose box centre is nearest the image centre."

    def pick(self, row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]]) -> tuple[Any, str | None]:
        cx, cy = row["image_width"] / 2.0, row["image_height"] / 2.0

        def key(candidate: Mapping[str, Any]) -> tuple[float, float]:
            x, y, w, h = candidate["box"]
            return ((x + w / 2 - cx) ** 2 + (y + h / 2 - cy) ** 2, -candidate_area(candidate))

        return min(candidates, key=key), None


class CategoryMatch(_ModelFree):
    """The highest-scoring candidate of the first category the expression names that is present."""

    name = "category-match"
    description = "The highest-scoring candidate of a category the expression names (else the fallback)."

    def pick(self, row: Mapping[str, Any], candidates: Sequence[Mapping[str, Any]]) -> tuple[Any, str | None]:
        groups = {category_group(c.get("category")) for c in candidates}
        for group in mentioned_groups(row["expression"]):
            if group in groups:
                return fallback_candidate(
                    [c for c in candidates if category_group(c.get("category")) == group], "highest_score"
                ), None
        # labels outside the driving vocabulary (a robot capture's own COCO categories): the label as a word
        unknown = [
            str(c["category"]) for c in candidates if c.get("category") and category_group(c["category"]) is None
        ]
        for label in mentioned_labels(row["expression"], unknown):
            return fallback_candidate([c for c in candidates if c.get("category") == label], "highest_score"), None
        return None, NO_CATEGORY_MATCH
