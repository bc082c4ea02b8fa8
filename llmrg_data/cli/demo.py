"""``llmrg-data demo``: the whole pipeline on a generated sample, no dataset needed."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add the ``demo`` command to the main app."""
    from llmrg_data.cli.common import examples

    app.command(
        "demo",
        rich_help_panel="Data",
        epilog=examples("llmrg-data demo", "llmrg-data demo --out /tmp/llmrg-demo --frames 60 --seed 1"),
    )(demo_command)


def demo_command(
    out: Path = typer.Option(Path("llmrg-demo"), "--out", help="Folder for everything the demo writes."),
    frames: int = typer.Option(30, "--frames", min=3, help="Number of synthetic frames to generate."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the generator."),
) -> None:
    """Generate a small synthetic Talk2Car and run prepare -> method -> score -> leaderboard on it."""
    from rich.markup import escape
    from rich.table import Table

    from llmrg_data.cli.common import console
    from llmrg_data.demo.pipeline import run_demo

    def on_step(name: str, path: Path) -> None:
        console().print(f"[green]✓[/green] {escape(name)}: {escape(str(path))}", highlight=False, soft_wrap=True)

    outputs = run_demo(out, n_frames=frames, seed=seed, on_step=on_step)
    if outputs.scores:
        table = Table(title="demo scores (Acc@0.5, paper rule IoU ≥ 0.5)", title_justify="left")
        for column in ("method / split", "n", "Acc@0.5", "95% CI", "mean IoU"):
            table.add_column(column, justify="left" if column.startswith("method") else "right")
        from evaluators.intervals import MIN_CLUSTERS

        few: set[int] = set()  # the frame counts of the intervals marked †
        for key, result in outputs.scores.items():
            low, high = result["ci95"]["acc@0.5"]
            frames = result["bootstrap"]["clusters"]
            if frames < MIN_CLUSTERS:
                few.add(frames)
            table.add_row(
                key,
                str(result["n"]),
                f"{100 * result['acc@0.5']:.2f}",
                f"[{100 * low:.1f}, {100 * high:.1f}]" + (" †" if frames < MIN_CLUSTERS else ""),
                f"{result['mean_iou']:.3f}",
            )
        if few:
            counts = ", ".join(str(k) for k in sorted(few))
            table.caption = f"† interval from fewer than {MIN_CLUSTERS} frames ({counts}): rough"
        console().print(table)
    console().print(
        f"Open {outputs.site} in a browser to see the leaderboard.", highlight=False, markup=False, soft_wrap=True
    )
