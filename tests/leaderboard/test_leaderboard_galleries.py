"""`leaderboard build --gallery-images`: an error gallery per entry and split, linked from the page."""

from __future__ import annotations

from pathlib import Path

from llmrg_data.demo import generate_demo_talk2car
from llmrg_data.loaders.talk2car import prepare_talk2car
from methods import run_method


def test_build_links_a_gallery_per_entry_and_split(cli, tmp_path: Path) -> None:
    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=6)
    data = prepare_talk2car(root, tmp_path / "prepared", proposals=root / "talk2car_w_rpn_no_duplicates.json").paths[
        "val"
    ]
    run_method("largest", data, tmp_path / "largest.jsonl")
    assert (
        cli(
            "leaderboard",
            "add",
            tmp_path / "largest.jsonl",
            "--board",
            tmp_path / "board",
            "--data",
            data,
            "--name",
            "Largest <b>box</b>",
        ).code
        == 0
    )
    site = tmp_path / "site"
    result = cli(
        "leaderboard", "build", "--board", tmp_path / "board", "--out", site, "--gallery-images", root, "--data", data
    )
    assert result.code == 0, result
    page = (site / "index.html").read_text()
    gallery = site / "galleries" / "largest-b-box-b" / "talk2car.val" / "index.html"
    assert gallery.is_file(), sorted(p.relative_to(site) for p in site.rglob("index.html"))
    assert (
        f'href="{gallery.relative_to(site).as_posix()}">gallery: Largest &lt;b&gt;box&lt;/b&gt; (talk2car val)</a>'
        in page
    )
    assert 'href="../../../index.html"' in gallery.read_text()
    missing = cli(
        "leaderboard", "build", "--board", tmp_path / "board", "--out", tmp_path / "site2", "--gallery-images", root
    )
    assert missing.code == 2 and "galleries need the prepared splits: pass --data" in missing.stderr
    assert not (tmp_path / "site2" / "index.html").exists()
