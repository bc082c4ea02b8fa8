"""Benchmark: `prepare talk2car` on a Talk2Car-sized input (12,000 commands) and CLI start-up.

    python benchmarks/prepare.py [--commands 12000]

Baselines measured in the same run:
- ``json.load`` of the same command files (the floor any loader pays to read them);
- ``python -c pass`` (the floor of any Python command) for ``llmrg-data --help``.
The commands are synthetic copies of the shared real val/test records (new tokens) when
``../shared/data`` is present, else the demo generator's records, so the field mix is realistic.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from _timing import best, compile_packages

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "talk2car"


def _records() -> list[dict[str, object]]:
    if (SHARED / "val_commands.json").is_file():
        records: list[dict[str, object]] = []
        for split in ("val", "test"):
            records += json.loads((SHARED / f"{split}_commands.json").read_text())["commands"]
        return records
    from llmrg_data.demo import generate_demo_talk2car

    root = generate_demo_talk2car(Path(tempfile.mkdtemp()) / "demo", n_frames=60)
    return json.loads((root / "commands" / "val_commands.json").read_text())["commands"]


def _write_root(root: Path, total: int) -> None:
    base = _records()
    (root / "commands").mkdir(parents=True)
    sizes = {"train": int(total * 0.7), "val": int(total * 0.1)}
    sizes["test"] = total - sizes["train"] - sizes["val"]
    counter = 0
    for split, size in sizes.items():
        commands = []
        for i in range(size):
            record = dict(base[counter % len(base)])
            record["command_token"] = f"{counter:032x}"
            record["t2c_img"] = f"img_{split}_{i}.jpg"
            commands.append(record)
            counter += 1
        (root / "commands" / f"{split}_commands.json").write_text(
            json.dumps({"commands": commands, "scene_tokens": []})
        )


def main() -> None:
    """Time prepare against json.load, and --help against an empty interpreter."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commands", type=int, default=12000)
    args = parser.parse_args()
    compile_packages()

    from llmrg_data.loaders.talk2car import prepare_talk2car

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "root"
        _write_root(root, args.commands)
        files = sorted((root / "commands").glob("*.json"))
        floor = best(lambda: [json.loads(f.read_text()) for f in files])
        prepare = best(lambda: prepare_talk2car(root, Path(tmp) / "out"))
        cli = [sys.executable, "-m", "llmrg_data.cli.main"]
        cli_prepare = best(
            lambda: subprocess.run(
                [*cli, "prepare", "talk2car", "--root", str(root), "--out", str(Path(tmp) / "o2")],
                check=True,
                capture_output=True,
            ),
            repeat=2,
        )
        help_time = best(lambda: subprocess.run([*cli, "--help"], check=True, capture_output=True), repeat=5)
        empty = best(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), repeat=5)

    print(f"commands: {args.commands:,} (train/val/test 70/10/20)")
    print(f"json.load baseline           {floor:8.3f} s")
    print(f"prepare_talk2car (library)   {prepare:8.3f} s   {prepare / floor:6.1f}x json.load")
    print(f"llmrg-data prepare (CLI)     {cli_prepare:8.3f} s   {cli_prepare / floor:6.1f}x json.load")
    print(f"python -c pass baseline      {empty:8.3f} s")
    print(f"llmrg-data --help            {help_time:8.3f} s   {help_time / empty:6.1f}x empty interpreter")


if __name__ == "__main__":
    main()
