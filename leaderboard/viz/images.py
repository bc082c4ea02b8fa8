"""Finding a row's image under ``--images`` and keeping count of the missing ones.

    path = resolve_image(Path("Talk2Car-Slim"), "images/img_val_0.jpg")   # ROOT or ROOT/images both work
    missing = MissingImages()
    missing.add("images/img_val_9.jpg", root)
    missing.line()        # "2 images missing under ROOT (e.g. ..., ...)"

A row's ``image_path`` is relative to the data root: Talk2Car-Slim rows say ``images/img_val_0.jpg``
(so ``--images`` may be the Slim root or its ``images/`` folder), nuScenes rows say
``samples/CAM_FRONT/...jpg`` (``--images`` is the nuScenes root).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import numpy as np
    from PIL import Image as PILImage

MISSING_EXAMPLES = 3


def check_images_root(root: str | Path) -> Path:
    """``root`` as a Path if it is an existing folder, else :class:`InputError`."""
    path = Path(root)
    if not path.exists():
        raise InputError(path, "images folder not found (pass the Talk2Car-Slim root, its images/ or a nuScenes root)")
    if not path.is_dir():
        raise InputError(path, "is not a folder (pass the Talk2Car-Slim root, its images/ or a nuScenes root)")
    return path


def image_candidates(root: Path, image_path: str) -> list[Path]:
    """The places ``image_path`` may be under ``root``, in the order they are tried."""
    relative = PurePosixPath(image_path.replace("\\", "/"))
    if relative.is_absolute() or ".." in relative.parts:
        return []
    places = [root / relative]
    parts = relative.parts
    if len(parts) > 1 and root.name == parts[0]:  # --images ROOT/images, path images/x.jpg
        places.append(root / PurePosixPath(*parts[1:]))
    if len(parts) > 1:  # a folder that holds the files directly
        places.append(root / parts[-1])
    return list(dict.fromkeys(places))


def resolve_image(root: str | Path, image_path: str | None) -> Path | None:
    """The existing file for a row's ``image_path`` under ``root``, or ``None`` when it is not there."""
    if not image_path:
        return None
    for place in image_candidates(Path(root), image_path):
        if place.is_file():
            return place
    return None


@dataclass
class MissingImages:
    """Samples whose image was not found: the count and the first few paths looked for."""

    root: Path | None = None
    count: int = 0
    examples: list[str] = field(default_factory=list)
    sample_ids: list[str] = field(default_factory=list)

    def add(self, sample_id: str, image_path: str | None, reason: str = "") -> None:
        """Record one sample whose image is missing (``image_path`` may be null in the data)."""
        self.count += 1
        self.sample_ids.append(sample_id)
        if len(self.examples) < MISSING_EXAMPLES:
            if image_path and self.root is not None:
                example = str(self.root / image_path)
            else:
                example = image_path or f"{sample_id} (no image_path in the data)"
            self.examples.append(f"{example} ({reason})" if reason else example)

    def line(self) -> str:
        """One line for a warning: the count and the first few paths."""
        where = f" under {self.root}" if self.root is not None else ""
        noun = "image" if self.count == 1 else "images"
        return f"{self.count} {noun} missing{where} (e.g. {', '.join(self.examples)}); skipped"

    def to_dict(self) -> dict[str, object]:
        """The JSON form written to the figure manifest and shown in the gallery."""
        return {"count": self.count, "examples": list(self.examples)}


def readable(path: Path) -> bool:
    """True when Pillow recognises the file's header (cheap: no pixels are decoded)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path):
            return True
    except (UnidentifiedImageError, OSError):
        return False


def open_rgb(path: Path) -> PILImage.Image:
    """Open an image as RGB; an unreadable file is :class:`InputError`."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            return image.convert("RGB")
    except (UnidentifiedImageError, OSError) as error:
        raise InputError(path, f"not a readable image ({error.__class__.__name__})") from None


def load_region(
    path: Path, region: tuple[float, float, float, float], max_width: int, image_size: tuple[int, int]
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Pixels of ``region`` (x0, y0, x1, y1 in the row's pixel frame), at most ``max_width`` wide.

    The file is rescaled to the row's ``image_width x image_height`` first when they differ, so
    boxes stay in the data's pixel frame. Returns the RGB array and the region actually cut.
    """
    import numpy as np
    from PIL import Image

    image = open_rgb(path)
    width, height = image_size
    if image.size != (width, height):
        image = image.resize((width, height), Image.Resampling.BILINEAR)
    x0, y0, x1, y1 = region
    box = (max(0, int(x0)), max(0, int(y0)), min(width, int(np.ceil(x1))), min(height, int(np.ceil(y1))))
    crop = image.crop(box)
    if crop.width > max_width:
        scale = max_width / crop.width
        crop = crop.resize((max_width, max(1, round(crop.height * scale))), Image.Resampling.LANCZOS)
    return np.asarray(crop), (float(box[0]), float(box[1]), float(box[2]), float(box[3]))
