"""Pieces the model methods share: candidate filtering, crops, numbered boxes (captions: :mod:`methods.stages.caption`).

chosen = select_candidates(row["candidates"], max_candidates=16, min_score=0.2)
crop = crop_box(image, box, pad=0.1)
drawn = draw_numbered_boxes(image, [c["box"] for c in chosen])
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from methods.base import Option

CANDIDATE_OPTIONS: dict[str, Option] = {
    "max_candidates": Option(None, "keep at most this many candidates per row (highest score first); none: all", int),
    "min_score": Option(None, "drop candidates scoring below this (candidates without a score stay)", float),
}


def select_candidates(
    candidates: Sequence[Mapping[str, Any]] | None, max_candidates: int | None = None, min_score: float | None = None
) -> list[dict[str, Any]]:
    """The candidates a method shows the model: above ``min_score``, the best ``max_candidates``.

    The data order is kept (a stable sort by score, missing scores last, only when trimming).
    """
    chosen = [dict(c) for c in candidates or []]
    if min_score is not None:
        chosen = [c for c in chosen if c.get("score") is None or float(c["score"]) >= min_score]
    if max_candidates is not None and len(chosen) > max_candidates:
        order = sorted(
            range(len(chosen)),
            key=lambda i: (chosen[i].get("score") is None, -(chosen[i].get("score") or 0.0)),
        )[:max_candidates]
        chosen = [chosen[i] for i in sorted(order)]
    return chosen


def crop_box(image: Any, box: Sequence[float], pad: float = 0.1, min_side: int = 16) -> Any:
    """The image region of an xywh box with a margin of ``pad`` x size each side, at least ``min_side`` px."""
    x, y, w, h = (float(v) for v in box)
    cx, cy = x + w / 2, y + h / 2
    half_w = max(w * (1 + 2 * pad), min_side) / 2
    half_h = max(h * (1 + 2 * pad), min_side) / 2
    left = max(0, math.floor(cx - half_w))
    top = max(0, math.floor(cy - half_h))
    right = min(image.width, math.ceil(cx + half_w))
    bottom = min(image.height, math.ceil(cy + half_h))
    if right <= left:
        right = min(image.width, left + 1)
    if bottom <= top:
        bottom = min(image.height, top + 1)
    return image.crop((left, top, right, bottom))


def quote(text: str) -> str:
    """A string in the prompt's list syntax: single quotes, inner quotes escaped."""
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def number(value: float | None, digits: int = 1) -> str:
    """A number for a prompt (``None`` where missing)."""
    if value is None or not math.isfinite(float(value)):
        return "None"
    return f"{float(value):.{digits}f}"


_COLOURS = [
    (230, 25, 75),
    (60, 180, 75),
    (255, 225, 25),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
    (210, 245, 60),
    (250, 190, 212),
    (0, 128, 128),
    (220, 190, 255),
]


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


def draw_numbered_boxes(image: Any, boxes: Sequence[Sequence[float]], labels: Sequence[str] | None = None) -> Any:
    """A copy of ``image`` with each xywh box outlined and its number (or label) in a filled tag."""
    from PIL import ImageDraw

    drawn = image.convert("RGB").copy()
    draw = ImageDraw.Draw(drawn)
    width = max(2, round(drawn.width / 400))
    font = _font(max(12, drawn.height // 40))
    for index, box in enumerate(boxes):
        colour = _COLOURS[index % len(_COLOURS)]
        x, y, w, h = (float(v) for v in box)
        draw.rectangle([x, y, x + w, y + h], outline=colour, width=width)
        text = labels[index] if labels is not None else str(index)
        left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
        tag_w, tag_h = right - left + 6, bottom - top + 4
        tx = min(max(0.0, x), max(0.0, drawn.width - tag_w))
        ty = y - tag_h if y - tag_h >= 0 else y
        draw.rectangle([tx, ty, tx + tag_w, ty + tag_h], fill=colour)
        ink = (0, 0, 0) if sum(colour) > 450 else (255, 255, 255)
        draw.text((tx + 3 - left, ty + 2 - top), text, fill=ink, font=font)
    return drawn
