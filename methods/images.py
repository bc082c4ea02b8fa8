"""Finding and loading the images of prepared rows.

Rows carry ``image_path`` relative to the data root (Talk2Car: the root holding ``images/``).
The root is, in order: ``--images ROOT`` / the ``images`` config key; the ``image_root`` recorded
in the data file's provenance (``options.image_root``) if it exists; else the first of the data
file's folder, its parent and its grandparent under which the first row's image exists.

    root = resolve_image_root(data_path, rows, explicit=None, provenance=meta)
    store = ImageStore(root)
    image = store.load(row)              # PIL RGB image (a few recent frames are kept in memory)
    store.sha256(row)                    # the file's sha256, the cache's image identity
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file


def _candidate_roots(data_path: Path, provenance: Mapping[str, Any]) -> list[Path]:
    roots: list[Path] = []
    recorded = (provenance.get("options") or {}).get("image_root") or provenance.get("image_root")
    if recorded:
        roots.append(Path(recorded))
    parent = data_path.resolve().parent
    roots.extend([parent, parent.parent, parent.parent.parent])
    return roots


def resolve_image_root(
    data_path: str | Path,
    rows: Sequence[Mapping[str, Any]],
    explicit: str | Path | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Path:
    """The folder the rows' ``image_path`` values are relative to; InputError when none is found."""
    data_path = Path(data_path)
    with_images = [row for row in rows if row.get("image_path")]
    if not with_images:
        raise InputError(data_path, "no row has an image_path, but this method reads images")
    first = with_images[0]
    if explicit is not None:
        root = Path(explicit)
        if not root.is_dir():
            raise InputError(root, "image root folder not found")
        if not (root / first["image_path"]).is_file():
            raise InputError(
                root / first["image_path"], f"image of sample {first['sample_id']} not found under images={root}"
            )
        return root
    tried = []
    for root in _candidate_roots(data_path, provenance or {}):
        if (root / first["image_path"]).is_file():
            return root
        tried.append(str(root))
    raise InputError(
        data_path,
        f"image {first['image_path']!r} of sample {first['sample_id']} not found under {', '.join(tried)}: "
        "set images=ROOT (the folder image_path is relative to)",
    )


def check_images(root: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Raise InputError naming the first row whose image is missing, with the count of missing ones."""
    missing = [row for row in rows if not row.get("image_path") or not (root / row["image_path"]).is_file()]
    if missing:
        row = missing[0]
        what = "has no image_path" if not row.get("image_path") else f"image {row['image_path']!r} not found"
        raise InputError(
            root, f"{what} ({len(missing)} of {len(rows)} rows miss their image)", f"sample {row['sample_id']}"
        )


class ImageStore:
    """Loads row images as RGB PIL images, keeping the most recent ``keep`` frames."""

    def __init__(self, root: str | Path, keep: int = 8) -> None:
        self.root = Path(root)
        self.keep = keep
        self._images: OrderedDict[str, Any] = OrderedDict()
        self._hashes: dict[str, str] = {}
        self._lock = threading.Lock()

    def path(self, row: Mapping[str, Any]) -> Path:
        """The image file of ``row``."""
        return self.root / row["image_path"]

    def load(self, row: Mapping[str, Any]) -> Any:
        """The row's image (RGB)."""
        from PIL import Image, UnidentifiedImageError

        key = row["image_path"]
        with self._lock:
            if key in self._images:
                self._images.move_to_end(key)
                return self._images[key]
        path = self.path(row)
        try:
            with Image.open(path) as handle:
                image = handle.convert("RGB")
        except (OSError, UnidentifiedImageError) as error:
            raise InputError(
                path, f"not a readable image ({type(error).__name__})", f"sample {row['sample_id']}"
            ) from None
        with self._lock:
            self._images[key] = image
            while len(self._images) > self.keep:
                self._images.popitem(last=False)
        return image

    def sha256(self, row: Mapping[str, Any]) -> str:
        """The sha256 of the row's image file (computed once per file)."""
        key = row["image_path"]
        with self._lock:
            if key in self._hashes:
                return self._hashes[key]
        digest = sha256_file(self.path(row))
        with self._lock:
            self._hashes[key] = digest
        return digest
