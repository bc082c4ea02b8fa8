"""Reading model answers: an object id, a list of categories, or a box in a declared convention.

    parse_id('{"reasoning": "...", "id": 3}', n=5)      # ParsedId(index=3, error=None, how="json")
    parse_id("... so the answer: 2", n=5)                 # how="pattern" (the last "answer/id: N")
    parse_id("I pick 7", n=5)                             # index=None, error="id_out_of_range"
    parse_categories('["car", "tree"]')                   # ["car", "tree"]
    parse_box("(100,200),(300,400)", "qwen2-vl", (1600, 900))   # xywh pixels of the original image

Id answers are tried as JSON first (an object with ``id``/``answer``/``index``/``object_id``, the
last such object in the text), else the last ``answer: N`` / ``id: N`` / ``answer is N`` phrase,
else the first integer; no integer at all is ``parse_failure``, an integer outside ``0..n-1`` is
``id_out_of_range``.

Box conventions (``BOX_FORMATS``), declared per run, never guessed:

- ``qwen2-vl``: ``(x1,y1),(x2,y2)`` corners normalised to 0-1000 (inside ``<|box_start|>`` tokens
  or not), or ``[x1, y1, x2, y2]`` on 0-1000.
- ``qwen2.5-vl``: ``{"bbox_2d": [x1, y1, x2, y2]}`` in pixels of the model's resized input: the
  image is resized by Qwen's ``smart_resize`` (sides rounded to multiples of 28, area kept within
  ``[min_pixels, max_pixels]``; the processor defaults are 3,136 and 12,845,056), so the box is
  scaled by ``original / resized`` per axis.
- ``gemini``: ``{"box_2d": [ymin, xmin, ymax, xmax]}`` normalised to 0-1000.
- ``xyxy-pixels``: ``[x1, y1, x2, y2]`` pixels of the image as sent.
- ``xyxy-normalized``: ``[x1, y1, x2, y2]`` as fractions 0-1.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

from methods.base import ID_OUT_OF_RANGE, INVALID_BOX, PARSE_FAILURE

ID_KEYS = ("id", "answer", "object_id", "index", "final_id", "final_answer", "choice", "box_id", "object")
REASONING_KEYS = ("reasoning", "reason", "thought", "thoughts", "explanation", "rationale", "analysis")
BOX_FORMATS = ("qwen2-vl", "qwen2.5-vl", "gemini", "xyxy-pixels", "xyxy-normalized")

ID_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"reasoning": {"type": "string"}, "id": {"type": "integer"}},
    "required": ["reasoning", "id"],
    "additionalProperties": False,
}
CATEGORIES_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"categories": {"type": "array", "items": {"type": "string"}}},
    "required": ["categories"],
    "additionalProperties": False,
}

# Words that mark a free-text reply as a refusal or a sentence, not a list of categories.
_NOT_A_CATEGORY = frozenset(
    "i you we it is are was nothing none no not cannot can't sorry unknown unsure answer there this that".split()
)
_FENCE = re.compile(r"```(?:json|JSON)?")
_PATTERN = re.compile(
    r"(?:final\s+answer|answer|object\s+id|box\s+id|\bid|index)\s*(?:is|=|:|-)?\s*[\[\(#\"']*\s*(-?\d+)\b",
    re.IGNORECASE,
)
_INTEGER = re.compile(r"(?<![\d.])-?\d+(?![\d.]*\d)")
_NUMBER = r"-?\d+(?:\.\d+)?"
_FOUR = re.compile(rf"\[\s*({_NUMBER})\s*,\s*({_NUMBER})\s*,\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\]")
_CORNERS = re.compile(rf"\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)\s*,?\s*\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)")


@dataclass(frozen=True)
class ParsedId:
    """The outcome of reading an id: the 0-based index or an error type, and how it was read."""

    index: int | None
    error: str | None
    how: str  # "json", "pattern", "integer" or "none"
    reasoning: str | None = None


def _json_values(text: str) -> list[Any]:
    """Every JSON value embedded in ``text`` (objects and arrays), in order of their start."""
    text = _FENCE.sub("", text)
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
        values.append(value)
        index = end
    return values


def _as_int(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str):
        match = re.fullmatch(r"\s*[\[\(#]?\s*(-?\d+)\s*[\]\)]?\s*", value)
        return int(match.group(1)) if match else None
    if isinstance(value, list) and len(value) == 1:
        return _as_int(value[0])
    return None


def _checked(index: int, n: int, how: str, reasoning: str | None) -> ParsedId:
    if 0 <= index < n:
        return ParsedId(index, None, how, reasoning)
    return ParsedId(None, ID_OUT_OF_RANGE, how, reasoning)


def parse_id(text: str | None, n: int) -> ParsedId:
    """Read a 0-based candidate index from a model's answer (see the module docstring)."""
    if not text or not text.strip():
        return ParsedId(None, PARSE_FAILURE, "none")
    for value in reversed(_json_values(text)):
        if isinstance(value, dict):
            lowered = {str(k).lower(): v for k, v in value.items()}
            key = next((k for k in ID_KEYS if k in lowered), None)
            if key is None:
                continue
            reasoning = next((str(lowered[k]) for k in REASONING_KEYS if lowered.get(k) is not None), None)
            index = _as_int(lowered[key])
            if index is None:
                return ParsedId(None, PARSE_FAILURE, "json", reasoning)
            return _checked(index, n, "json", reasoning)
    matches = list(_PATTERN.finditer(text))
    if matches:
        last = matches[-1]
        reasoning = text[: last.start()].strip() or None
        return _checked(int(last.group(1)), n, "pattern", reasoning)
    first = _INTEGER.search(text)
    if first:
        return _checked(int(first.group(0)), n, "integer", None)
    return ParsedId(None, PARSE_FAILURE, "none")


def parse_categories(text: str | None, limit: int = 8) -> list[str]:
    """Object categories from an answer: a JSON list or ``{"categories": [...]}``, else comma/line separated."""
    if not text:
        return []
    found: list[str] = []
    for value in _json_values(text):
        if isinstance(value, dict):
            value = next((value[k] for k in ("categories", "objects", "labels", "names") if k in value), None)
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            found = [v for v in value if v.strip()]
            break
    if not found:
        body = _FENCE.sub("", text)
        body = body.split(":", 1)[1] if ":" in body.splitlines()[0] else body
        pieces = re.split(r"[,\n;]", body)
        found = [re.sub(r"^[\s\-\*\d\.\)\"'\[]+|[\s\"'\]\.]+$", "", p) for p in pieces]
        found = [re.sub(r"^(?:the|a|an)\s+", "", p, flags=re.IGNORECASE) for p in found]
        found = [
            p
            for p in found
            if p
            and len(p.split()) <= 3
            and re.fullmatch(r"[A-Za-z][A-Za-z \-]*", p)
            and not _NOT_A_CATEGORY & set(p.lower().split())
        ]
    unique: list[str] = []
    for name in found:
        clean = " ".join(name.lower().split())
        if clean and clean not in unique:
            unique.append(clean)
    return unique[:limit]


def smart_resize(
    height: int, width: int, factor: int = 28, min_pixels: int = 56 * 56, max_pixels: int = 12845056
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
    for value in _json_values(text):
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


def parse_box(
    text: str | None,
    box_format: str,
    image_size: tuple[int, int],
    *,
    sent_size: tuple[int, int] | None = None,
    min_pixels: int = 56 * 56,
    max_pixels: int = 12845056,
    factor: int = 28,
) -> tuple[list[float] | None, str | None]:
    """An xywh box in original-image pixels from a VLM answer in ``box_format``, or ``(None, error)``.

    ``image_size`` is the original ``(width, height)``; ``sent_size`` the size of the image the
    model was given when it was downscaled before sending (default: the original).
    """
    if box_format not in BOX_FORMATS:
        raise ValueError(f"box_format must be one of {', '.join(BOX_FORMATS)}, got {box_format!r}")
    if not text or not text.strip():
        return None, PARSE_FAILURE
    width, height = image_size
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
        corners = _keyed_box(text, "bbox_2d") or _four(text)
        if corners is not None:
            resized_h, resized_w = smart_resize(sent_h, sent_w, factor, min_pixels, max_pixels)
            sx, sy = width / resized_w, height / resized_h
            corners = [corners[0] * sx, corners[1] * sy, corners[2] * sx, corners[3] * sy]
    elif box_format == "gemini":
        raw = _keyed_box(text, "box_2d") or _four(text)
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
        return None, PARSE_FAILURE
    x1, x2 = sorted((min(max(corners[0], 0.0), width), min(max(corners[2], 0.0), width)))
    y1, y2 = sorted((min(max(corners[1], 0.0), height), min(max(corners[3], 0.0), height)))
    if x2 - x1 <= 0 or y2 - y1 <= 0:
        return None, INVALID_BOX
    return [x1, y1, x2 - x1, y2 - y1], None
