"""Stage (C) of LLM-RG, shared with the VLM baselines: a caption per candidate crop, cached on disk.

    captions = caption_candidates(ctx, [(row, candidate), ...], name_of, role="vlm")   # cached per crop
    by_row = captions_by_row(ctx, rows, candidate_sets)        # row index -> captions in candidate order

A VLM describes each candidate's crop (colour, material, shape, affordances, orientation, state)
with the ``llm_rg_caption`` prompt; ``captions = "none"`` gives empty captions instead.
"""

from __future__ import annotations

from collections.abc import Container, Mapping, Sequence
from typing import Any

from llmrg_data.categories import display_name
from methods.backends.base import BackendError
from methods.base import Option
from methods.common import crop_box
from methods.context import MethodContext

CAPTION_OPTIONS: dict[str, Option] = {
    "captions": Option("vlm", "caption each candidate crop with the VLM, or none (names only)", str, ("vlm", "none")),
    "crop_pad": Option(0.1, "crop margin as a fraction of the box size, each side", float),
    "caption_max_tokens": Option(64, "token limit of one caption", int),
}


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
