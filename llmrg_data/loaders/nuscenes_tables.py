"""The nuScenes tables that ``prepare nuscenes`` needs, read by the project itself (no devkit).

    tables = NuScenesTables.read(root, "v1.0-trainval", camera_tokens, lidar=True)
    tables.get("sample_data", token)          # a record, as the devkit's nusc.get(...)
    boxes = tables.boxes(camera_token)        # the devkit's get_boxes: global frame, non-key frames interpolated
    tables.lidar_token(camera_token)          # the sample's key-frame LIDAR_TOP sample_data token

Each JSON table is decoded by msgspec into typed records (:data:`RECORD_TYPES`: only the fields
kept are built; the poses and boxes of ``ego_pose`` and ``sample_annotation`` stay raw JSON until
their few records are kept), and only the records that the named camera frames reach are kept as
dicts: their sample_data, calibrated sensors, ego poses, samples (and the previous sample of a
non-key frame), the annotations of those samples, their instances, categories and visibility
levels; with ``lidar`` also the key-frame LIDAR_TOP sample_data of those samples and their poses.
The ``log``, ``scene``, ``map`` and ``attribute`` tables are not read.

Memory: one table is decoded at a time; the peak is the largest table's bytes (``sample_data.json``,
1.3 GiB at v1.0-trainval's size) plus its 2.6 M records (about as much again), plus the kept ones.

Every reference that is followed is checked: a token that is in no record of its table is an
InputError naming the referring table and record (the devkit would fail with a KeyError).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt

from llmrg_data import geometry, quaternions
from llmrg_data.errors import InputError
from llmrg_data.loaders.jsonfile import finite_number
from llmrg_data.loaders.nuscenes_annotations import Annotations
from llmrg_data.loaders.nuscenes_json import decode_raw, raw_field, read_table_file


class Sensor(msgspec.Struct, gc=False):
    token: str
    channel: str | None = None
    modality: str | None = None


class CalibratedSensor(msgspec.Struct, gc=False):
    token: str
    sensor_token: str | None = None
    translation: list[float] | None = None
    rotation: list[float] | None = None
    camera_intrinsic: list[list[float]] | None = None


class SampleData(msgspec.Struct, gc=False):
    token: str
    sample_token: str | None = None
    ego_pose_token: str | None = None
    calibrated_sensor_token: str | None = None
    timestamp: int | None = None
    is_key_frame: bool | None = None
    width: int | None = None
    height: int | None = None
    filename: str | None = None


class EgoPose(msgspec.Struct, gc=False):
    token: str
    translation: msgspec.Raw = raw_field()
    rotation: msgspec.Raw = raw_field()


class Sample(msgspec.Struct, gc=False):
    token: str
    timestamp: int | None = None
    prev: str | None = None
    scene_token: str | None = None


class SampleAnnotation(msgspec.Struct, gc=False):
    token: str
    sample_token: str | None = None
    instance_token: str | None = None
    visibility_token: str | None = None
    translation: msgspec.Raw = raw_field()
    size: msgspec.Raw = raw_field()
    rotation: msgspec.Raw = raw_field()


class Instance(msgspec.Struct, gc=False):
    token: str
    category_token: str | None = None


class Category(msgspec.Struct, gc=False):
    token: str
    name: str | None = None


class Visibility(msgspec.Struct, gc=False):
    token: str
    level: str | None = None


# The tables read, each with the fields kept (the record types above; the parser skips the other
# fields). The poses and boxes of the two big tables stay raw JSON until their few records are kept.
RECORD_TYPES: dict[str, type[msgspec.Struct]] = {
    "sensor": Sensor,
    "calibrated_sensor": CalibratedSensor,
    "sample_data": SampleData,
    "ego_pose": EgoPose,
    "sample": Sample,
    "sample_annotation": SampleAnnotation,
    "instance": Instance,
    "category": Category,
    "visibility": Visibility,
}
TABLES = tuple(RECORD_TYPES)


@dataclass
class Boxes:
    """The boxes of one sample_data in the global frame, in the devkit's ``get_boxes`` order."""

    tokens: list[str]
    categories: list[str]
    centers: npt.NDArray[np.float64]  # (M, 3)
    sizes: npt.NDArray[np.float64]  # (M, 3) w, l, h
    rotations: npt.NDArray[np.float64]  # (M, 4) w, x, y, z, as stored (or interpolated) in the table
    visibility: list[str | None]  # levels v0-40 ... v80-100, None where the annotation has none


def check_tables(root: str | Path, version: str, names: Iterable[str] = TABLES) -> Path:
    """The tables folder ``ROOT/VERSION``; InputError when it or any of the tables read is missing."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "nuScenes root not found" if not root.exists() else "is not a folder")
    tables_dir = root / version
    if not tables_dir.is_dir():
        present = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name.startswith("v1.0"))
        hint = f" (found {', '.join(present)})" if present else ""
        raise InputError(tables_dir, f"tables folder for version {version!r} not found{hint}")
    missing = [f"{name}.json" for name in names if not (tables_dir / f"{name}.json").is_file()]
    if missing:
        raise InputError(tables_dir, f"missing nuScenes tables: {', '.join(missing)}")
    return tables_dir


def _dicts(records: Iterable[msgspec.Struct]) -> list[dict[str, Any]]:
    """Kept records as the devkit's dicts, their raw JSON fields decoded (values checked where used)."""
    rows = [msgspec.structs.asdict(record) for record in records]
    for name in {k for row in rows[:1] for k, v in row.items() if isinstance(v, msgspec.Raw)}:
        for row, value in zip(rows, decode_raw([row[name] for row in rows])):
            row[name] = value
    return rows


class NuScenesTables:
    """The records of the named camera frames, looked up by token like the devkit's ``NuScenes.get``."""

    def __init__(
        self,
        tables_dir: Path,
        version: str,
        records: dict[str, dict[str, dict[str, Any]]],
        annotations: Annotations | None = None,
    ) -> None:
        self.tables_dir = tables_dir
        self.version = version
        self.dataroot = tables_dir.parent
        self.records = records
        self.annotations = annotations
        self.sha256: dict[str, str] = {}  # table name -> sha256 of the bytes read
        self.lidar_of_sample: dict[str, str] = {}
        for token, record in records["sample_data"].items():
            if record.get("is_key_frame") and record.get("channel") == "LIDAR_TOP":
                self.lidar_of_sample[record["sample_token"]] = token

    def path(self, table: str) -> Path:
        return self.tables_dir / f"{table}.json"

    def get(self, table: str, token: str) -> dict[str, Any]:
        """The record ``token`` of ``table``; KeyError when it was not read (or is not there)."""
        if table == "sample_annotation":
            if self.annotations is None:
                raise KeyError(token)
            return self.annotations.record(token)
        return self.records[table][token]

    def _follow(self, table: str, token: Any, source: str, record: dict[str, Any], field: str) -> dict[str, Any]:
        found = self.records[table].get(token) if isinstance(token, str) else None
        if found is None:
            raise InputError(
                self.path(source), f"{field} {token} is in no record of {table}.json", f"{source} {record['token']}"
            )
        return found

    @classmethod
    def read(
        cls,
        root: str | Path,
        version: str,
        camera_tokens: Iterable[str],
        lidar: bool = False,
        on_table: Callable[[int, int], None] | None = None,
    ) -> NuScenesTables:
        """Read what the camera frames ``camera_tokens`` need (see the module docstring).

        ``on_table(done, total)`` is called after each table is parsed (for a progress bar).
        """
        tables_dir = check_tables(root, version)
        digests: dict[str, str] = {}

        def load(name: str) -> list[Any]:
            records, digests[name] = read_table_file(tables_dir / f"{name}.json", RECORD_TYPES[name])
            if on_table is not None:
                on_table(len(digests), len(TABLES))
            return records

        records: dict[str, dict[str, dict[str, Any]]] = {name: {} for name in TABLES}

        def index(name: str, rows: Iterable[msgspec.Struct]) -> None:
            records[name].update((row["token"], row) for row in _dicts(rows))

        for name in ("sensor", "calibrated_sensor", "category", "visibility"):  # small: every record
            index(name, load(name))
        tables = cls(tables_dir, version, records)
        for calibration in records["calibrated_sensor"].values():
            sensor = tables._follow(
                "sensor", calibration.get("sensor_token"), "calibrated_sensor", calibration, "sensor_token"
            )
            calibration["channel"], calibration["modality"] = sensor.get("channel"), sensor.get("modality")

        sample_data = load("sample_data")
        wanted = set(camera_tokens)
        index("sample_data", (record for record in sample_data if record.token in wanted))
        frames = list(records["sample_data"].values())
        for record in frames:
            tables._decorate(record)
        samples = load("sample")
        frame_samples = {record.get("sample_token") for record in frames}
        index("sample", (sample for sample in samples if sample.token in frame_samples))
        previous = []
        for record in frames:
            sample = tables._follow("sample", record.get("sample_token"), "sample_data", record, "sample_token")
            if not record.get("is_key_frame") and sample.get("prev"):
                previous.append(sample)
        previous_tokens = {sample["prev"] for sample in previous}
        index("sample", (sample for sample in samples if sample.token in previous_tokens))
        for sample in previous:
            tables._follow("sample", sample["prev"], "sample", sample, "prev")
        if lidar:
            lidar_calibrations = {t for t, c in records["calibrated_sensor"].items() if c["channel"] == "LIDAR_TOP"}
            sweeps = _dicts(
                record
                for record in sample_data
                if record.is_key_frame
                and record.calibrated_sensor_token in lidar_calibrations
                and record.sample_token in frame_samples
            )
            for record in sweeps:
                tables._decorate(record)
                records["sample_data"][record["token"]] = record
        del sample_data, samples

        pose_tokens = {record.get("ego_pose_token") for record in records["sample_data"].values()}
        index("ego_pose", (pose for pose in load("ego_pose") if pose.token in pose_tokens))
        for record in records["sample_data"].values():
            tables._follow("ego_pose", record.get("ego_pose_token"), "sample_data", record, "ego_pose_token")

        kept_samples = records["sample"]
        annotations = Annotations.from_records(
            [row for row in load("sample_annotation") if row.sample_token in kept_samples],
            tables_dir / "sample_annotation.json",
        )
        instance_tokens = set(annotations.instance_token)
        index("instance", (instance for instance in load("instance") if instance.token in instance_tokens))
        category_of: dict[str, Any] = {}  # instance token -> its category's name
        for row, instance_token in enumerate(annotations.instance_token):
            if instance_token not in category_of:
                source = {"token": annotations.token[row]}
                instance = tables._follow("instance", instance_token, "sample_annotation", source, "instance_token")
                category = tables._follow(
                    "category", instance.get("category_token"), "instance", instance, "category_token"
                )
                category_of[instance_token] = category.get("name")
        annotations.category_name = [category_of[token] for token in annotations.instance_token]
        for row, visibility in enumerate(annotations.visibility_token):
            if visibility and visibility not in records["visibility"]:
                source = {"token": annotations.token[row]}
                tables._follow("visibility", visibility, "sample_annotation", source, "visibility_token")
        levels = {token: record.get("level") for token, record in records["visibility"].items()}
        annotations.visibility_level = [levels[t] if t else None for t in annotations.visibility_token]
        tables = cls(tables_dir, version, records, annotations)
        tables.sha256 = digests
        return tables

    def _decorate(self, record: dict[str, Any]) -> None:
        """Add ``channel`` and ``sensor_modality`` from its calibrated sensor, as the devkit's reverse index does."""
        calibration = self._follow(
            "calibrated_sensor", record.get("calibrated_sensor_token"), "sample_data", record, "calibrated_sensor_token"
        )
        record["channel"], record["sensor_modality"] = calibration["channel"], calibration["modality"]

    def lidar_token(self, camera_token: str) -> str | None:
        """The key-frame LIDAR_TOP sample_data token of the camera frame's sample (None where it has none)."""
        return self.lidar_of_sample.get(self.get("sample_data", camera_token)["sample_token"])

    def boxes(self, sample_data_token: str) -> Boxes:
        """The devkit's ``get_boxes``: the sample's annotations; for a non-key frame, centres linearly
        interpolated (``np.interp``) and rotations slerped (pyquaternion) from the previous sample's
        annotation of the same instance to the current one, at the frame's timestamp."""
        record = self.get("sample_data", sample_data_token)
        sample = self.get("sample", record["sample_token"])
        ann = self.annotations
        assert ann is not None  # read() always sets it
        rows = ann.by_sample.get(sample["token"], np.zeros(0, dtype=np.int64))
        centers, rotations = ann.translation[rows].copy(), ann.rotation[rows].copy()
        if sample.get("prev") and not record.get("is_key_frame"):
            previous = self.get("sample", sample["prev"])
            before_rows = ann.by_sample.get(previous["token"], np.zeros(0, dtype=np.int64))
            by_instance = {ann.instance_token[row]: row for row in before_rows}
            t0, t1 = previous["timestamp"], sample["timestamp"]
            t = max(t0, min(t1, record["timestamp"]))
            pairs = [
                (i, by_instance[ann.instance_token[row]])
                for i, row in enumerate(rows)
                if ann.instance_token[row] in by_instance
            ]
            if pairs:
                moved, before = (np.array(column, dtype=np.int64) for column in zip(*pairs))
                now = rows[moved]
                centers[moved] = geometry.interpolate_linear(t, t0, t1, ann.translation[before], ann.translation[now])
                rotations[moved] = quaternions.quaternion_slerp(
                    ann.rotation[before], ann.rotation[now], (t - t0) / (t1 - t0)
                )
        return Boxes(
            tokens=[ann.token[row] for row in rows],
            categories=[ann.category_name[row] for row in rows],
            visibility=[ann.visibility_level[row] for row in rows],
            centers=centers,
            sizes=ann.size[rows],
            rotations=rotations,
        )

    def vector(self, record: dict[str, Any], name: str, length: int, table: str) -> list[float]:
        """``record[name]`` as ``length`` finite floats; InputError naming the table and record otherwise."""
        value = record.get(name)
        if not isinstance(value, list) or len(value) != length or not all(finite_number(v) for v in value):
            raise InputError(self.path(table), f"{name} is not {length} finite numbers", f"{table} {record['token']}")
        return [float(v) for v in value]

    def visibility_level(self, annotation_token: str) -> str | None:
        """The annotation's visibility level (``v0-40`` ... ``v80-100``), None where it has none."""
        if self.annotations is None:
            raise KeyError(annotation_token)
        return self.annotations.visibility_level[self.annotations.row_of[annotation_token]]
