"""The real Talk2Car board: the shipped reported rows plus the C4AV baseline re-scored on val and test.

    result = build_talk2car("/tmp/talk2car-site", shared_data="../shared/data")
    result.index            # /tmp/talk2car-site/index.html; the board is /tmp/talk2car-site/board/

The shipped board (``leaderboard/boards/talk2car/``) holds the published numbers as reported
entries: the Talk2Car leaderboard (AP50 on test, counted with IoU > 0.5, the official rule) and the
LLM-RG paper (Acc@0.5 on val and test, IoU >= 0.5). This recipe copies it, prepares Talk2Car val and
test from ``SHARED/talk2car/{val,test}_commands.json`` (with Talk2Car-Expr attributes when present),
scores ``SHARED/talk2car/predictions/c4av_baseline.json`` on both splits under the board's official
rule (43.51 % val, 44.05 % test) and builds every output.

Layout of ``out_dir``: ``board/`` (the board), ``prepared/talk2car/{val,test}.parquet`` (the
prepared splits, kept so that ``leaderboard rescore --board OUT/board`` finds them again: the
board stores their paths relative to itself), and the site files. The predictions are *not*
copied (they are licensed data): the entry keeps their sha256 and path, and ``copy_predictions``
copies them. The prepared splits hold the licensed commands, so ``out_dir`` belongs outside a
git clone (or in its ``.gitignore``).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    from leaderboard.registry import Progress
    from leaderboard.site import BuildResult

BOARD_DIR = Path(__file__).resolve().parent / "boards" / "talk2car"
C4AV_ID = "c4av-baseline"


def _require(path: Path, what: str) -> Path:
    if not path.is_file():
        raise InputError(path, f"{what} not found (expected the shared Talk2Car data here)")
    return path


def build_talk2car(
    out_dir: str | Path,
    shared_data: str | Path = "../shared/data",
    n_boot: int | None = None,
    progress: Progress | None = None,
    copy_predictions: bool = False,
    ci: str | None = None,
    latex_layout: str = "single",
) -> BuildResult:
    """Build the Talk2Car board into ``out_dir`` (the board under ``out_dir/board``); returns the BuildResult."""
    from leaderboard.board import load_board, write_config
    from leaderboard.registry import add, publish_dir
    from leaderboard.site import build
    from llmrg_data.loaders.talk2car import prepare_talk2car

    shared = Path(shared_data)
    talk2car = shared / "talk2car"
    commands = {split: _require(talk2car / f"{split}_commands.json", f"{split} commands") for split in ("val", "test")}
    predictions = _require(talk2car / "predictions" / "c4av_baseline.json", "C4AV baseline predictions")
    expr = shared / "talk2car-expr"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="talk2car-board-") as tmp:
        work = Path(tmp)
        root = work / "talk2car_root" / "commands"
        root.mkdir(parents=True)
        for path in commands.values():
            (root / path.name).symlink_to(path.resolve())
        if progress:
            progress("preparing Talk2Car val and test")
        prepared = prepare_talk2car(
            root.parent, out / "prepared", splits=["val", "test"], expr_dir=expr if expr.is_dir() else None
        )
    # The board is built beside its final place (so the relative paths it stores hold) and renamed there.
    board_dir = Path(tempfile.mkdtemp(prefix=".board-new-", dir=out))
    try:
        shutil.rmtree(board_dir)
        shutil.copytree(BOARD_DIR, board_dir)
        if n_boot is not None:
            board = load_board(board_dir)
            board.config.n_boot = n_boot
            write_config(board_dir, board.config)
        add(
            board_dir,
            predictions,
            [prepared.paths["val"], prepared.paths["test"]],
            name="C4AV baseline",
            entry_id=C4AV_ID,
            baseline=True,
            code_url="https://github.com/talk2car/Talk2Car",
            description="The official Commands for Autonomous Vehicles (C4AV) challenge baseline's predictions "
            "(baseline/predictions.json of the Talk2Car repository), re-scored from its file.",
            progress=progress,
            copy_predictions=copy_predictions,
        )
        publish_dir(board_dir, out / "board")
    except BaseException:
        shutil.rmtree(board_dir, ignore_errors=True)
        raise
    return build(out / "board", out, ci=ci, latex_layout=latex_layout)


def unignored_in_clone(path: str | Path) -> Path | None:
    """The git work tree ``path`` lies in when git would take it (not ignored); ``None`` otherwise or without git.

    The Talk2Car board's output holds the prepared (licensed) commands: worth a warning inside a clone.
    """
    import subprocess

    git = shutil.which("git")
    folder = Path(path).resolve()
    if git is None or not folder.is_dir():
        return None
    top = subprocess.run([git, "-C", str(folder), "rev-parse", "--show-toplevel"], capture_output=True, text=True)
    if top.returncode != 0:
        return None
    root = top.stdout.strip()
    ignored = subprocess.run([git, "-C", root, "check-ignore", "-q", str(folder)], capture_output=True)
    return None if ignored.returncode == 0 else Path(root)
