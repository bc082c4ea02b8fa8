"""``llmrg-data demo``: the whole pipeline on a sample the package generates.

    outputs = run_demo(Path("llmrg-demo"))
    outputs.steps      # [(step name, path written), ...] in order

Steps: generate a synthetic Talk2Car (official layout) -> ``prepare talk2car`` with its
proposals -> run the model-free ``category-match`` and ``oracle`` methods -> score both on val
-> build a leaderboard site. Later steps call the other rooms (methods, evaluators,
leaderboard) through their public functions, imported here lazily.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from llmrg_data.demo.synthetic import generate_demo_talk2car
from llmrg_data.loaders.talk2car import PrepareResult, prepare_talk2car

DEMO_METHODS = ("category-match", "oracle")
StepCallback = Callable[[str, Path], None]


@dataclass
class DemoOutputs:
    """What the demo wrote, step by step."""

    root: Path
    prepared: PrepareResult | None = None
    steps: list[tuple[str, Path]] = field(default_factory=list)
    scores: dict[str, dict[str, object]] = field(default_factory=dict)


def run_demo(out: str | Path, n_frames: int = 30, seed: int = 0, on_step: StepCallback | None = None) -> DemoOutputs:
    """Run generate -> prepare -> methods -> score -> leaderboard under ``out``."""
    out = Path(out)
    outputs = DemoOutputs(root=out)

    def record(name: str, path: Path) -> None:
        outputs.steps.append((name, path))
        if on_step is not None:
            on_step(name, path)

    source = generate_demo_talk2car(out / "source" / "talk2car", n_frames=n_frames, seed=seed)
    record("synthetic Talk2Car (official layout)", source)
    outputs.prepared = prepare_talk2car(
        source, out / "prepared", proposals=source / "talk2car_w_rpn_no_duplicates.json"
    )
    for split, path in outputs.prepared.paths.items():
        record(f"prepared {split}", path)

    from evaluators import score_predictions
    from leaderboard import add_entry, build_site
    from methods import run_method

    board = out / "board"
    for split in ("val", "test"):
        data = outputs.prepared.paths[split]
        for method in DEMO_METHODS:
            predictions = out / "runs" / f"{method}-{split}.jsonl"
            run_method(method, data, predictions)
            record(f"{method} predictions ({split})", predictions)
            report = score_predictions(predictions, data)
            outputs.scores[f"{method}/{split}"] = report.to_dict()
            add_entry(board, predictions, data, name=method, baseline=method == "oracle")
        record(f"leaderboard entries ({split})", board)
    site = build_site(board, out / "site")
    record("leaderboard page", site)
    return outputs
