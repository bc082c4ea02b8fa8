"""Drawing one sample: boxes on the image (matplotlib for figures, Pillow for gallery thumbnails).

    style = PanelStyle(font_size=7, candidates=True, reasoning=True)
    draw_boxes(ax, row, style)                     # on an axes whose data frame is the image's pixels
    lines = caption_lines(row, style, width_pt=160)  # the caption, wrapped to fit: [(text, weight), ...]
    thumb = draw_thumbnail(image, row, region, width=320)   # a Pillow image for the gallery

Colours: ground truth red, the prediction green (the LLM-RG paper's convention), a second
method's prediction blue and dashed, candidates thin yellow with their ids; the chosen candidate's
id is in the caption. The ground truth is drawn wider and under the prediction, so both stay
visible when they coincide.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from leaderboard.viz.kinds import as_box, candidate_list, chosen_candidate, is_missing

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from PIL import Image as PILImage

GT_COLOR = "#e41a1c"
PRED_COLOR = "#00c853"
OTHER_COLOR = "#2979ff"
CANDIDATE_COLOR = "#ffd600"
FONT_FAMILY = "DejaVu Sans"
SHORT_KINDS = {
    "parse_failure": "parse failure",
    "wrong_object": "wrong object",
    "no_candidate_matched": "no candidate matched",
    "loose_box": "loose box",
}


@dataclass
class PanelStyle:
    """How a panel looks; the same style for every panel of a figure keeps fonts and sizes consistent."""

    font_size: float = 7.0
    box_width: float = 1.6  # points; the prediction is drawn at 0.7 of it, on top
    candidates: bool = False
    max_candidates: int = 12  # most candidates drawn (highest score first; the chosen and target always)
    reasoning: bool = False
    reasoning_lines: int = 2
    expression_lines: int = 3
    show_id: bool = False
    letters: bool = False
    crop_margin: float | None = None  # None: the whole frame; else the boxes' union grown by this fraction
    name_a: str = "A"
    name_b: str = "B"


def _fmt_iou(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{float(value):.2f}"


def text_width(text: str, font_size: float, weight: str = "normal") -> float:
    """Width of ``text`` in points, set in :data:`FONT_FAMILY` at ``font_size`` (``weight``: normal, bold, italic)."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import text_to_path

    prop = FontProperties(
        family=FONT_FAMILY,
        size=font_size,
        weight="bold" if weight == "bold" else "normal",
        style="italic" if weight == "italic" else "normal",
    )
    return float(text_to_path.get_text_width_height_descent(text, prop, ismath=False)[0])


def wrap_text(text: str, width_pt: float, lines: int, font_size: float, weight: str = "normal") -> list[str]:
    """``text`` broken into at most ``lines`` lines no wider than ``width_pt``; an ellipsis marks a cut."""
    words = text.split()
    out: list[str] = []
    current = ""
    for word in words:
        trial = f"{current} {word}" if current else word
        if not current or text_width(trial, font_size, weight) <= width_pt:
            current = trial
            continue
        out.append(current)
        current = word
    out.append(current)
    out = [_fit(line, width_pt, font_size, weight) for line in out]
    if len(out) > lines:
        out = out[:lines]
        out[-1] = _fit(out[-1] + "\u2026", width_pt, font_size, weight, force_ellipsis=True)
    return out


def _fit(line: str, width_pt: float, font_size: float, weight: str, force_ellipsis: bool = False) -> str:
    """``line`` shortened (with an ellipsis) until it fits ``width_pt``."""
    if text_width(line, font_size, weight) <= width_pt:
        return line
    body = line.rstrip("\u2026")
    while len(body) > 1 and text_width(body + "\u2026", font_size, weight) > width_pt:
        body = body[:-1]
    return body.rstrip() + "\u2026"


def status_text(row: Mapping[str, Any], style: PanelStyle, compare: bool = False) -> list[str]:
    """The result line(s) of a panel: IoU, hit or miss with its error kind, and the group label."""
    parts = []
    group = row.get("group")
    if isinstance(group, str) and group:
        parts.append(group)
    if compare:
        head = ", ".join(parts)
        a = f"{style.name_a}: IoU {_fmt_iou(row.get('iou'))} {'hit' if row.get('hit') else 'miss'}"
        b = f"{style.name_b}: IoU {_fmt_iou(row.get('iou_b'))} {'hit' if row.get('hit_b') else 'miss'}"
        return [head, f"{a} \u00b7 {b}"] if head else [a, b]
    verdict = "hit" if row.get("hit") else "miss"
    kind = row.get("error_kind")
    if not row.get("hit") and isinstance(kind, str) and kind in SHORT_KINDS:
        verdict += f": {SHORT_KINDS[kind]}"
    parts.append(f"IoU {_fmt_iou(row.get('iou'))} \u00b7 {verdict}")
    return [" \u00b7 ".join(parts)]


def caption_lines(
    row: Mapping[str, Any], style: PanelStyle, width_pt: float, letter: str = "", compare: bool = False
) -> list[tuple[str, str]]:
    """The caption of a panel as ``(text, weight)`` lines, each fitting ``width_pt`` points."""
    size = style.font_size

    def wrap(text: str, lines: int, weight: str = "normal") -> list[str]:
        return wrap_text(text, width_pt, lines, size, weight)

    expression = f"\u201c{row.get('expression') or ''}\u201d"
    if letter:
        expression = f"({letter}) {expression}"
    out = [(line, "normal") for line in wrap(expression, style.expression_lines)]
    for line in status_text(row, style, compare):
        out.extend((part, "bold") for part in wrap(line, 2, "bold"))
    if style.show_id:
        out.append((wrap(f"id {row.get('sample_id')}", 1)[0], "normal"))
    if style.candidates or style.reasoning:
        object_id = row.get("object_id")
        if not is_missing(object_id):
            out.append((wrap(f"chosen: {object_id}", 1)[0], "normal"))
        elif not is_missing(row.get("error")):
            out.append((wrap(f"error: {row.get('error')}", 1)[0], "normal"))
    if style.reasoning and not is_missing(row.get("reasoning")):
        for line in wrap(f"reasoning: {row.get('reasoning')}", style.reasoning_lines, "italic"):
            out.append((line, "italic"))
    return out


def shown_candidates(row: Mapping[str, Any], limit: int) -> list[Mapping[str, Any]]:
    """The candidates to draw: the chosen and target ones, then the highest-scoring, at most ``limit``."""
    candidates = [c for c in candidate_list(row.get("candidates")) if as_box(c.get("box")) is not None]
    chosen = chosen_candidate(candidates, row.get("object_id"), as_box(row.get("pred_box")))

    def rank(candidate: Mapping[str, Any]) -> tuple[int, float]:
        first = candidate is chosen or candidate.get("is_target") is True
        score = candidate.get("score")
        value = float(score) if isinstance(score, (int, float)) and not math.isnan(score) else -1.0
        return (0 if first else 1, -value)

    return sorted(candidates, key=rank)[: max(0, limit)]


def panel_region(row: Mapping[str, Any], margin: float | None, aspect: float) -> tuple[float, float, float, float]:
    """The part of the image a panel shows (x0, y0, x1, y1): the frame, or the boxes' union grown by ``margin``.

    A crop keeps ``aspect`` (height / width) so every panel of a grid has the same shape.
    """
    width, height = float(row["image_width"]), float(row["image_height"])
    if margin is None:
        return (0.0, 0.0, width, height)
    boxes = [
        b for b in (as_box(row.get("target_box")), as_box(row.get("pred_box")), as_box(row.get("pred_box_b"))) if b
    ]
    if not boxes:
        return (0.0, 0.0, width, height)
    x0 = min(b[0] for b in boxes)
    y0 = min(b[1] for b in boxes)
    x1 = max(b[0] + b[2] for b in boxes)
    y1 = max(b[1] + b[3] for b in boxes)
    w = max(x1 - x0, 16.0) * (1 + 2 * margin)
    h = max(y1 - y0, 16.0) * (1 + 2 * margin)
    if h / w < aspect:
        h = w * aspect
    else:
        w = h / aspect
    shrink = min(1.0, width / w, height / h)  # keep the aspect when the image is too small for the crop
    w, h = w * shrink, h * shrink
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    left = min(max(0.0, cx - w / 2), width - w)
    top = min(max(0.0, cy - h / 2), height - h)
    return (left, top, left + w, top + h)


def draw_boxes(ax: Axes, row: Mapping[str, Any], style: PanelStyle, compare: bool = False) -> None:
    """Draw the candidates, the ground truth and the prediction(s) on ``ax`` (image pixel coordinates)."""
    from matplotlib.patches import Rectangle

    if style.candidates:
        for candidate in shown_candidates(row, style.max_candidates):
            x, y, w, h = as_box(candidate.get("box")) or (0.0, 0.0, 0.0, 0.0)
            ax.add_patch(
                Rectangle((x, y), w, h, fill=False, edgecolor=CANDIDATE_COLOR, linewidth=style.box_width * 0.45)
            )
            ax.text(
                x,
                y,
                str(candidate.get("id")),
                fontsize=style.font_size * 0.7,
                color="black",
                va="bottom",
                ha="left",
                clip_on=True,
                bbox={"facecolor": CANDIDATE_COLOR, "edgecolor": "none", "pad": 0.6, "alpha": 0.85},
            )
    target = as_box(row.get("target_box"))
    if target is not None:
        ax.add_patch(
            Rectangle(
                (target[0], target[1]), target[2], target[3], fill=False, edgecolor=GT_COLOR, linewidth=style.box_width
            )
        )
    if compare:
        other = as_box(row.get("pred_box_b"))
        if other is not None:
            ax.add_patch(
                Rectangle(
                    (other[0], other[1]),
                    other[2],
                    other[3],
                    fill=False,
                    edgecolor=OTHER_COLOR,
                    linewidth=style.box_width * 0.7,
                    linestyle=(0, (3, 1.5)),
                )
            )
    pred = as_box(row.get("pred_box"))
    if pred is not None:
        ax.add_patch(
            Rectangle(
                (pred[0], pred[1]), pred[2], pred[3], fill=False, edgecolor=PRED_COLOR, linewidth=style.box_width * 0.7
            )
        )


def _rgb(color: str) -> tuple[int, int, int]:
    return int(color[1:3], 16), int(color[3:5], 16), int(color[5:7], 16)


def draw_thumbnail(
    image: PILImage.Image,
    row: Mapping[str, Any],
    region: tuple[float, float, float, float],
    width: int,
    line: int = 3,
) -> PILImage.Image:
    """The ``region`` of ``image`` (in the row's pixel frame) scaled to ``width`` px, with the boxes drawn."""
    from PIL import Image, ImageDraw

    x0, y0, x1, y1 = region
    crop = image.crop((int(x0), int(y0), int(math.ceil(x1)), int(math.ceil(y1))))
    scale = width / max(1, crop.width)
    thumb = crop.resize((width, max(1, round(crop.height * scale))), Image.Resampling.LANCZOS)
    draw = ImageDraw.Draw(thumb)

    def rect(box: list[float] | None, color: str, size: int) -> None:
        if box is None:
            return
        left = (box[0] - int(x0)) * scale
        top = (box[1] - int(y0)) * scale
        draw.rectangle(
            [left, top, left + max(1.0, box[2] * scale), top + max(1.0, box[3] * scale)],
            outline=_rgb(color),
            width=size,
        )

    rect(as_box(row.get("target_box")), GT_COLOR, line + 1)
    rect(as_box(row.get("pred_box")), PRED_COLOR, line)
    return thumb
