"""Pieces the model methods share: candidate filtering, crops, captions, numbered boxes.

chosen = select_candidates(row["candidates"], max_candidates=16, min_score=0.2)
crop = crop_box(image, box, pad=0.1)
captions = caption_candidates(ctx, [(row, candidate), ...], name_of, role="vlm")   # cached per crop
drawn = draw_numbered_boxes(image, [c["box"] for c in chosen])
"""

from __future__ import annotations

import math
from collections.abc import Container, Mapping, Sequence
from typing import Any

from llmrg_data.categories import display_name
from methods.backends.base import BackendError
from methods.base import Option
from methods.context import MethodContext

CANDIDATE_OPTIONS: dict[str, Option] = {
    "max_candidates": Option(None, "keep at most this many candidates per row (highest score first); none: all", int),
    "min_score": Option(None, "drop candidates scoring below this (candidates without a score stay)", float),
}
CAPTION_OPTIONS: dict[str, Option] = {
    "captions": Option("vlm", "caption each candidate crop with the VLM, or none (names only)", str, ("vlm", "none")),
    "crop_pad": Option(0.1, "crop margin as a fraction of the box size, each side", float),
    "caption_max_tokens": Option(64, "token limit of one caption", int),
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


def clean_caption(text: str, limit: int = 160) -> str:
    """A model caption on one line, without surrounding quotes, at most ``limit`` characters."""
    line = next((part.strip() for part in text.strip().splitlines() if part.strip()), "")
    line = line.strip().strip("\"'`").strip()
    if line.lower().startswith(("caption:", "answer:")):
        line = line.split(":", 1)[1].strip().strip("\"'")
    return line[:limit]


def caption_key(ctx: MethodContext, role: str, row: Mapping[str, Any], candidate: Mapping[str, Any], name: str) -> str:
    """The cache key of one crop's caption: (image sha256, box, the captioner's identity with its token
    limit, caption prompt sha256, crop margin, object name). The role is not in it, so LLM-RG's ``vlm``
    and boxes-captions-vlm's ``captioner`` share captions when they are the same model on the same crops;
    the identity holds the weights hash (or served model and fingerprint), dtype and image encoding
    (:meth:`MethodContext.identity`)."""
    if ctx.images is None:
        raise RuntimeError("captions need images")
    return ctx.cache.key(
        "caption",
        ctx.images.sha256(row),
        ctx.cache.box_key(candidate["box"]),
        caption_identity(ctx, role),
        ctx.prompts.get("llm_rg_caption").sha256,
        float(ctx.options.get("crop_pad", 0.1)),
        name,
    )


def caption_identity(ctx: MethodContext, role: str) -> dict[str, Any]:
    """The captioner's identity record with the caption token limit in place of the role's."""
    return {**ctx.identity(role), "max_tokens": caption_max_tokens(ctx)}


def caption_max_tokens(ctx: MethodContext) -> int:
    """The caption token limit (the ``caption_max_tokens`` option)."""
    return int(ctx.options.get("caption_max_tokens", 64))


def caption_candidates(
    ctx: MethodContext,
    items: Sequence[tuple[Mapping[str, Any], Mapping[str, Any]]],
    name_of: Any,
    role: str = "vlm",
    keys_out: list[str] | None = None,
) -> list[str]:
    """A caption per (row, candidate), from the disk cache or ``role``'s model ('' where the call failed);
    ``keys_out`` receives the caption cache keys in the same order."""
    if not items:
        return []
    if ctx.images is None:
        raise RuntimeError("captions need images")
    prompt = ctx.prompts.get("llm_rg_caption")
    pad = float(ctx.options.get("crop_pad", 0.1))
    keys = [caption_key(ctx, role, row, candidate, name_of(candidate)) for row, candidate in items]
    if keys_out is not None:
        keys_out.extend(keys)
    captions: dict[str, str] = {}
    todo: dict[str, int] = {}
    for index, key in enumerate(keys):
        if key in captions or key in todo:
            ctx.cache.count_hit("captions")
            continue
        cached = ctx.cache.get("captions", key)
        if cached is not None:
            captions[key] = str(cached)
        else:
            todo[key] = index
    if todo:
        conversations = []
        for index in todo.values():
            row, candidate = items[index]
            crop = crop_box(ctx.images.load(row), candidate["box"], pad)
            text = prompt.render(name=name_of(candidate))
            conversations.append(
                [{"role": "user", "content": [{"type": "image", "image": crop}, {"type": "text", "text": text}]}]
            )
        replies = ctx.chat(role, conversations, max_tokens=caption_max_tokens(ctx))
        for key, reply in zip(todo, replies):
            if isinstance(reply, BackendError):
                captions[key] = ""
                continue
            captions[key] = clean_caption(reply)
            ctx.cache.put("captions", key, captions[key], role=role, identity=caption_identity(ctx, role))
    return [captions[key] for key in keys]


def captions_by_row(
    ctx: MethodContext,
    rows: Sequence[Mapping[str, Any]],
    candidate_sets: Sequence[Sequence[Mapping[str, Any]]],
    skip: Container[int] = (),
    role: str = "vlm",
    keys_out: dict[int, list[str]] | None = None,
) -> dict[int, list[str]]:
    """Each row's candidate captions in candidate order, by row index (rows in ``skip`` left out).

    ``role``'s captions of the candidate crops (:func:`caption_candidates`) with ``captions = "vlm"``,
    else an empty caption per candidate. ``keys_out`` receives each row's caption cache keys.
    """
    pairs = [(i, c) for i, cs in enumerate(candidate_sets) if i not in skip for c in cs]
    keys: list[str] = []
    if ctx.options["captions"] == "vlm":
        captions = caption_candidates(
            ctx, [(rows[i], c) for i, c in pairs], lambda c: display_name(c.get("category")), role, keys
        )
    else:
        captions = [""] * len(pairs)
    if keys_out is not None:
        for (i, _), key in zip(pairs, keys):
            keys_out.setdefault(i, []).append(key)
    by_row: dict[int, list[str]] = {}
    for (i, _), caption in zip(pairs, captions):
        by_row.setdefault(i, []).append(caption)
    return by_row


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
