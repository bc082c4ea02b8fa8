"""`llmrg-data demo`: the whole pipeline in an empty folder, with no dataset and no model."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq

from llmrg_data.demo import command_counts, generate_demo_talk2car


def test_generator_is_deterministic_and_in_the_official_layout(tmp_path: Path) -> None:
    first = generate_demo_talk2car(tmp_path / "a", n_frames=9, seed=3)
    second = generate_demo_talk2car(tmp_path / "b", n_frames=9, seed=3)
    for name in ("commands/val_commands.json", "commands/test_commands.json", "talk2car_w_rpn_no_duplicates.json"):
        assert (first / name).read_bytes() == (second / name).read_bytes()
    payload = json.loads((first / "commands" / "val_commands.json").read_text())
    assert set(payload) == {"commands", "scene_tokens"}
    record = payload["commands"][0]
    assert set(record) == {
        "scene_token", "sample_token", "translation", "size", "rotation", "command",
        "obj_name", "box_token", "command_token", "2d_box", "t2c_img",
    }  # fmt: skip
    assert all(isinstance(v, str) for v in record["rotation"])
    assert (first / "images" / record["t2c_img"]).is_file()
    counts = command_counts(first)
    assert counts["val"] > counts["test"] > 0


def test_templates_cover_every_expression_kind(tmp_path: Path) -> None:
    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=40)
    texts = [
        c["command"]
        for split in ("val", "test")
        for c in json.loads((root / "commands" / f"{split}_commands.json").read_text())["commands"]
    ]
    joined = "\n".join(texts)
    for marker in (
        " on the left",
        " on the right",
        " next to the ",
        " from the left",
        " red ",
        " parked ",
        " walking ",
    ):
        assert marker in joined, marker


def test_demo_end_to_end_in_an_empty_folder(cli, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = cli("demo", "--out", out, "--frames", "12")
    assert result.code == 0, result
    for line in ("prepared val", "category-match predictions (val + test)", "leaderboard page", "error gallery"):
        assert line in result.stdout
    site = out / "site" / "index.html"
    page = site.read_text()
    assert "Oracle (best candidate)" in page and 'href="gallery/index.html"' in page
    assert (out / "site" / "gallery" / "index.html").is_file()
    assert (out / "site" / "tables.tex").is_file()
    assert pq.read_table(out / "prepared" / "talk2car" / "val.parquet").num_rows > 0
    results = out / "board" / "entries" / "oracle-best-candidate" / "results"
    oracle = {split: json.loads((results / f"talk2car.{split}.json").read_text()) for split in ("val", "test")}
    rows = [json.loads(line) for line in (out / "runs" / "oracle.jsonl").read_text().splitlines()]
    val_rows = pq.read_table(out / "prepared" / "talk2car" / "val.parquet").num_rows
    test_rows = pq.read_table(out / "prepared" / "talk2car" / "test.parquet").num_rows
    assert len(rows) == val_rows + test_rows
    meta = json.loads((out / "runs" / "oracle.meta.json").read_text())
    assert meta["method"] == "oracle" and len(meta["parts"]) == 2
    # the oracle picks the best proposal, and the demo's proposals are jittered ground truth
    assert oracle["val"]["acc@0.5"] == oracle["test"]["acc@0.5"] == 1.0
    assert oracle["val"]["n"] == val_rows and oracle["test"]["n"] == test_rows
    assert "100.00" in result.stdout.split("│ oracle / val")[1].splitlines()[0]
    # the robot path: generator -> prepare robot -> model-free methods -> score
    assert (out / "prepared" / "robot" / "test.parquet").is_file()
    assert "100.00" in result.stdout.split("│ robot: oracle / test")[1].splitlines()[0]
    # every scored split of every dataset on the board is on the page: Talk2Car and the robot capture
    from leaderboard import load_board

    board = load_board(out / "board")
    assert {ds for ds, _ in board.splits()} == {"talk2car", "robot"}
    for dataset, split in board.splits():
        assert f'id="s-{dataset}-{split}"' in page and f'id="t-{dataset}-{split}"' in page, (dataset, split)
    assert "Oracle (robot)" in page and "<h2>Robot capture</h2>" in page
    # running again replaces the earlier demo
    assert cli("demo", "--out", out, "--frames", "6").code == 0


def test_demo_refuses_a_folder_that_is_not_a_demo(cli, tmp_path: Path) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("keep me")
    result = cli("demo", "--out", tmp_path / "mine")
    assert result.code == 2
    assert "is not empty and does not hold an earlier demo" in result.stderr
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "keep me"
