"""``llmrg-data demo``: the whole pipeline on a sample the package generates.

    outputs = run_demo(Path("llmrg-demo"))
    outputs.steps      # [(step name, path written), ...] in order

Steps: generate a synthetic Talk2Car (official layout) -> ``prepare talk2car`` with its
proposals -> run the model-free methods on val and test and merge each method's two runs into
one submission -> score them -> add them to a leaderboard and build its site -> an error
gallery for the first method; a synthetic robot capture folder -> ``prepare robot`` ->
model-free methods -> score -> the same board, so the page shows every scored split of both
datasets. Later steps call the other rooms (methods, evaluators,
leaderboard) through their public functions, imported here lazily; none needs a model, a GPU
or an optional extra.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from llmrg_data.demo.synthetic import generate_demo_talk2car
from llmrg_data.errors import InputError
from llmrg_data.loaders.talk2car import PrepareResult, prepare_talk2car

# (method, leaderboard name, baseline?) — all model-free, so the demo runs anywhere.
DEMO_METHODS = (
    ("category-match", "Category match (model-free)", False),
    ("largest", "Largest box", True),
    ("center", "Most central box", True),
    ("oracle", "Oracle (best candidate)", True),
)
StepCallback = Callable[[str, Path], None]


@dataclass
class DemoOutputs:
    """What the demo wrote, step by step, and the scores on each split."""

    root: Path
    prepared: PrepareResult | None = None
    steps: list[tuple[str, Path]] = field(default_factory=list)
    scores: dict[str, dict[str, Any]] = field(default_factory=dict)
    site: Path | None = None


def run_demo(out: str | Path, n_frames: int = 30, seed: int = 0, on_step: StepCallback | None = None) -> DemoOutputs:
    """Run generate -> prepare -> methods -> score -> leaderboard -> gallery under ``out``.

    ``out`` must be empty or absent, or hold an earlier demo (which is replaced).
    """
    out = Path(out)
    _clear(out)
    outputs = DemoOutputs(root=out)

    def record(name: str, path: Path) -> None:
        outputs.steps.append((name, path))
        if on_step is not None:
            on_step(name, path)

    source = generate_demo_talk2car(out / "source" / "talk2car", n_frames=n_frames, seed=seed)
    record("synthetic Talk2Car in the official layout", source)
    outputs.prepared = prepare_talk2car(
        source, out / "prepared", proposals=source / "talk2car_w_rpn_no_duplicates.json"
    )
    splits = outputs.prepared.paths
    for split, path in splits.items():
        record(f"prepared {split} ({outputs.prepared.summaries[split].rows} expressions)", path)

    import leaderboard
    from evaluators import score_predictions
    from methods import merge_predictions, run_method

    board = out / "board"
    leaderboard.init_board(board, title="llmrg-data demo", description="Model-free methods on the synthetic demo data.")
    submissions: dict[str, Path] = {}
    for method, name, baseline in DEMO_METHODS:
        parts = []
        for split, data in splits.items():
            part = out / "runs" / split / f"{method}.jsonl"
            run_method(method, data, part)
            report = score_predictions(part, data)
            outputs.scores[f"{method} / {split}"] = report.to_dict()
            parts.append(part)
        submission = merge_predictions(parts, out / "runs" / f"{method}.jsonl")
        submissions[method] = submission
        record(f"{method} predictions (val + test)", submission)
        leaderboard.add(
            board,
            submission,
            list(splits.values()),
            name=name,
            baseline=baseline,
            description=f"llmrg-data run {method}",
        )
    _robot_demo(out, seed, outputs, record, board)
    record("leaderboard board (plain files)", board)
    from leaderboard.viz import build_gallery

    first = DEMO_METHODS[0][0]
    gallery = build_gallery(submissions[first], splits["val"], source, out / "site" / "gallery", home="../index.html")
    record(f"error gallery of {first} on val", gallery)
    site = leaderboard.build_site(
        board, out / "site", extra_links=[(f"error gallery ({first}, val)", "gallery/index.html")]
    )
    outputs.site = site
    record("leaderboard page", site)
    return outputs


ROBOT_METHODS = (("category-match", "Category match (robot)"), ("oracle", "Oracle (robot)"))


def _robot_demo(out: Path, seed: int, outputs: DemoOutputs, record: StepCallback, board: Path) -> None:
    """A synthetic robot capture folder -> ``prepare robot`` -> model-free methods -> score -> the board."""
    import leaderboard
    from evaluators import score_predictions
    from llmrg_data.loaders.robot import prepare_robot
    from llmrg_data.loaders.robot_synthetic import generate_robot_capture
    from methods import merge_predictions, run_method

    capture = generate_robot_capture(out / "source" / "robot", n_images=6, seed=seed)
    record("synthetic robot capture folder (COCO + JSONL)", capture)
    prepared = prepare_robot(capture, out / "prepared")
    parts: dict[str, list[Path]] = {method: [] for method, _ in ROBOT_METHODS}
    for split, data in prepared.paths.items():
        record(f"prepared robot {split} ({prepared.summaries[split].rows} expressions)", data)
        for method, _ in ROBOT_METHODS:
            predictions = out / "runs" / "robot" / f"{method}-{split}.jsonl"
            run_method(method, data, predictions)
            outputs.scores[f"robot: {method} / {split}"] = score_predictions(predictions, data).to_dict()
            record(f"robot {method} predictions ({split})", predictions)
            parts[method].append(predictions)
    for method, name in ROBOT_METHODS:
        submission = merge_predictions(parts[method], out / "runs" / "robot" / f"{method}.jsonl")
        leaderboard.add(
            board, submission, list(prepared.paths.values()), name=name, description=f"llmrg-data run {method}"
        )


def _clear(out: Path) -> None:
    """Refuse a non-empty folder that is not an earlier demo; remove an earlier demo."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    entries = {p.name for p in out.iterdir()}
    if not entries:
        return
    if not (out / "source" / "talk2car" / "commands").is_dir() or not entries <= {
        "source",
        "prepared",
        "runs",
        "board",
        "site",
    }:
        raise InputError(out, "is not empty and does not hold an earlier demo: choose another --out")
    for name in entries:
        shutil.rmtree(out / name)
