"""A synthetic robot capture folder: rendered frames, depth, COCO boxes, referring expressions.

Used by the tests and by ``llmrg-data demo``. Every file follows the capture-folder layout of
:mod:`llmrg_data.loaders.robot` (docs/robot.md), so ``prepare robot`` reads it like a lab's own.

    root = generate_robot_capture(Path("capture"), n_images=8, seed=0)

Each frame shows 3-5 coloured objects (cups, boxes, balls, bottles) standing 1-4 m in front of a
640x480 depth camera, one per horizontal slot so none occludes another. The depth PNG holds the
object's depth (mm) over its box and a 5 m wall elsewhere, with a few missing readings (0). The
ground-truth 3D centres are kept in each COCO annotation's extra ``center_3d`` field.
Expressions name an object by colour, by its place among its kind (left/right) or by distance.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from llmrg_data.loaders.robot import box_pixel_ranges

WIDTH, HEIGHT = 640, 480
INTRINSIC = [[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]]
CATEGORIES = {"cup": (0.09, 0.11), "box": (0.35, 0.25), "ball": (0.22, 0.22), "bottle": (0.08, 0.25)}
COLOURS = {"red": (200, 40, 40), "green": (40, 160, 60), "blue": (40, 70, 200), "yellow": (220, 200, 40)}
WALL_MM = 5000
START_TIME = 1_700_000_000_000_000  # microseconds


def _objects(rng: np.random.Generator) -> list[dict[str, Any]]:
    count = int(rng.integers(3, 6))
    slots = np.linspace(-0.42, 0.42, count)  # fraction of the horizontal field of view
    objects = []
    for slot in slots:
        category = str(rng.choice(list(CATEGORIES)))
        colour = str(rng.choice(list(COLOURS)))
        width, height = CATEGORIES[category]
        z = float(rng.uniform(1.0, 4.0))
        x = float(slot * z * WIDTH / INTRINSIC[0][0] * 0.8)
        y = float(0.45 - height / 2.0)  # standing on a floor 0.45 m below the camera
        objects.append({"category": category, "colour": colour, "center": [x, y, z], "size": [width, height]})
    return objects


def _box(obj: dict[str, Any]) -> list[float]:
    x, y, z = obj["center"]
    w, h = obj["size"]
    f, cx, cy = INTRINSIC[0][0], INTRINSIC[0][2], INTRINSIC[1][2]
    u1, u2 = cx + f * (x - w / 2) / z, cx + f * (x + w / 2) / z
    v1, v2 = cy + f * (y - h / 2) / z, cy + f * (y + h / 2) / z
    u1, v1 = max(u1, 0.0), max(v1, 0.0)
    u2, v2 = min(u2, float(WIDTH)), min(v2, float(HEIGHT))
    return [round(u1, 2), round(v1, 2), round(u2 - u1, 2), round(v2 - v1, 2)]


def _expressions(objects: list[dict[str, Any]], boxes: list[list[float]]) -> list[tuple[str, int, list[str]]]:
    """(text, object index, tags) for the objects an unambiguous phrase can name."""
    out: list[tuple[str, int, list[str]]] = []
    for index, obj in enumerate(objects):
        same_kind = [i for i, o in enumerate(objects) if o["category"] == obj["category"]]
        same_look = [i for i in same_kind if objects[i]["colour"] == obj["colour"]]
        if len(same_look) == 1:
            out.append((f"the {obj['colour']} {obj['category']}", index, ["colour"]))
        if len(same_kind) > 1:
            order = sorted(same_kind, key=lambda i: boxes[i][0])
            if index == order[0]:
                out.append((f"the {obj['category']} on the left", index, ["spatial"]))
            elif index == order[-1]:
                out.append((f"the {obj['category']} furthest to the right", index, ["spatial"]))
            nearest = min(same_kind, key=lambda i: objects[i]["center"][2])
            if index == nearest:
                out.append((f"the {obj['category']} closest to the robot", index, ["depth"]))
    return out


def generate_robot_capture(root: Path, n_images: int = 6, seed: int = 0) -> Path:
    """Write a capture folder with ``n_images`` frames under ``root``; return ``root``."""
    from PIL import Image, ImageDraw

    if n_images < 1:
        raise ValueError("n_images must be at least 1")
    rng = np.random.default_rng(seed)
    root = Path(root)
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "depth").mkdir(parents=True, exist_ok=True)
    categories = [{"id": i, "name": name, "supercategory": "object"} for i, name in enumerate(CATEGORIES, start=1)]
    category_ids = {c["name"]: c["id"] for c in categories}
    images: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []
    expressions: list[dict[str, Any]] = []
    poses: list[dict[str, Any]] = []
    for frame in range(n_images):
        file_name = f"frame_{frame:04d}.jpg"
        objects = _objects(rng)
        boxes = [_box(obj) for obj in objects]
        picture = Image.new("RGB", (WIDTH, HEIGHT), (205, 200, 190))
        draw = ImageDraw.Draw(picture)
        draw.rectangle([0, int(INTRINSIC[1][2] + 30), WIDTH, HEIGHT], fill=(150, 130, 110))  # floor
        depth = np.full((HEIGHT, WIDTH), WALL_MM, dtype=np.uint16)
        for obj, box in sorted(zip(objects, boxes), key=lambda pair: -pair[0]["center"][2]):
            x, y, w, h = box
            shape = draw.ellipse if obj["category"] == "ball" else draw.rectangle
            shape([x, y, x + w - 1, y + h - 1], fill=COLOURS[str(obj["colour"])], outline=(30, 30, 30))
            r0, r1, c0, c1 = box_pixel_ranges(box)
            depth[r0:r1, c0:c1] = int(round(obj["center"][2] * 1000))
        holes = rng.integers(0, [HEIGHT, WIDTH], size=(200, 2))
        depth[holes[:, 0], holes[:, 1]] = 0  # missing readings
        picture.save(root / "images" / file_name, quality=85)
        Image.fromarray(depth).save(root / "depth" / f"frame_{frame:04d}.png")
        image_id = frame + 1
        images.append({"id": image_id, "file_name": file_name, "width": WIDTH, "height": HEIGHT, "camera": "head_rgbd"})
        first_annotation = len(annotations) + 1
        for number, (obj, box) in enumerate(zip(objects, boxes)):
            annotations.append(
                {
                    "id": first_annotation + number,
                    "image_id": image_id,
                    "category_id": category_ids[str(obj["category"])],
                    "bbox": box,
                    "area": round(box[2] * box[3], 2),
                    "iscrowd": 0,
                    "attributes": {"colour": obj["colour"]},
                    "center_3d": [round(v, 6) for v in obj["center"]],
                }
            )
        for text, index, tags in _expressions(objects, boxes):
            expressions.append(
                {"expression": text, "image": file_name, "target_annotation_id": first_annotation + index, "tags": tags}
            )
        poses.append(
            {
                "image": file_name,
                "timestamp": START_TIME + frame * 100_000,
                "translation": [0.05 * frame, 0.0, 0.0],
                "rotation": [1.0, 0.0, 0.0, 0.0],
            }
        )
    coco = {
        "info": {"description": "synthetic robot capture (llmrg-data)", "version": "1.0"},
        "images": images,
        "annotations": annotations,
        "categories": categories,
    }
    (root / "annotations.json").write_text(json.dumps(coco, indent=1))
    (root / "expressions.jsonl").write_text("".join(json.dumps(e) + "\n" for e in expressions))
    (root / "poses.jsonl").write_text("".join(json.dumps(p) + "\n" for p in poses))
    cameras = {
        "head_rgbd": {
            "intrinsic": INTRINSIC,
            "extrinsic": {"translation": [0.2, 0.0, 0.6], "rotation": [0.5, -0.5, 0.5, -0.5]},
        }
    }
    (root / "cameras.json").write_text(json.dumps(cameras, indent=1))
    capture = {"name": f"synthetic-robot-{seed}", "split": "test", "depth_scale": 0.001, "robot": "mecanum (synthetic)"}
    (root / "capture.json").write_text(json.dumps(capture, indent=1))
    return root
