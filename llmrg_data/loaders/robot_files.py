"""The files of a robot capture folder, read and checked (docs/robot.md has the layout).

    coco = read_coco(root / "annotations.json")      # a pycocotools COCO, every reference checked
    read_jsonl(path), read_cameras(path), read_capture(path), read_depth(path, w, h, scale)

Each broken record is one :class:`~llmrg_data.errors.InputError` naming the file and the record.
:func:`llmrg_data.loaders.robot.prepare_robot` puts them together.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import Container, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from llmrg_data.boxes import box_problem
from llmrg_data.errors import InputError
from llmrg_data.loaders.jsonfile import finite_number, read_json

DEFAULT_DEPTH_SCALE = 0.001  # metres per depth unit: uint16 millimetres
BOX_TOLERANCE = 0.01  # px: float round-off allowed past the image border
ANNOTATIONS = "annotations.json"


def read_depth(path: Path, width: int, height: int, scale: float) -> npt.NDArray[np.float64]:
    """A 16-bit depth PNG as metres (float64, 0 where no reading); checks its size against the image."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            mode, size = image.mode, image.size
            array = np.asarray(image)
    except (UnidentifiedImageError, OSError) as error:
        raise InputError(path, f"not a readable depth image ({error.__class__.__name__})") from None
    if mode not in ("I;16", "I;16B", "I;16L", "I"):
        raise InputError(path, f"depth image has mode {mode}, expected 16-bit single-channel (uint16 depth units)")
    if size != (width, height):
        raise InputError(path, f"depth map is {size[0]}x{size[1]}, its image is {width}x{height}")
    if array.min() < 0 or array.max() > 65535:
        raise InputError(path, "depth values outside the uint16 range")
    return array.astype(np.float64) * scale


def read_jsonl(path: Path) -> list[tuple[int, dict[str, Any]]]:
    """``(line number, object)`` for every non-blank line of a JSON Lines file."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise InputError(path, f"cannot read ({error.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(path, "not UTF-8 text") from None
    records = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise InputError(path, f"not valid JSON (column {error.colno})", f"line {number}") from None
        if not isinstance(record, dict):
            raise InputError(path, f"expected an object, got {type(record).__name__}", f"line {number}")
        records.append((number, record))
    return records


def _matrix(value: Any, path: Path, record: str) -> list[list[float]]:
    array = np.asarray(value, dtype=object)
    if array.shape != (3, 3):
        raise InputError(path, f"intrinsic must be a 3x3 matrix, got {value!r}", record)
    try:
        numbers = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(path, "intrinsic has non-numeric values", record) from None
    if not np.all(np.isfinite(numbers)) or numbers[0, 0] <= 0 or numbers[1, 1] <= 0:
        raise InputError(path, "intrinsic must be finite with positive focal lengths", record)
    return numbers.tolist()


def read_pose(value: Any, path: Path, record: str, name: str) -> dict[str, list[float]]:
    if not isinstance(value, Mapping):
        raise InputError(path, f"{name} must be an object with translation and rotation", record)
    out = {}
    for key, length in (("translation", 3), ("rotation", 4)):
        numbers = value.get(key)
        if not isinstance(numbers, list) or len(numbers) != length or not all(finite_number(v) for v in numbers):
            raise InputError(path, f"{name}.{key} must be {length} finite numbers, got {numbers!r}", record)
        out[key] = [float(v) for v in numbers]
    if math.isclose(float(np.linalg.norm(out["rotation"])), 0.0):
        raise InputError(path, f"{name}.rotation is a zero quaternion", record)
    return out


def _checked_id(path: Path, key: str, kind: str, index: int, record: Any, seen: Container[int]) -> str:
    """Where ``payload[key][index]`` (a ``kind``) is, once it is an object with an integer id not in ``seen``."""
    if not isinstance(record, dict) or not isinstance(record.get("id"), int):
        raise InputError(path, f"{kind} has no integer id", f"{key}[{index}]")
    where = f"{key}[{index}] (id {record['id']})"
    if record["id"] in seen:
        raise InputError(path, f"duplicate {kind} id {record['id']}", where)
    return where


def read_coco(path: Path) -> Any:
    """The COCO file checked for broken references, as a pycocotools ``COCO`` object."""
    from pycocotools.coco import COCO

    payload = read_json(path)
    if not isinstance(payload, dict):
        raise InputError(path, f"expected a COCO object, got {type(payload).__name__}")
    for key in ("images", "annotations", "categories"):
        if not isinstance(payload.get(key), list):
            raise InputError(path, f"has no {key!r} list (not a COCO detection file)")
    images: dict[int, dict[str, Any]] = {}
    names: set[str] = set()
    for index, image in enumerate(payload["images"]):
        where = _checked_id(path, "images", "image", index, image, images)
        if not isinstance(image.get("file_name"), str) or not image["file_name"]:
            raise InputError(path, "image has no file_name", where)
        if image["file_name"] in names:
            raise InputError(path, f"duplicate file_name {image['file_name']!r}", where)
        for key in ("width", "height"):
            if not isinstance(image.get(key), int) or image[key] <= 0:
                raise InputError(path, f"image {key} must be a positive integer, got {image.get(key)!r}", where)
        images[image["id"]] = image
        names.add(image["file_name"])
    categories: set[int] = set()
    for index, category in enumerate(payload["categories"]):
        if not isinstance(category, dict) or not isinstance(category.get("id"), int) or not category.get("name"):
            raise InputError(path, "category needs an integer id and a name", f"categories[{index}]")
        categories.add(category["id"])
    seen: set[int] = set()
    for index, annotation in enumerate(payload["annotations"]):
        where = _checked_id(path, "annotations", "annotation", index, annotation, seen)
        seen.add(annotation["id"])
        image = images.get(annotation.get("image_id"))
        if image is None:
            raise InputError(path, f"annotation is on image_id {annotation.get('image_id')!r}, not in images", where)
        if annotation.get("category_id") not in categories:
            raise InputError(path, f"category_id {annotation.get('category_id')!r} is not in categories", where)
        box = annotation.get("bbox")
        problem = box_problem(box)
        if problem:
            raise InputError(path, f"bbox {problem}", where)
        x, y, w, h = (float(v) for v in box)
        width, height = image["width"], image["height"]
        tol = BOX_TOLERANCE
        if x < -tol or y < -tol or x + w > width + tol or y + h > height + tol:
            raise InputError(
                path, f"bbox {list(box)} lies outside its {width}x{height} image {image['file_name']}", where
            )
    coco = COCO()
    coco.dataset = payload
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints "creating index..."
        coco.createIndex()
    return coco


def read_cameras(path: Path) -> dict[str, dict[str, Any]]:
    payload = read_json(path)
    if not isinstance(payload, dict) or not payload:
        raise InputError(path, "expected an object {camera name: {intrinsic: 3x3, ...}}")
    cameras: dict[str, dict[str, Any]] = {}
    for name, entry in payload.items():
        if not isinstance(entry, dict):
            raise InputError(path, "camera entry must be an object", name)
        camera: dict[str, Any] = {"intrinsic": _matrix(entry.get("intrinsic"), path, name), "extrinsic": None}
        if entry.get("extrinsic") is not None:
            camera["extrinsic"] = read_pose(entry["extrinsic"], path, name, "extrinsic")
        cameras[name] = camera
    return cameras


def read_capture(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    payload = read_json(path)
    if not isinstance(payload, dict):
        raise InputError(path, f"expected an object, got {type(payload).__name__}")
    scale = payload.get("depth_scale", DEFAULT_DEPTH_SCALE)
    if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not scale > 0:
        raise InputError(path, f"depth_scale must be a positive number (metres per unit), got {scale!r}")
    for key in ("name", "split", "taxonomy"):
        if key in payload and (not isinstance(payload[key], str) or not payload[key]):
            raise InputError(path, f"{key} must be a non-empty string")
    groups = payload.get("category_groups")
    if groups is not None:
        check_category_groups(groups, path)
    return payload


def check_category_groups(groups: Any, path: Path | None) -> dict[str, str]:
    """A ``{COCO category name: group}`` mapping, checked: an object of non-empty strings."""
    if not isinstance(groups, Mapping) or not all(
        isinstance(k, str) and k and isinstance(v, str) and v.strip() for k, v in groups.items()
    ):
        raise InputError(path, "category_groups must be an object {COCO category name: group name}")
    return {k: v.strip() for k, v in groups.items()}


def image_ref(value: Any, by_name: Mapping[str, int], images: Mapping[int, Any], path: Path, where: str) -> int:
    """The COCO image id an ``image`` field names (a file_name or an image id)."""
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise InputError(path, f"image must be a COCO file_name or image id, got {value!r}", where)
    if isinstance(value, int):
        if value not in images:
            raise InputError(path, f"image id {value} is not in {ANNOTATIONS}", where)
        return value
    # Accept the name with or without the images/ prefix (Label Studio writes file_name with it).
    for name in (value, value.removeprefix("images/"), f"images/{value}"):
        if name in by_name:
            return by_name[name]
    raise InputError(path, f"image {value!r} is not in {ANNOTATIONS}", where)
