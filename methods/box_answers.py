"""Reading a box a VLM answers, in the convention declared for the run (never guessed).

    parse_box_answer("(100,200),(300,400)", "qwen2-vl", (1600, 900))   # box [160.0, 180.0, 320.0, 180.0], how "box_text"
    parse_box_answer('{"box_2d": [100, 250, 500, 750]}', "gemini", (1600, 900)).how   # "json"
    smart_resize(900, 1600)                                     # (896, 1596): Qwen's input size

Box conventions (``ANSWER_BOX_FORMATS``), declared per run, never guessed:

- ``qwen2-vl``: ``(x1,y1),(x2,y2)`` corners normalised to 0-1000 (inside ``<|box_start|>`` tokens
  or not), or ``[x1, y1, x2, y2]`` on 0-1000.
- ``qwen2.5-vl``: ``{"bbox_2d": [x1, y1, x2, y2]}`` in pixels of the model's resized input: the
  image is resized by Qwen's ``smart_resize`` (sides rounded to multiples of 28, area kept within
  ``[min_pixels, max_pixels]``; the processor defaults are 3,136 and 12,845,056), so the box is
  scaled by ``original / resized`` per axis.
- ``gemini``: ``{"box_2d": [ymin, xmin, ymax, xmax]}`` normalised to 0-1000.
- ``xyxy-pixels``: ``[x1, y1, x2, y2]`` pixels of the image as sent.
- ``xyxy-normalized``: ``[x1, y1, x2, y2]`` as fractions 0-1.

How a box was read (``ParsedBox.how``, the row's ``parse``; ``BOX_HOWS``): ``json`` when it came
from the format's keyed JSON object (``bbox_2d`` for qwen2.5-vl, ``box_2d`` for gemini),
``box_text`` when from the format's text convention anywhere in the reply (qwen2-vl's corner
pairs, or the first ``[x1, y1, x2, y2]`` list), ``none`` when no box was found
(``parse_failure``). A box read but empty after clipping to the image is ``invalid_box`` with
the ``how`` it was read by.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

from methods.records import INVALID_BOX, PARSE_FAILURE

ANSWER_BOX_FORMATS = ("qwen2-vl", "qwen2.5-vl", "gemini", "xyxy-pixels", "xyxy-normalized")
BOX_HOWS = ("json", "box_text", "none")
# Qwen2-VL/Qwen2.5-VL processor defaults for smart_resize: patch size x merge size, area bounds in pixels.
QWEN_FACTOR = 28
QWEN_MIN_PIXELS = 56 * 56
QWEN_MAX_PIXELS = 12845056
_FENCE = re.compile(r"```(?:json|JSON)?")
_NUMBER = r"-?\d+(?:\.\d+)?"
_FOUR = re.compile(rf"\[\s*({_NUMBER})\s*,\s*({_NUMBER})\s*,\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\]")
_CORNERS = re.compile(rf"\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)\s*,?\s*\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)")


def json_values(text: str) -> list[tuple[Any, int, int]]:
    """Every JSON value embedded in ``text`` (objects and arrays) with its span, in order of start."""
    decoder = json.JSONDecoder()
    values = []
    index = 0
    while index < len(text):
        start = min((i for i in (text.find("{", index), text.find("[", index)) if i >= 0), default=-1)
        if start < 0:
            break
        try:
            value, end = decoder.raw_decode(text, start)
        except ValueError:
            index = start + 1
            continue
        values.append((value, start, end))
        index = end
    return values


def smart_resize(
    height: int,
    width: int,
    factor: int = QWEN_FACTOR,
    min_pixels: int = QWEN_MIN_PIXELS,
    max_pixels: int = QWEN_MAX_PIXELS,
) -> tuple[int, int]:
    """Qwen2-VL/Qwen2.5-VL's input size ``(height, width)`` for an image (their ``smart_resize``)."""
    h_bar = max(factor, round(height / factor) * factor)
    w_bar = max(factor, round(width / factor) * factor)
    if h_bar * w_bar > max_pixels:
        beta = math.sqrt((height * width) / max_pixels)
        h_bar = max(factor, math.floor(height / beta / factor) * factor)
        w_bar = max(factor, math.floor(width / beta / factor) * factor)
    elif h_bar * w_bar < min_pixels:
        beta = math.sqrt(min_pixels / (height * width))
        h_bar = math.ceil(height * beta / factor) * factor
        w_bar = math.ceil(width * beta / factor) * factor
    return h_bar, w_bar


def _keyed_box(text: str, key: str) -> list[float] | None:
    for value, _, _ in json_values(_FENCE.sub("", text)):
        items = value if isinstance(value, list) else [value]
        for item in items:
            if isinstance(item, dict) and key in item:
                box = item[key]
                if isinstance(box, list) and len(box) == 4 and all(isinstance(v, (int, float)) for v in box):
                    return [float(v) for v in box]
    return None


def _four(text: str) -> list[float] | None:
    match = _FOUR.search(text)
    return [float(v) for v in match.groups()] if match else None


@dataclass(frozen=True)
class ParsedBox:
    """A box answer: the xywh box in original-image pixels or an error type, and how it was read."""

    box: list[float] | None
    error: str | None
    how: str  # "json", "box_text" or "none"


def parse_box_answer(
    text: str | None,
    box_format: str,
    image_size: tuple[int, int],
    *,
    sent_size: tuple[int, int] | None = None,
    min_pixels: int = QWEN_MIN_PIXELS,
    max_pixels: int = QWEN_MAX_PIXELS,
    factor: int = QWEN_FACTOR,
) -> ParsedBox:
    """An xywh box in original-image pixels from a VLM answer in ``box_format``, and how it was read.

    ``image_size`` is the original ``(width, height)``; ``sent_size`` the size of the image the
    model was given when it was downscaled before sending (default: the original).
    """
    if box_format not in ANSWER_BOX_FORMATS:
        raise ValueError(f"box_format must be one of {', '.join(ANSWER_BOX_FORMATS)}, got {box_format!r}")
    if not text or not text.strip():
        return ParsedBox(None, PARSE_FAILURE, "none")
    width, height = image_size
    how = "box_text"
    sent_w, sent_h = sent_size or image_size
    corners: list[float] | None
    if box_format == "qwen2-vl":
        match = _CORNERS.search(text)
        corners = [float(v) for v in match.groups()] if match else _four(text)
        if corners is not None:
            corners = [
                corners[0] * width / 1000,
                corners[1] * height / 1000,
                corners[2] * width / 1000,
                corners[3] * height / 1000,
            ]
    elif box_format == "qwen2.5-vl":
        keyed = _keyed_box(text, "bbox_2d")
        how = "json" if keyed else how
        corners = keyed or _four(text)
        if corners is not None:
            resized_h, resized_w = smart_resize(sent_h, sent_w, factor, min_pixels, max_pixels)
            sx, sy = width / resized_w, height / resized_h
            corners = [corners[0] * sx, corners[1] * sy, corners[2] * sx, corners[3] * sy]
    elif box_format == "gemini":
        keyed = _keyed_box(text, "box_2d")
        how = "json" if keyed else how
        raw = keyed or _four(text)
        corners = None
        if raw is not None:
            ymin, xmin, ymax, xmax = raw
            corners = [xmin * width / 1000, ymin * height / 1000, xmax * width / 1000, ymax * height / 1000]
    elif box_format == "xyxy-pixels":
        corners = _four(text)
        if corners is not None:
            sx, sy = width / sent_w, height / sent_h
            corners = [corners[0] * sx, corners[1] * sy, corners[2] * sx, corners[3] * sy]
    else:  # xyxy-normalized
        corners = _four(text)
        if corners is not None:
            corners = [corners[0] * width, corners[1] * height, corners[2] * width, corners[3] * height]
    if corners is None:
        return ParsedBox(None, PARSE_FAILURE, "none")
    x1, x2 = sorted((min(max(corners[0], 0.0), width), min(max(corners[2], 0.0), width)))
    y1, y2 = sorted((min(max(corners[1], 0.0), height), min(max(corners[3], 0.0), height)))
    if x2 - x1 <= 0 or y2 - y1 <= 0:
        return ParsedBox(None, INVALID_BOX, how)
    return ParsedBox([x1, y1, x2 - x1, y2 - y1], None, how)
