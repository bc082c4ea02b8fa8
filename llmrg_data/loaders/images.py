"""Image sizes read from file headers, without decoding pixels."""

from __future__ import annotations

from pathlib import Path

from llmrg_data.errors import InputError


def image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image file, from its header (Pillow opens lazily)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            return int(image.width), int(image.height)
    except (UnidentifiedImageError, OSError) as error:
        raise InputError(path, f"not a readable image ({error.__class__.__name__})") from None
