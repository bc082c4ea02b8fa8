"""A small synthetic Talk2Car, generated from nothing, in the official layout.

    root = generate_demo_talk2car(Path("demo/talk2car"), n_frames=24, seed=0)
    # root/commands/{val,test}_commands.json   official command records (2d_box, t2c_img, 3D box, tokens)
    # root/images/img_{split}_{i}.jpg          one 1600x900 image per command, drawn with Pillow
    # root/talk2car_w_rpn_no_duplicates.json   CenterNet-style proposals per command (candidates)

Each frame is a road scene with 3-6 objects (cars, trucks, buses, pedestrians, cyclists) in
several colours. Commands are written from templates so that each one identifies its target
uniquely in its frame: by category alone, colour, side (left/right), ordinal ("the second car
from the left"), relation to another object ("the truck next to the bus") or action ("the
walking pedestrian"). Nothing here comes from any dataset; the same seed gives the same files.
"""

from __future__ import annotations

import hashlib
import json
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from llmrg_data.fileio import write_json_atomic

IMAGE_WIDTH, IMAGE_HEIGHT = 1600, 900
HORIZON = 380
FOCAL = 1260.0  # px, close to nuScenes CAM_FRONT

COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (200, 30, 35),
    "blue": (30, 70, 200),
    "white": (235, 235, 235),
    "black": (25, 25, 28),
    "silver": (170, 172, 178),
    "yellow": (230, 200, 40),
    "green": (40, 150, 60),
}

# demo name -> (nuScenes category, real-world width m, height m, actions)
CATEGORIES: dict[str, tuple[str, float, float, tuple[str, ...]]] = {
    "car": ("vehicle.car", 1.9, 1.6, ("parked", "driving")),
    "truck": ("vehicle.truck", 2.5, 3.2, ("parked", "driving")),
    "bus": ("vehicle.bus.rigid", 2.6, 3.3, ("waiting", "driving")),
    "pedestrian": ("human.pedestrian.adult", 0.6, 1.75, ("walking", "standing")),
    "cyclist": ("vehicle.bicycle", 0.7, 1.7, ("riding", "waiting")),
}
CATEGORY_WEIGHTS = {"car": 5, "truck": 2, "bus": 1, "pedestrian": 3, "cyclist": 1}
ORDINALS = ("first", "second", "third", "fourth")
VERBS = ("park behind", "follow", "stop next to", "pull up beside", "wait for", "slow down for", "keep away from")


@dataclass
class SceneObject:
    """One drawn object: its category, colour, action, 3D centre (camera frame) and 2D box."""

    index: int
    name: str
    colour: str
    action: str
    center: tuple[float, float, float]
    box: tuple[int, int, int, int]  # x, y, w, h

    @property
    def category(self) -> str:
        """The nuScenes category name."""
        return CATEGORIES[self.name][0]


def _token(*parts: object) -> str:
    return hashlib.md5("/".join(map(str, parts)).encode()).hexdigest()


def _place_objects(rng: random.Random) -> list[SceneObject]:
    objects: list[SceneObject] = []
    wanted = rng.randint(3, 6)
    names = list(CATEGORY_WEIGHTS)
    weights = list(CATEGORY_WEIGHTS.values())
    attempts = 0
    while len(objects) < wanted and attempts < 200:
        attempts += 1
        name = rng.choices(names, weights)[0]
        _, width_m, height_m, actions = CATEGORIES[name]
        depth = rng.uniform(8.0, 45.0)
        lateral = rng.uniform(-9.0, 9.0)
        cx = IMAGE_WIDTH / 2 + FOCAL * lateral / depth
        bottom = HORIZON + FOCAL * 1.5 / depth  # camera 1.5 m above the road
        w = max(12, int(FOCAL * width_m / depth))
        h = max(16, int(FOCAL * height_m / depth))
        x, y = int(cx - w / 2), int(bottom - h)
        if x < 0 or y < 0 or x + w > IMAGE_WIDTH or y + h > IMAGE_HEIGHT:
            continue
        if any(_overlap((x, y, w, h), other.box) > 0.05 for other in objects):
            continue
        colour = rng.choice(list(COLOURS)) if name != "pedestrian" else rng.choice(["red", "blue", "black", "yellow"])
        center = (round(lateral, 3), round(1.5 - height_m / 2, 3), round(depth, 3))
        objects.append(SceneObject(len(objects), name, colour, rng.choice(actions), center, (x, y, w, h)))
    return objects


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    ix = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    iy = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    if ix <= 0 or iy <= 0:
        return 0.0
    inter = ix * iy
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def _describe(target: SceneObject, objects: list[SceneObject], rng: random.Random) -> str | None:
    """A command that identifies ``target`` uniquely among ``objects``, or None."""
    same = [o for o in objects if o.name == target.name]
    by_x = sorted(same, key=lambda o: o.box[0])
    options: list[str] = []
    noun = target.name
    if len(same) == 1:
        options.append(f"the {noun}")
    if sum(o.colour == target.colour for o in same) == 1:
        options.append(f"the {target.colour} {noun}")
    if len(same) >= 2 and target in (by_x[0], by_x[-1]):
        side = "left" if target is by_x[0] else "right"
        options.append(f"the {noun} on the {side}")
    if 3 <= len(same) <= len(ORDINALS):
        options.append(f"the {ORDINALS[by_x.index(target)]} {noun} from the left")
    if sum(o.action == target.action for o in same) == 1 and len(same) >= 2:
        options.append(f"the {target.action} {noun}")
    others = [o for o in objects if o.name != target.name]
    if others and len(same) >= 2:
        anchor = min(others, key=lambda o: abs(o.box[0] - target.box[0]))
        closest_same = min(same, key=lambda o: abs(o.box[0] - anchor.box[0]))
        anchor_unique = sum(o.name == anchor.name for o in objects) == 1
        if closest_same is target and anchor_unique:
            options.append(f"the {noun} next to the {anchor.name}")
    if not options:
        return None
    phrase = rng.choice(options)
    verb = rng.choice(VERBS)
    if target.name in ("pedestrian", "cyclist") and verb.startswith("park"):
        verb = "wait for"
    return f"{verb} {phrase}"


def _draw(objects: list[SceneObject], path: Path, rng: random.Random) -> None:
    from PIL import Image, ImageDraw

    image = Image.new("RGB", (IMAGE_WIDTH, IMAGE_HEIGHT), (135, 180, 225))
    draw = ImageDraw.Draw(image)
    draw.rectangle([0, HORIZON, IMAGE_WIDTH, IMAGE_HEIGHT], fill=(95, 95, 100))
    draw.polygon(
        [(IMAGE_WIDTH // 2 - 6, HORIZON), (IMAGE_WIDTH // 2 + 6, HORIZON), (820, 900), (780, 900)], fill=(240, 240, 240)
    )
    for _ in range(3):  # buildings on the horizon
        left = rng.randint(0, IMAGE_WIDTH - 200)
        draw.rectangle(
            [left, HORIZON - rng.randint(60, 180), left + rng.randint(80, 240), HORIZON], fill=(150, 140, 130)
        )
    for obj in sorted(objects, key=lambda o: -o.center[2]):
        x, y, w, h = obj.box
        colour = COLOURS[obj.colour]
        if obj.name == "pedestrian":
            head = max(3, w // 2)
            draw.ellipse([x + w / 2 - head / 2, y, x + w / 2 + head / 2, y + head], fill=(225, 190, 160))
            draw.rectangle([x, y + head, x + w - 1, y + h * 0.6], fill=colour)
            draw.rectangle([x + w * 0.15, y + h * 0.6, x + w * 0.85 - 1, y + h - 1], fill=(40, 40, 60))
        elif obj.name == "cyclist":
            wheel = max(4, h // 3)
            draw.ellipse([x, y + h - wheel, x + wheel, y + h - 1], outline=(20, 20, 20), width=2)
            draw.ellipse([x + w - wheel, y + h - wheel, x + w - 1, y + h - 1], outline=(20, 20, 20), width=2)
            draw.rectangle([x + w * 0.3, y, x + w * 0.7, y + h - wheel], fill=colour)
        else:
            body_top = y + (h * 0.35 if obj.name == "car" else h * 0.05)
            draw.rectangle([x, body_top, x + w - 1, y + h * 0.85], fill=colour)
            if obj.name == "car":
                draw.rectangle([x + w * 0.2, y, x + w * 0.8, body_top], fill=tuple(int(c * 0.8) for c in colour))
            wheel = max(3, int(h * 0.15))
            draw.rectangle([x + w * 0.1, y + h - wheel, x + w * 0.3, y + h - 1], fill=(15, 15, 15))
            draw.rectangle([x + w * 0.7, y + h - wheel, x + w * 0.9, y + h - 1], fill=(15, 15, 15))
    image.save(path, quality=85)


def _proposals(objects: list[SceneObject], rng: random.Random) -> list[dict[str, Any]]:
    """CenterNet-like proposals: a jittered box per object plus a few low-score distractors."""
    proposals: list[dict[str, Any]] = []
    for obj in objects:
        x, y, w, h = obj.box
        jitter = [rng.uniform(-0.06, 0.06) * w, rng.uniform(-0.06, 0.06) * h]
        box = [
            round(x + jitter[0], 2),
            round(y + jitter[1], 2),
            round(w * rng.uniform(0.94, 1.06), 2),
            round(h * rng.uniform(0.94, 1.06), 2),
        ]
        proposals.append({"bbox": box, "class": obj.name, "score": round(rng.uniform(0.55, 0.98), 3)})
    for _ in range(rng.randint(1, 3)):
        width, height = rng.uniform(20, 160), rng.uniform(20, 120)
        box = [
            round(rng.uniform(0, IMAGE_WIDTH - width), 2),
            round(rng.uniform(HORIZON - 40, IMAGE_HEIGHT - height), 2),
            round(width, 2),
            round(height, 2),
        ]
        proposals.append(
            {"bbox": box, "class": rng.choice(list(CATEGORIES)), "score": round(rng.uniform(0.05, 0.4), 3)}
        )
    proposals.sort(key=lambda p: -float(p["score"]))
    return proposals


def generate_demo_talk2car(root: str | Path, n_frames: int = 24, seed: int = 0, expressions_per_frame: int = 2) -> Path:
    """Write a synthetic Talk2Car (val and test) under ``root``; returns ``root``.

    Frames are split 2:1 into val and test; each frame gets up to ``expressions_per_frame``
    commands about different objects, each with its own image file as in Talk2Car-Slim.
    """
    root = Path(root)
    rng = random.Random(seed)
    (root / "commands").mkdir(parents=True, exist_ok=True)
    (root / "images").mkdir(parents=True, exist_ok=True)
    commands: dict[str, list[dict[str, object]]] = {"val": [], "test": []}
    scenes: dict[str, set[str]] = {"val": set(), "test": set()}
    proposals: dict[str, dict[str, dict[str, object]]] = {"val": {}, "test": {}}
    for frame in range(n_frames):
        split = "test" if frame % 3 == 2 else "val"
        objects = _place_objects(rng)
        scene_token = _token(seed, "scene", frame // 4)
        sample_token = _token(seed, "frame", frame)
        targets = rng.sample(objects, k=min(expressions_per_frame, len(objects)))
        frame_proposals = _proposals(objects, rng)
        frame_image = None
        for target in targets:
            text = _describe(target, objects, rng)
            if text is None:
                continue
            index = len(commands[split])
            image_name = f"img_{split}_{index}.jpg"
            if frame_image is None:
                frame_image = root / "images" / image_name
                _draw(objects, frame_image, rng)
            else:  # Talk2Car-Slim stores one image file per command
                (root / "images" / image_name).write_bytes(frame_image.read_bytes())
            token = _token(seed, "command", frame, target.index)
            commands[split].append(
                {
                    "scene_token": scene_token,
                    "sample_token": sample_token,
                    "translation": list(target.center),
                    "size": [
                        CATEGORIES[target.name][1],
                        4.5 if target.name in ("car", "truck", "bus") else 0.8,
                        CATEGORIES[target.name][2],
                    ],
                    "rotation": ["0.7071067811865476", "0.0", "0.7071067811865476", "0.0"],
                    "command": text,
                    "obj_name": target.category,
                    "box_token": _token(seed, "box", frame, target.index),
                    "command_token": token,
                    "2d_box": list(target.box),
                    "t2c_img": image_name,
                }
            )
            scenes[split].add(scene_token)
            proposals[split][str(index)] = {
                "img": image_name,
                "command": text,
                "command_token": token,
                "referred_object": list(target.box),
                "centernet": frame_proposals,
            }
    for split, records in commands.items():
        write_json_atomic(
            root / "commands" / f"{split}_commands.json",
            {"commands": records, "scene_tokens": sorted(scenes[split])},
            indent=None,
        )
    write_json_atomic(root / "talk2car_w_rpn_no_duplicates.json", proposals, indent=None)
    return root


def command_counts(root: str | Path) -> dict[str, int]:
    """Number of commands per split in a generated (or real) Talk2Car root."""
    counts = {}
    for path in sorted((Path(root) / "commands").glob("*_commands.json")):
        counts[path.name.split("_")[0]] = len(json.loads(path.read_text())["commands"])
    return counts
