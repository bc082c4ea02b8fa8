"""Synthetic data sets the tests prepare (imported by the test modules; tests/ is on sys.path)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def demo_talk2car(folder: Path, n_frames: int, seed: int) -> tuple[Path, Path]:
    """The synthetic Talk2Car under ``folder/talk2car`` prepared with its proposals: ``(val split, root)``."""
    from llmrg_data.demo.synthetic import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car

    root = generate_demo_talk2car(folder / "talk2car", n_frames=n_frames, seed=seed)
    prepared = prepare_talk2car(root, folder / "prepared", proposals=root / "talk2car_w_rpn_no_duplicates.json")
    return prepared.paths["val"], root


def lidar_nuscenes(folder: Path) -> tuple[Path, Any]:
    """The synthetic nuScenes with one val command (follow the car ahead) prepared with --lidar: ``(val, scene)``."""
    from llmrg_data.loaders.nuscenes import prepare_nuscenes
    from llmrg_data.loaders.nuscenes_synthetic import write_synthetic_nuscenes

    scene = write_synthetic_nuscenes(folder / "root")
    command = {
        "command_token": "a" * 32,
        "command": "follow the car in front of us",
        "sample_token": scene.camera_token,
        "scene_token": scene.scene_token,
        "box_token": scene.annotation_tokens["car_ahead"],
        "obj_name": "vehicle.car",
    }
    (folder / "commands").mkdir()
    (folder / "commands" / "val_commands.json").write_text(
        json.dumps({"commands": [command], "scene_tokens": [scene.scene_token]})
    )
    prepared = prepare_nuscenes(scene.root, folder / "out", folder / "commands", version=scene.version, lidar=True)
    return prepared.paths["val"], scene
