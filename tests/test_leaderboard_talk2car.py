"""The real Talk2Car board: shipped reported rows, plus the C4AV baseline re-scored from ../shared/data."""

from __future__ import annotations

import json
from pathlib import Path

from leaderboard import build, build_talk2car, load_board
from leaderboard.talk2car import BOARD_DIR

LEADERBOARD_TEST = {
    "STACK-NMN": 33.71,
    "OSM": 35.31,
    "SCRC": 38.7,
    "C4AV baseline": 44.1,
    "MAC": 50.51,
    "MSRR": 60.04,
    "VL-Bert (Base)": 63.1,
    "AttnGrounder": 63.3,
    "ASSMR": 66.0,
    "CMSVG": 68.6,
    "ViLBERT (Base)": 68.9,
    "CMRT": 69.1,
    "Stacked VLBert": 71.0,
}
PAPER = {
    "Naive-VLM": (37.13, 39.23),
    "Image Crops + VLM": (47.32, 48.11),
    "Image with bounding box + Captions + VLM": (63.12, 63.78),
    "LLM-Wrapper (zero-shot)": (55.37, 58.44),
    "LLM-RG": (64.72, 67.91),
    "LLM-RG + LiDAR": (70.23, None),
    "LLM-RG + GT boxes from nuScenes": (77.93, None),
}


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_shipped_board_holds_the_published_numbers_with_their_rules(tmp_path: Path) -> None:
    board = load_board(BOARD_DIR)
    assert board.config.rule == "official"
    assert all(entry.is_reported for entry in board.entries)
    by_name = {}
    for entry in board.entries:
        by_name.setdefault(entry.name, []).append(entry)
    for name, value in LEADERBOARD_TEST.items():
        (entry,) = by_name[name]
        (result,) = entry.reported
        assert (result.dataset, result.split, result.value, result.rule) == (
            "talk2car",
            "test",
            value,
            "official: IoU > 0.5",
        )
    for name, (val, test) in PAPER.items():
        (entry,) = by_name[name]
        values = {r.split: r.value for r in entry.reported}
        assert values == ({"val": val, "test": test} if test is not None else {"val": val})
        assert {r.rule for r in entry.reported} == {"paper: IoU >= 0.5"}
    # Built without the shared data it shows the reported rows alone.
    result = build(BOARD_DIR, tmp_path / "site")
    assert result.entries == 0 and result.reported == 20


def test_real_board_rescores_c4av(shared_data: Path, tmp_path: Path) -> None:
    shipped = _files(BOARD_DIR)
    result = build_talk2car(tmp_path / "site", shared_data=shared_data, n_boot=200)
    assert _files(BOARD_DIR) == shipped  # nothing is written into the repository's board
    assert result.entries == 1 and result.reported == 20 and result.stale == []
    board = load_board(tmp_path / "site" / "board")
    c4av = board.entry("c4av-baseline")
    assert c4av is not None and not c4av.is_reported
    test = c4av.results[("talk2car", "test")]
    val = c4av.results[("talk2car", "val")]
    assert (test["n"], val["n"]) == (2447, 1163)
    assert round(100 * test["acc@0.5"], 2) == 44.05
    assert round(100 * val["acc@0.5"], 2) == 43.51
    assert test["rule"].startswith("official")

    summary = json.loads(result.files["leaderboard.json"].read_text())
    rows = {(s["split"], r["id"]): r for s in summary["splits"] for r in s["rows"]}
    assert rows[("test", "c4av-baseline")]["kind"] == "rescored" and rows[("test", "c4av-baseline")]["rank"] == 1
    assert rows[("test", "c4av-baseline")]["ci95"] is not None
    assert rows[("test", "c4av-baseline-reported")]["ci95"] is None
    assert rows[("test", "c4av-baseline-reported")]["acc@0.5"] == 44.1

    latex = result.files["tables.tex"].read_text()
    assert r"C4AV baseline & 43.51 & 44.05 & IoU $>$ 0.5 \\" in latex
    assert r"C4AV baseline$^\dagger$ & -- & 44.1 & IoU $>$ 0.5 \\" in latex
    assert r"LLM-RG$^\dagger$ & 64.72 & 67.91 & IoU $\geq$ 0.5 \\" in latex
    page = result.index.read_text()
    assert "44.05" in page and "Stacked VLBert" in page and "IoU &gt;= 0.5" in page
    markdown = result.files["leaderboard.md"].read_text()
    assert "| 1 | C4AV baseline | 44.05 | [" in markdown
