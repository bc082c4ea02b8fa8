"""Benchmark: ``llmrg-data prepare nuscenes`` end to end against the devkit's ``NuScenes(...)`` load alone.

    python benchmarks/nuscenes_tables.py --devkit-python /path/to/oracle-venv/bin/python [--fraction 1.0]

Generates the 13 nuScenes tables at the size of v1.0-trainval (850 scenes, 34,149 samples,
about 2.66 M sample_data, 1.17 M sample_annotation and as many ego poses as sample_data;
``--fraction`` scales every count) and 11,959 Talk2Car-style commands on CAM_FRONT frames
(train/val/test 8,349 / 1,163 / 2,447, about a tenth of them on non-key frames), then times,
each in its own fresh process, one after the other:

- baseline: the devkit's ``NuScenes(version, dataroot)`` load alone (tables, reverse index), in
  the interpreter given by ``--devkit-python`` (the devkit pins numpy < 2, so it lives in its own
  environment: ``.ci/run`` builds one; ``tests/nuscenes_oracle/README.md`` says how);
- ours: ``llmrg-data prepare nuscenes`` end to end without ``--lidar`` (command line start,
  commands, tables, geometry, three Parquet files).

Wall time is measured around each process; peak RSS is that process's ``ru_maxrss`` from
``os.wait4``. The two sides alternate for ``--rounds`` rounds (default 2); prints each round, then
the best time and the highest peak of each side and the two ratios (targets: both <= 0.5).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import orjson
from _timing import compile_packages

REPO = Path(__file__).resolve().parents[1]
VERSION = "v1.0-trainval"
SCENES, SAMPLES, ANNOTATIONS, INSTANCES = 850, 34_149, 1_166_187, 64_386
SPLITS = {"train": 8_349, "val": 1_163, "test": 2_447}  # Talk2Car's 11,959 commands
CAMERAS = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_RIGHT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_FRONT_LEFT")
RADARS = ("RADAR_FRONT", "RADAR_FRONT_LEFT", "RADAR_FRONT_RIGHT", "RADAR_BACK_LEFT", "RADAR_BACK_RIGHT")
# sweeps per sample (one key frame + non-key frames): cameras 12 Hz, LiDAR 20 Hz, radars 13 Hz, samples 2 Hz
SWEEPS = {**dict.fromkeys(CAMERAS, 6), "LIDAR_TOP": 10, **dict.fromkeys(RADARS, 6)}
CATEGORIES = ("vehicle.car", "vehicle.truck", "vehicle.bus.rigid", "human.pedestrian.adult", "movable_object.barrier")
INTRINSIC = [[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]]
CAMERA_CALIBRATION = ([1.70079, 0.0159, 1.51095], [0.4998, -0.5030, 0.4997, -0.4974])


def _token(rng: np.random.Generator, count: int) -> list[str]:
    text = rng.bytes(16 * count).hex()
    return [text[i : i + 32] for i in range(0, 32 * count, 32)]


class _ArrayWriter:
    """Writes a JSON array of records in chunks (orjson, indented like the nuScenes tables)."""

    def __init__(self, path: Path) -> None:
        self.file = path.open("wb")
        self.file.write(b"[")
        self.first = True
        self.count = 0

    def write(self, records: list[dict[str, object]]) -> None:
        if not records:
            return
        body = orjson.dumps(records, option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY)[1:-1]
        self.file.write(body if self.first else b"," + body)
        self.first = False
        self.count += len(records)

    def close(self) -> None:
        self.file.write(b"\n]")
        self.file.close()


def write_tables(root: Path, fraction: float, seed: int = 0) -> dict[str, list[str]]:
    """Write the 13 tables and 4 map files under ``root``; return the CAM_FRONT tokens per kind of frame."""
    from PIL import Image

    rng = np.random.default_rng(seed)
    tables = root / VERSION
    tables.mkdir(parents=True)
    scenes = max(1, round(SCENES * fraction))
    samples_per_scene = np.full(scenes, max(2, round(SAMPLES * fraction)) // scenes)
    samples_per_scene[: max(2, round(SAMPLES * fraction)) % scenes] += 1
    anns_per_sample = ANNOTATIONS / SAMPLES
    life = ANNOTATIONS / INSTANCES  # annotations per instance

    sensors = [
        {"token": f"s{i:031d}", "channel": c, "modality": c.split("_")[0].lower().replace("cam", "camera")}
        for i, c in enumerate(SWEEPS)
    ]
    categories = [{"token": f"c{i:031d}", "name": n, "description": n} for i, n in enumerate(CATEGORIES)]
    logs = [
        {
            "token": f"l{i:031d}",
            "logfile": f"n015-log-{i}",
            "vehicle": "n015",
            "date_captured": "2018-07-24",
            "location": "singapore-onenorth",
        }
        for i in range(max(1, round(68 * fraction)))
    ]
    maps = [
        {
            "category": "semantic_prior",
            "token": f"m{i:031d}",
            "filename": f"maps/m{i}.png",
            "log_tokens": [log["token"] for log in logs[i::4]],
        }
        for i in range(min(4, len(logs)))
    ]
    (root / "maps").mkdir()
    for record in maps:
        Image.new("L", (20, 20), 255).save(root / record["filename"])
    small = {
        "sensor": sensors,
        "category": categories,
        "log": logs,
        "map": maps,
        "attribute": [{"token": f"a{i:031d}", "name": f"attr.{i}", "description": ""} for i in range(8)],
        "visibility": [
            {"token": str(i + 1), "level": lv, "description": lv}
            for i, lv in enumerate(("v0-40", "v40-60", "v60-80", "v80-100"))
        ],
    }
    writers = {
        name: _ArrayWriter(tables / f"{name}.json")
        for name in ("scene", "sample", "sample_data", "ego_pose", "sample_annotation", "instance", "calibrated_sensor")
    }
    frames: dict[str, list[str]] = {"key": [], "non_key": []}
    time_us = 1_532_402_927_000_000
    for scene_index, count in enumerate(samples_per_scene):
        sample_tokens = _token(rng, int(count))
        scene_token = _token(rng, 1)[0]
        calibrations = []
        for sensor in sensors:
            calibration = {
                "token": _token(rng, 1)[0],
                "sensor_token": sensor["token"],
                "translation": rng.uniform(-2, 2, 3).tolist(),
                "rotation": rng.normal(size=4).tolist(),
                "camera_intrinsic": INTRINSIC if sensor["modality"] == "camera" else [],
            }
            if sensor["channel"] == "CAM_FRONT":
                calibration["translation"], calibration["rotation"] = CAMERA_CALIBRATION
            calibrations.append(calibration)
        writers["calibrated_sensor"].write(calibrations)
        writers["scene"].write(
            [
                {
                    "token": scene_token,
                    "log_token": logs[scene_index % len(logs)]["token"],
                    "nbr_samples": int(count),
                    "first_sample_token": sample_tokens[0],
                    "last_sample_token": sample_tokens[-1],
                    "name": f"scene-{scene_index:04d}",
                    "description": "Wait at intersection, peds, trucks",
                }
            ]
        )
        stamps = [time_us + 500_000 * i for i in range(int(count))]
        time_us += 500_000 * int(count) + 10_000_000
        writers["sample"].write(
            [
                {
                    "token": t,
                    "timestamp": s,
                    "prev": sample_tokens[i - 1] if i else "",
                    "next": sample_tokens[i + 1] if i + 1 < count else "",
                    "scene_token": scene_token,
                }
                for i, (t, s) in enumerate(zip(sample_tokens, stamps))
            ]
        )
        ego_xy = np.cumsum(rng.normal(0, 2.0, size=(int(count), 2)), axis=0) + rng.uniform(0, 2000, 2)
        # instances live for `life` consecutive samples; each sample has about anns_per_sample of them
        # instances live for about `life` consecutive samples, until the scene has its share of annotations
        target = round(anns_per_sample * count)
        starts, lengths, total = [], [], 0
        while total < target:
            start, length = int(rng.integers(-int(life) + 1, int(count))), max(1, int(rng.poisson(life)))
            alive = min(start + length, int(count)) - max(start, 0)
            if alive > 0:
                starts.append(start)
                lengths.append(length)
                total += alive
        n_instances = len(starts)
        instance_tokens = _token(rng, n_instances)
        offsets = rng.uniform([-40, -40, -1], [40, 40, 1], size=(n_instances, 3))
        annotations, instances = [], []
        for j in range(n_instances):
            alive = [i for i in range(starts[j], starts[j] + lengths[j]) if 0 <= i < count]
            if not alive:
                continue
            tokens = _token(rng, len(alive))
            instances.append(
                {
                    "token": instance_tokens[j],
                    "category_token": categories[j % len(categories)]["token"],
                    "nbr_annotations": len(alive),
                    "first_annotation_token": tokens[0],
                    "last_annotation_token": tokens[-1],
                }
            )
            yaw = rng.uniform(-np.pi, np.pi)
            for k, i in enumerate(alive):
                centre = [*(ego_xy[i] + offsets[j, :2] + 0.3 * k).tolist(), float(offsets[j, 2])]
                annotations.append(
                    (
                        i,
                        {
                            "token": tokens[k],
                            "sample_token": sample_tokens[i],
                            "instance_token": instance_tokens[j],
                            "visibility_token": str(1 + j % 4),
                            "attribute_tokens": [small["attribute"][j % 8]["token"]],
                            "translation": centre,
                            "size": [1.9, 4.6, 1.6],
                            "rotation": [
                                float(np.cos((yaw + 0.01 * k) / 2)),
                                0.0,
                                0.0,
                                float(np.sin((yaw + 0.01 * k) / 2)),
                            ],
                            "prev": tokens[k - 1] if k else "",
                            "next": tokens[k + 1] if k + 1 < len(alive) else "",
                            "num_lidar_pts": int(rng.integers(0, 200)),
                            "num_radar_pts": int(rng.integers(0, 5)),
                        },
                    )
                )
        annotations.sort(key=lambda item: item[0])
        writers["sample_annotation"].write([record for _, record in annotations])
        writers["instance"].write(instances)
        for sensor, calibration in zip(sensors, calibrations):
            sweeps = SWEEPS[sensor["channel"]]
            n = int(count) * sweeps
            sd_tokens, pose_tokens = _token(rng, n), _token(rng, n)
            records, poses = [], []
            heading = float(rng.uniform(-np.pi, np.pi))
            for index in range(n):
                i, sweep = divmod(index, sweeps)
                key = sweep == 0
                stamp = stamps[i] - (500_000 * (sweeps - sweep) // sweeps if not key else 0)
                owner = i  # a non-key sweep belongs to the sample after it (the devkit interpolates towards it)
                folder = "samples" if key else "sweeps"
                ext = "jpg" if sensor["modality"] == "camera" else "pcd"
                records.append(
                    {
                        "token": sd_tokens[index],
                        "sample_token": sample_tokens[owner],
                        "ego_pose_token": pose_tokens[index],
                        "calibrated_sensor_token": calibration["token"],
                        "timestamp": stamp,
                        "fileformat": ext,
                        "is_key_frame": key,
                        "height": 900 if ext == "jpg" else 0,
                        "width": 1600 if ext == "jpg" else 0,
                        "filename": f"{folder}/{sensor['channel']}/n015-2018__{sensor['channel']}__{stamp}.{ext}",
                        "prev": sd_tokens[index - 1] if index else "",
                        "next": sd_tokens[index + 1] if index + 1 < n else "",
                    }
                )
                poses.append(
                    {
                        "token": pose_tokens[index],
                        "timestamp": stamp,
                        "rotation": [float(np.cos(heading / 2)), 0.0, 0.0, float(np.sin(heading / 2))],
                        "translation": [*ego_xy[i].tolist(), 0.0],
                    }
                )
                if sensor["channel"] == "CAM_FRONT" and (key or sweep == 3) and i > 0:
                    frames["key" if key else "non_key"].append(sd_tokens[index])
            writers["sample_data"].write(records)
            writers["ego_pose"].write(poses)
    for writer in writers.values():
        writer.close()
    print("generated: " + ", ".join(f"{writer.count:,} {name}" for name, writer in writers.items()))
    for name, records in small.items():
        (tables / f"{name}.json").write_bytes(orjson.dumps(records, option=orjson.OPT_INDENT_2))
    return frames


def write_commands(folder: Path, root: Path, frames: dict[str, list[str]], seed: int = 0) -> None:
    """Talk2Car-style command files: about 9 in 10 on key frames, the rest on non-key frames."""
    rng = np.random.default_rng(seed)
    anns_by_sample: dict[str, list[str]] = {}
    for record in orjson.loads((root / VERSION / "sample_annotation.json").read_bytes()):
        anns_by_sample.setdefault(record["sample_token"], []).append(record["token"])
    wanted = set(frames["key"]) | set(frames["non_key"])
    owner = {
        r["token"]: r["sample_token"]
        for r in orjson.loads((root / VERSION / "sample_data.json").read_bytes())
        if r["token"] in wanted
    }
    folder.mkdir(parents=True)
    counter = 0
    for split, size in SPLITS.items():
        commands = []
        for _ in range(size):
            pool = frames["non_key"] if rng.random() < 0.1 else frames["key"]
            frame = pool[int(rng.integers(len(pool)))]
            anns = anns_by_sample.get(owner[frame], [])
            commands.append(
                {
                    "command_token": f"{counter:032x}",
                    "command": "park behind the silver car on the left",
                    "sample_token": frame,
                    "box_token": anns[int(rng.integers(len(anns)))] if anns else None,
                    "obj_name": None,
                }
            )
            counter += 1
        (folder / f"{split}_commands.json").write_bytes(orjson.dumps({"commands": commands}))


def generate(work: Path, fraction: float) -> None:
    """The tables and the commands under ``work``."""
    frames = write_tables(work / "nuscenes", fraction)
    write_commands(work / "commands", work / "nuscenes", frames)


def _timed(argv: list[str]) -> tuple[float, float, str]:
    """Wall seconds and peak RSS (GiB) of one fresh process; its output for the record."""
    start = time.perf_counter()
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    assert process.stdout is not None
    output = process.stdout.read().decode(errors="replace")
    _, status, usage = os.wait4(process.pid, 0)
    elapsed = time.perf_counter() - start
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode:
        sys.exit(f"{argv[0]} failed ({process.returncode}):\n{output[-2000:]}")
    return elapsed, usage.ru_maxrss / 2**20, output


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--devkit-python", required=True, help="a Python with nuscenes-devkit 1.2.0 (numpy < 2)")
    parser.add_argument("--fraction", type=float, default=1.0, help="scale of v1.0-trainval's counts (default 1)")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved runs of each side (best time kept)")
    parser.add_argument("--keep", type=Path, help="generate into this folder and keep it (default: a temp folder)")
    args = parser.parse_args()
    compile_packages()
    work = args.keep or Path(tempfile.mkdtemp(prefix="nusc-bench-"))
    root = work / "nuscenes"
    if not (root / VERSION / "sample_data.json").is_file():
        # In a process of its own: a child's peak RSS counts the parent's memory at fork time, so
        # generating here would inflate both sides' figures.
        start = time.perf_counter()
        generator = multiprocessing.get_context("spawn").Process(target=generate, args=(work, args.fraction))
        generator.start()
        generator.join()
        if generator.exitcode:
            sys.exit(f"generating the tables failed ({generator.exitcode})")
        print(f"generated in {time.perf_counter() - start:.1f} s")
    sizes = {p.stem: p.stat().st_size for p in (root / VERSION).glob("*.json")}
    print(
        f"tables: {sum(sizes.values()) / 2**30:.2f} GiB of JSON at fraction {args.fraction:g} of v1.0-trainval "
        f"(sample_data.json {sizes['sample_data'] / 2**20:,.0f} MiB, "
        f"sample_annotation.json {sizes['sample_annotation'] / 2**20:,.0f} MiB); "
        f"{sum(SPLITS.values()):,} commands"
    )
    load = (
        f"from nuscenes.nuscenes import NuScenes; NuScenes(version={VERSION!r}, dataroot={str(root)!r}, verbose=False)"
    )
    cli = [sys.executable, "-m", "llmrg_data.cli", "prepare", "nuscenes", "--root", str(root)]
    cli += ["--version", VERSION, "--commands", str(work / "commands"), "--out", str(work / "prepared")]
    devkit_runs, our_runs = [], []
    output = ""
    for round_ in range(args.rounds):  # interleaved, so a change in the machine's load hits both sides
        devkit_runs.append(_timed([args.devkit_python, "-c", load])[:2])
        *ours, output = _timed(cli)
        our_runs.append(tuple(ours))
        print(
            f"round {round_ + 1}: devkit {devkit_runs[-1][0]:6.1f} s {devkit_runs[-1][1]:5.2f} GiB | "
            f"ours {our_runs[-1][0]:6.1f} s {our_runs[-1][1]:5.2f} GiB | time ratio {our_runs[-1][0] / devkit_runs[-1][0]:.2f}"
        )
    devkit_s, devkit_gib = min(r[0] for r in devkit_runs), max(r[1] for r in devkit_runs)
    ours_s, ours_gib = min(r[0] for r in our_runs), max(r[1] for r in our_runs)
    print(
        f"devkit NuScenes(...) load alone, best of {args.rounds}:        {devkit_s:7.1f} s  peak RSS {devkit_gib:5.2f} GiB"
    )
    print(
        f"llmrg-data prepare nuscenes (no LiDAR), best of {args.rounds}: {ours_s:7.1f} s  peak RSS {ours_gib:5.2f} GiB"
    )
    print(
        f"time ratio {ours_s / devkit_s:.2f} (target <= 0.5), peak-RSS ratio {ours_gib / devkit_gib:.2f} (target <= 0.5)"
    )
    print("\n".join(output.strip().splitlines()[-6:]))


if __name__ == "__main__":
    main()
