"""Talk2Car commands -> the shared schema.

    result = prepare_talk2car(root, out)                     # every split found under root
    result = prepare_talk2car(root, out, splits=["val"],     # one split, with optional inputs
                              proposals=rpn_json, expr_dir=expr_folder)
    result.paths["val"]                                      # OUT/talk2car/val.parquet
    result.summaries["val"].null_targets                     # counts for the summary table

Inputs (``root`` is a Talk2Car checkout or a Talk2Car-Slim folder):

- ``ROOT/{split}_commands.json``, ``ROOT/commands/{split}_commands.json`` or
  ``ROOT/data/commands/{split}_commands.json``: ``{"commands": [...], "scene_tokens": [...]}``. Every released variant is read: v1.1+ with
  ``2d_box`` and ``t2c_img``; the 2022 test file with ground truth; the older test file without
  boxes (rows get a null target); v1.0 files without ``2d_box`` (null target box, counted).
- ``ROOT/images/{t2c_img}`` (Talk2Car-Slim, one image per command), optional: sizes come from
  the file headers; without images every row gets the documented 1600x900.
- ``proposals``: the C4AV CenterNet file ``talk2car_w_rpn_no_duplicates.json``
  (``{split: {"<i>": {command_token, centernet: [{bbox, class, score}, ...], ...}}}``),
  stored as candidates with ``source="proposal"``.
- ``expr_dir``: Talk2Car-Expr ``talk2car_expr_{split}.json`` files, stored in ``target_attributes``.

Boxes stay as the files give them: ``2d_box`` is ``[x, y, w, h]`` integer pixels, top-left
origin, and becomes float ``target_box`` unchanged. ``target_box_3d.rotation`` is the command's
``rotation`` with the schema's sign convention applied (``w >= 0``, :func:`quaternions.positive_w`,
as the nuScenes loader does): q and -q are one rotation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from llmrg_data import quaternions
from llmrg_data.boxes import box_problem
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file
from llmrg_data.loaders.images import image_size
from llmrg_data.loaders.jsonfile import read_json
from llmrg_data.schema import provenance, rows_to_table, validate_table, write_table

DATASET = "talk2car"
KNOWN_SPLITS = ("train", "val", "test")
DEFAULT_IMAGE_SIZE = (1600, 900)  # Talk2Car / nuScenes CAM_FRONT
REQUIRED_KEYS = ("command_token", "command", "sample_token")

ProgressCallback = Callable[[str, int, int], None]


@dataclass
class SplitSummary:
    """Counts for one prepared split, shown in the CLI's summary table."""

    split: str
    rows: int = 0
    null_targets: int = 0
    missing_images: int = 0
    images_found: int = 0
    candidates: int = 0
    rows_with_candidates: int = 0
    attributes: int = 0
    variant: str = ""
    missing_image_examples: list[str] = field(default_factory=list)

    @property
    def candidates_per_row(self) -> float:
        """Mean number of candidates per row (0 when there are none)."""
        return self.candidates / self.rows if self.rows else 0.0


@dataclass
class PrepareResult:
    """Where each split was written and its summary."""

    paths: dict[str, Path]
    summaries: dict[str, SplitSummary]


def find_commands_dir(root: Path) -> Path:
    """The folder holding ``{split}_commands.json``: ``ROOT`` itself, ``ROOT/commands`` or ``ROOT/data/commands``."""
    if not root.exists():
        raise InputError(root, "folder not found")
    if not root.is_dir():
        raise InputError(root, "is not a folder (expected the Talk2Car root)")
    for candidate in (root, root / "commands", root / "data" / "commands"):
        if any((candidate / f"{split}_commands.json").is_file() for split in KNOWN_SPLITS):
            return candidate
    raise InputError(
        root,
        "has no train/val/test_commands.json in it, in commands/ or in data/commands/: give the folder that holds "
        "them (Talk2Car's data/commands/) or a Talk2Car checkout",
    )


def resolve_splits(commands_dir: Path, splits: Sequence[str] | None) -> list[str]:
    """The splits to prepare: the ones asked for (each must exist), else every one present."""
    if splits:
        for split in splits:
            if split not in KNOWN_SPLITS:
                raise InputError(None, f"unknown split {split!r} (expected one of {', '.join(KNOWN_SPLITS)})")
        for split in splits:
            path = commands_dir / f"{split}_commands.json"
            if not path.is_file():
                raise InputError(path, "file not found")
        return list(dict.fromkeys(splits))
    present = [s for s in KNOWN_SPLITS if (commands_dir / f"{s}_commands.json").is_file()]
    if not present:
        raise InputError(commands_dir, "has none of train/val/test_commands.json")
    return present


def _float_list(values: Any, path: Path, record: str, name: str, length: int) -> list[float] | None:
    if values is None:
        return None
    if not isinstance(values, (list, tuple)) or len(values) != length:
        raise InputError(path, f"{name} must be a list of {length} numbers, got {values!r}", record)
    out: list[float] = []
    for value in values:
        try:
            number = float(value)  # rotation is stored as strings in the official files
        except (TypeError, ValueError):
            raise InputError(path, f"{name} has a non-numeric value {value!r}", record) from None
        except OverflowError:  # an integer beyond float64
            raise InputError(path, f"{name} has a non-finite value {value!r}", record) from None
        if not math.isfinite(number):
            raise InputError(path, f"{name} has a non-finite value {value!r}", record)
        out.append(number)
    return out


def _check_box(box: Any, width: int, height: int, path: Path, record: str, name: str = "2d_box") -> list[float]:
    problem = box_problem(box)
    if problem:
        raise InputError(path, f"{name} {problem}", record)
    x, y, w, h = (float(v) for v in box)
    if x < 0 or y < 0 or x + w > width or y + h > height:
        raise InputError(path, f"{name} {list(box)} lies outside the {width}x{height} image", record)
    return [x, y, w, h]


def read_commands(path: Path) -> list[dict[str, Any]]:
    """The command records of one ``{split}_commands.json``, with their shape checked."""
    payload = read_json(path)
    if not isinstance(payload, dict) or not isinstance(payload.get("commands"), list):
        kind = type(payload).__name__
        raise InputError(path, f"expected an object with a 'commands' list, got {kind}")
    commands = payload["commands"]
    seen: dict[str, int] = {}
    for index, record in enumerate(commands):
        where = f"commands[{index}]"
        if not isinstance(record, dict):
            raise InputError(path, f"record is {type(record).__name__}, expected an object", where)
        for key in REQUIRED_KEYS:
            value = record.get(key)
            if not isinstance(value, str) or not value:
                raise InputError(path, f"record has no {key}", where)
        token = record["command_token"]
        if token in seen:
            raise InputError(path, f"duplicate command_token {token} (first at commands[{seen[token]}])", where)
        seen[token] = index
    return commands


def read_proposals(path: Path) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """C4AV CenterNet proposals: ``{split: {command_token: [candidate, ...]}}`` in schema form."""
    payload = read_json(path)
    if not isinstance(payload, dict):
        raise InputError(path, f"expected an object keyed by split, got {type(payload).__name__}")
    by_split: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for split, entries in payload.items():
        if not isinstance(entries, dict):
            raise InputError(path, f"split {split!r} must map '<i>' to an entry, got {type(entries).__name__}")
        tokens: dict[str, list[dict[str, Any]]] = {}
        for key, entry in entries.items():
            where = f"{split}[{key!r}]"
            if not isinstance(entry, dict) or not isinstance(entry.get("command_token"), str):
                raise InputError(path, "entry has no command_token", where)
            detections = entry.get("centernet")
            if not isinstance(detections, list):
                raise InputError(path, "entry has no 'centernet' list", where)
            candidates = []
            for number, detection in enumerate(detections):
                if not isinstance(detection, dict):
                    raise InputError(path, f"centernet[{number}] is not an object", where)
                box: Any = detection.get("bbox")
                problem = box_problem(box)
                if problem:
                    raise InputError(path, f"centernet[{number}] bbox {problem}", where)
                score = detection.get("score")
                candidates.append(
                    {
                        "id": str(number),
                        "category": None if detection.get("class") is None else str(detection["class"]),
                        "box": [float(v) for v in box],
                        "score": None if score is None else float(score),
                        "source": "proposal",
                    }
                )
            tokens[entry["command_token"]] = candidates
        by_split[split] = tokens
    return by_split


def read_expr(path: Path) -> dict[str, dict[str, Any]]:
    """Talk2Car-Expr attributes keyed by command_token, in ``target_attributes`` form."""
    payload = read_json(path)
    if not isinstance(payload, dict):
        raise InputError(path, f"expected an object keyed by command_token, got {type(payload).__name__}")
    attributes: dict[str, dict[str, Any]] = {}
    for token, entry in payload.items():
        if not isinstance(entry, dict):
            raise InputError(path, f"entry is {type(entry).__name__}, expected an object", token)
        box = entry.get("obj_box")
        if box is not None and box_problem(box):
            raise InputError(path, f"obj_box {box_problem(box)}", token)

        def text(key: str, entry: dict[str, Any] = entry) -> str | None:
            value = entry.get(key)
            return None if value is None else str(value)

        attributes[token] = {
            "color": text("color"),
            "action": text("action"),
            "location": text("location"),
            "description": text("description"),
            "category": text("class"),
            "box": None if box is None else [float(v) for v in box],
        }
    return attributes


def _variant(commands: Sequence[dict[str, Any]]) -> str:
    has_box = sum(1 for c in commands if c.get("2d_box") is not None)
    if not commands:
        return "empty"
    if has_box == len(commands):
        return "v1.1+ (2d_box)"
    if has_box == 0:
        return "no boxes (hidden test or v1.0)"
    return "partial boxes"


def build_rows(
    split: str,
    commands: Sequence[dict[str, Any]],
    commands_path: Path,
    images_dir: Path | None,
    proposals: Mapping[str, list[dict[str, Any]]] | None,
    attributes: Mapping[str, dict[str, Any]] | None,
    on_progress: ProgressCallback | None = None,
) -> tuple[list[dict[str, Any]], SplitSummary]:
    """Rows of the shared schema for one split's commands, and the split's counts."""
    summary = SplitSummary(split=split, variant=_variant(commands))
    rows: list[dict[str, Any]] = []
    total = len(commands)
    for index, record in enumerate(commands):
        token = record["command_token"]
        where = f"commands[{index}] (command_token {token})"
        image_name = record.get("t2c_img")
        image_path = f"images/{image_name}" if image_name else None
        width, height = DEFAULT_IMAGE_SIZE
        if images_dir is not None and image_name:
            file = images_dir / image_name
            if file.is_file():
                width, height = image_size(file)
                summary.images_found += 1
            else:
                summary.missing_images += 1
                if len(summary.missing_image_examples) < 3:
                    summary.missing_image_examples.append(str(file))
        elif image_name:
            summary.missing_images += 1
        box = record.get("2d_box")
        target_box = None if box is None else _check_box(box, width, height, commands_path, where)
        translation = _float_list(record.get("translation"), commands_path, where, "translation", 3)
        size = _float_list(record.get("size"), commands_path, where, "size", 3)
        rotation = _float_list(record.get("rotation"), commands_path, where, "rotation", 4)
        box_3d = None
        if translation is not None and size is not None and rotation is not None:
            rotation = quaternions.positive_w(rotation).tolist()  # the schema's sign convention, w >= 0
            box_3d = {"center": translation, "size": size, "rotation": rotation, "frame": "camera"}
        if target_box is None:
            summary.null_targets += 1
        candidates = proposals.get(token) if proposals is not None else None
        if candidates:
            summary.candidates += len(candidates)
            summary.rows_with_candidates += 1
        attribute = attributes.get(token) if attributes is not None else None
        if attribute is not None:
            summary.attributes += 1
        rows.append(
            {
                "sample_id": token,
                "dataset": DATASET,
                "split": split,
                "expression": record["command"],
                "frame_id": record["sample_token"],
                "scene_id": record.get("scene_token"),
                "image_path": image_path,
                "image_width": width,
                "image_height": height,
                "target_box": target_box,
                "target_category": record.get("obj_name"),
                "target_id": record.get("box_token"),
                "target_box_3d": box_3d,
                "candidates": candidates,
                "target_attributes": attribute,
            }
        )
        if on_progress is not None and (index % 500 == 0 or index == total - 1):
            on_progress(split, index + 1, total)
    summary.rows = len(rows)
    return rows, summary


def prepare_talk2car(
    root: str | Path,
    out: str | Path,
    splits: Sequence[str] | None = None,
    proposals: str | Path | None = None,
    expr_dir: str | Path | None = None,
    on_progress: ProgressCallback | None = None,
) -> PrepareResult:
    """Prepare Talk2Car splits into ``OUT/talk2car/{split}.parquet``.

    Every split is read and validated before any file is written; each file is written to a
    temporary name and renamed, so a failure leaves no partial output.
    """
    root = Path(root)
    commands_dir = find_commands_dir(root)
    chosen = resolve_splits(commands_dir, splits)
    images_dir = root / "images" if (root / "images").is_dir() else None
    proposals_path = Path(proposals) if proposals is not None else None
    proposal_table = read_proposals(proposals_path) if proposals_path is not None else None
    expr_root = Path(expr_dir) if expr_dir is not None else None
    if expr_root is not None and not expr_root.is_dir():
        raise InputError(expr_root, "folder not found (expected talk2car_expr_{split}.json files)")
    if expr_root is not None and not any((expr_root / f"talk2car_expr_{split}.json").is_file() for split in chosen):
        names = ", ".join(f"talk2car_expr_{split}.json" for split in chosen)
        raise InputError(expr_root, f"has none of {names} (the Talk2Car-Expr files for the chosen splits)")

    tables = {}
    summaries: dict[str, SplitSummary] = {}
    for split in chosen:
        commands_path = commands_dir / f"{split}_commands.json"
        commands = read_commands(commands_path)
        sources = [{"name": commands_path.name, "sha256": sha256_file(commands_path)}]
        split_proposals = None
        if proposal_table is not None and proposals_path is not None:
            split_proposals = proposal_table.get(split, {})
            sources.append({"name": proposals_path.name, "sha256": sha256_file(proposals_path)})
        split_attributes = None
        if expr_root is not None:
            expr_path = expr_root / f"talk2car_expr_{split}.json"
            if expr_path.is_file():
                split_attributes = read_expr(expr_path)
                sources.append({"name": expr_path.name, "sha256": sha256_file(expr_path)})
        rows, summary = build_rows(
            split, commands, commands_path, images_dir, split_proposals, split_attributes, on_progress
        )
        table = rows_to_table(rows)
        validate_table(table, source=commands_path)
        options = {
            "image_root": str(root.resolve()),  # image_path is relative to it
            "images": images_dir is not None,
            "proposals": proposals_path is not None,
            "expr": split_attributes is not None,
            "default_image_size": list(DEFAULT_IMAGE_SIZE),
        }
        tables[split] = (table, provenance(DATASET, split, sources, options))
        summaries[split] = summary

    out_dir = Path(out) / DATASET
    paths = {}
    for split, (table, meta) in tables.items():
        paths[split] = write_table(table, out_dir / f"{split}.parquet", meta)
    return PrepareResult(paths=paths, summaries=summaries)
