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

    latex = result.files["tables.tex"].read_text().replace("\\hspace{0pt}", "").replace("\\allowbreak{}", "")
    assert r"C4AV baseline & 43.51 & 44.05 & IoU $>$ 0.5 \\" in latex
    assert r"C4AV baseline$^\dagger$ & -- & 44.10 & IoU $>$ 0.5 \\" in latex
    # Bold: the best reported value among the rows under the same rule (67.91 with IoU >= 0.5, 71.00 with IoU > 0.5).
    assert r"LLM-RG$^\dagger$ & 64.72 & \textbf{67.91} & IoU $\geq$ 0.5 \\" in latex
    page = result.index.read_text()
    assert "44.05" in page and "Stacked VLBert" in page and "IoU &gt;= 0.5" in page
    markdown = result.files["leaderboard.md"].read_text()
    assert "| 1 | C4AV baseline | 44.05 | [" in markdown


def _table_rows(latex: str, label: str) -> list[str]:
    """The method names of the table with ``label``, in order (dagger and escapes kept)."""
    block = latex[latex.index(label) :]  # (the caption and label come above their table)
    block = block[block.index("\\begin{tabular") : block.index("\\end{tabular")]
    return [line.split(" & ")[0] for line in block.splitlines() if line.endswith("\\\\") and " & " in line][1:]


def test_paper_table_sorts_each_group_and_names_the_dataset(shared_data: Path, tmp_path: Path) -> None:
    result = build_talk2car(tmp_path / "site", shared_data=shared_data, n_boot=50)
    latex = result.files["tables.tex"].read_text().replace("\\hspace{0pt}", "").replace("\\allowbreak{}", "")
    names = [n.replace("$^\\dagger$", "") for n in _table_rows(latex, "tab:talk2car-results")]
    # Reported block: val+test rows by test, then test-only rows by test, then val-only rows by val,
    # so the best val-only row (77.93, bold) leads its group instead of ending the table.
    both = [n for n, (_, test) in PAPER.items() if test is not None]
    assert names[1 : 1 + len(both)] == sorted(both, key=lambda n: -PAPER[n][1])
    test_only = sorted(LEADERBOARD_TEST, key=lambda n: -LEADERBOARD_TEST[n])
    assert names[1 + len(both) : 1 + len(both) + len(test_only)] == test_only
    assert names[-2:] == ["LLM-RG + GT boxes from nuScenes", "LLM-RG + LiDAR"]
    assert "\\textbf{77.93} & --" in latex
    # The dataset as its authors write it; the caption explains only the marks the table has.
    assert "Acc@0.5 (\\%) on Talk2Car." in latex and "on talk2car" not in latex
    caption = latex[latex.index("\\caption{Acc@0.5 (\\%) on Talk2Car.") :].split("\n", 1)[0]
    assert "\\underline" not in caption  # one re-scored row: nothing is underlined
    assert "$^\\dagger$Reported" in caption and "Bold marks the best reported value" in caption
    assert "## Talk2Car" in result.files["leaderboard.md"].read_text()
    page = result.index.read_text()
    assert "<h2>Talk2Car</h2>" in page
    # One precision per column: the published 71.0 beside 67.91 is 71.00, on the page as in the tables.
    assert ">71.00<" in page and ">71.0<" not in page and "\\textbf{71.00}" in latex


def test_real_board_keeps_no_licensed_copy_and_rescores_later(shared_data: Path, tmp_path: Path, cli) -> None:
    out = tmp_path / "site"
    assert cli("leaderboard", "talk2car", "--out", out, "--shared-data", shared_data, "--n-boot", "50").code == 0
    # No copy of the licensed predictions in the board: their sha256 and where they came from.
    assert not [p for p in out.rglob("*") if p.name.startswith("predictions") or p.suffix == ".jsonl"]
    entry = json.loads((out / "board" / "entries" / "c4av-baseline" / "entry.json").read_text())
    info = entry["predictions"]
    assert "file" not in info and len(info["sha256"]) == 64 and info["original_name"] == "c4av_baseline.json"
    assert (
        Path(info["source"]["absolute"]) == (shared_data / "talk2car" / "predictions" / "c4av_baseline.json").resolve()
    )
    # Data paths are relative to the board, so rescore finds the data later, with no --data.
    stored = json.loads((out / "board" / "entries" / "c4av-baseline" / "results" / "talk2car.val.json").read_text())
    assert stored["provenance"]["data_file"] == "../prepared/talk2car/val.parquet"
    later = cli("leaderboard", "rescore", "--board", out / "board")
    assert later.code == 0, later
    assert "re-scored 2 result(s)" in later.stdout and "0 changed" in later.stdout
    # Moved together (board, prepared data), the board still finds its data by the relative path.
    moved = tmp_path / "moved"
    out.rename(moved)
    assert cli("leaderboard", "rescore", "--board", moved / "board").code == 0
    # With --copy-predictions the file is copied (sha256 unchanged).
    copied = tmp_path / "copied"
    assert cli("leaderboard", "talk2car", "--out", copied, "--shared-data", shared_data, "--n-boot", "50",
               "--copy-predictions").code == 0  # fmt: skip
    copy = copied / "board" / "entries" / "c4av-baseline" / "predictions.json"
    assert copy.read_bytes() == (shared_data / "talk2car" / "predictions" / "c4av_baseline.json").read_bytes()


def test_unignored_output_inside_a_clone_is_named(tmp_path: Path) -> None:
    import shutil
    import subprocess

    import pytest

    from leaderboard.talk2car import unignored_in_clone

    if shutil.which("git") is None:
        pytest.skip("git not found")
    clone = tmp_path / "clone"
    subprocess.run(["git", "init", "-q", str(clone)], check=True)
    (clone / "site").mkdir()
    (clone / "elsewhere").mkdir()
    assert unignored_in_clone(clone / "site") == clone.resolve()
    (clone / ".gitignore").write_text("/site/\n")
    assert unignored_in_clone(clone / "site") is None
    assert unignored_in_clone(clone / "elsewhere") == clone.resolve()
    outside = tmp_path / "outside"
    outside.mkdir()
    assert unignored_in_clone(outside) is None
