"""``llmrg-data figures`` and ``llmrg-data gallery`` end to end, through the real scorer."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
from test_figures import demo  # noqa: F401


def write_predictions(data: Path, path: Path, pick: str = "mixed") -> Path:
    """A JSON Lines predictions file choosing candidates: ``mixed`` (some right, one parse failure) or ``best``."""
    from llmrg_data.boxes import iou_xywh

    frame = pd.read_parquet(data)
    lines = []
    for index, row in enumerate(frame.itertuples()):
        candidates = list(row.candidates)
        ious = [float(iou_xywh([list(c["box"])], [list(row.target_box)])[0]) for c in candidates]
        best = max(range(len(ious)), key=ious.__getitem__)
        choice = best if pick == "best" or index % 2 == 0 else min(range(len(ious)), key=ious.__getitem__)
        record = {
            "sample_id": row.sample_id,
            "box": [float(v) for v in candidates[choice]["box"]],
            "object_id": candidates[choice]["id"],
            "reasoning": f"the {candidates[choice]['category']} fits",
        }
        if pick == "mixed" and index == 3:
            record = {"sample_id": row.sample_id, "box": None, "error": "parse_failure", "raw_output": "no idea"}
        lines.append(json.dumps(record))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def runs(demo, tmp_path: Path) -> tuple[Path, Path, Path, Path]:  # noqa: F811
    root, data = demo
    a = write_predictions(data, tmp_path / "mixed.jsonl")
    b = write_predictions(data, tmp_path / "oracle.jsonl", pick="best")
    return root, data, a, b


def test_figures_worst_with_candidates_and_reasoning(cli, runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root, data, a, _ = runs
    out = tmp_path / "figs"
    result = cli(
        "figures", a, "--data", data, "--images", root, "--out", out, "--select", "worst", "--n", "4",
        "--cols", "2", "--dpi", "60", "--candidates", "--reasoning", "--letters",
    )  # fmt: skip
    assert result.code == 0, result
    assert "4 panels on 1 page(s), 60 dpi:" in result.stdout
    assert {p.name for p in out.iterdir()} == {"figure.png", "figure.pdf", "figure.json"}
    manifest = json.loads((out / "figure.json").read_text())
    panels = manifest["pages"][0]["panels"]
    assert [p["panel"] for p in panels] == ["a", "b", "c", "d"]
    assert all(not p["hit"] for p in panels) and [p["iou"] for p in panels] == sorted(p["iou"] for p in panels)
    assert manifest["selection"] == {"mode": "worst", "n": 4, "seed": 0, "only": "all", "ids": [], "groups": []}
    assert manifest["rule"] == "paper: IoU >= t" and len(manifest["predictions"]["sha256"]) == 64


def test_figures_disagreements_from_two_files(cli, runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root, data, a, b = runs
    out = tmp_path / "figs"
    result = cli(
        "figures", b, "--compare", a, "--data", data, "--images", root / "images", "--out", out,
        "--select", "a-right", "--n", "50", "--dpi", "40", "--format", "png",
    )  # fmt: skip
    assert result.code == 0, result
    panels = json.loads((out / "figure.json").read_text())["pages"][0]["panels"]
    assert panels and all(p["hit"] and not p["hit_b"] for p in panels)
    assert {p["group"] for p in panels} == {"A right, B wrong"}
    other = cli(
        "figures", b, "--compare", a, "--data", data, "--images", root, "--out", tmp_path / "none",
        "--select", "b-right", "--format", "png",
    )  # fmt: skip
    assert other.code == 2 and "--select b-right (--only all) chose no sample" in other.stderr


def test_figures_by_type_and_ids(cli, runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root, data, a, _ = runs
    result = cli(
        "figures", a, "--data", data, "--images", root, "--out", tmp_path / "t", "--select", "by-type",
        "--n", "1", "--dpi", "40", "--format", "png",
    )  # fmt: skip
    assert result.code == 0, result
    panels = json.loads((tmp_path / "t" / "figure.json").read_text())["pages"][0]["panels"]
    groups = [p["group"] for p in panels]
    assert len(groups) == len(set(groups)) and {"spatial", "color"} <= set(groups)
    ids = [p["sample_id"] for p in panels][:2]
    result = cli(
        "figures", a, "--data", data, "--images", root, "--out", tmp_path / "i", "--select", "ids",
        "--ids", ",".join(reversed(ids)), "--dpi", "40", "--format", "png",
    )  # fmt: skip
    assert result.code == 0, result
    panels = json.loads((tmp_path / "i" / "figure.json").read_text())["pages"][0]["panels"]
    assert [p["sample_id"] for p in panels] == list(reversed(ids))


def test_figures_bad_input_is_one_line_exit_2(cli, runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root, data, a, _ = runs
    base = ("figures", a, "--data", data, "--images", root, "--out", tmp_path / "x")
    cases = [
        (("--select", "ids", "--ids", "nope"), "1 sample id(s) not found in the scored samples: nope"),
        (("--select", "a-right"), "--select a-right needs --compare B"),
        (("--select", "median"), "--select 'median' must be one of ids, random"),
        (("--format", "gif"), "figure format(s) ['gif'] not supported"),
    ]
    for extra, message in cases:
        result = cli(*base, *extra)
        assert result.code == 2, result
        assert message in result.stderr and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    result = cli("figures", a, "--data", data, "--images", tmp_path / "nowhere", "--out", tmp_path / "x")
    assert result.code == 2 and "images folder not found" in result.stderr
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"sample_id": "x", "box": [1, 2, 3]}\n')
    result = cli("figures", bad, "--data", data, "--images", root, "--out", tmp_path / "x")
    assert result.code == 2 and str(bad) in result.stderr
    assert not (tmp_path / "x").exists()


def test_figures_missing_images_warn_and_skip(cli, runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root, data, a, _ = runs
    images = tmp_path / "slim" / "images"
    shutil.copytree(root / "images", images)
    for path in sorted(images.glob("img_val_*.jpg"))[:6]:
        path.unlink()
    result = cli(
        "figures", a, "--data", data, "--images", images, "--out", tmp_path / "f", "--select", "random",
        "--n", "12", "--dpi", "40", "--format", "png",
    )  # fmt: skip
    assert result.code == 0, result
    assert re.search(r"warning: 6 images missing under .*slim/images \(e\.g\. .*img_val_", result.stderr)
    assert "6 panels on 1 page(s)" in result.stdout


def test_gallery_command_on_the_demo(cli, runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    root, data, a, _ = runs
    result = cli("gallery", a, "--data", data, "--images", root, "--out", tmp_path / "g", "--name", "mixed run")
    assert result.code == 0, result
    assert "misses by kind: parse failure (no usable answer): 1, wrong object chosen:" in result.stdout
    page = (tmp_path / "g" / "index.html").read_text()
    assert "Error gallery: mixed run" in page and "predictions <code>mixed.jsonl</code> (sha256 " in page
    assert "error: <b>parse_failure</b>" in page and "no idea" in page


def test_gallery_on_real_talk2car_val_counts_with_the_official_rule(  # type: ignore[no-untyped-def]
    cli, prepared_talk2car: Path, c4av_predictions: Path, tmp_path: Path
) -> None:
    empty = tmp_path / "no-images"
    empty.mkdir()
    data = prepared_talk2car / "talk2car" / "val.parquet"
    result = cli(
        "gallery", c4av_predictions, "--data", data, "--images", empty, "--out", tmp_path / "g", "--rule", "official",
        "--max-per-group", "2",
    )  # fmt: skip
    assert result.code == 0, result
    page = (tmp_path / "g" / "index.html").read_text()
    # C4AV scores 43.51 % on val with IoU > 0.5 (506 of 1,163): the gallery counts the scorer's hits.
    assert "1163 samples, 506 hits (43.5 %), 657 misses" in page
    assert "rule <b>official: IoU &gt; 0.5</b>" in page
    assert re.search(r"warning: \d+ images missing under .*no-images \(e\.g\. .*images/img_val_\d+\.jpg", result.stderr)
    assert "<figure" not in page
    kinds = re.findall(r'<a href="#kind-[a-z-]+">[^<]+</a></td><td>(\d+)</td>', page)
    assert sum(int(k) for k in kinds) == 657


def test_board_galleries_for_a_leaderboard_site(runs, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import leaderboard
    from leaderboard.viz.gallery import build_board_galleries

    root, data, a, b = runs
    board = tmp_path / "board"
    leaderboard.add(board, a, [data], name="Mixed")
    leaderboard.add(board, b, [data], name="Oracle")
    leaderboard.add_reported(board, "MAC", [leaderboard.ReportedResult("talk2car", "val", 50.0, "paper: IoU >= 0.5")])
    site = tmp_path / "site"
    pages = build_board_galleries(board, [data], root, site, max_per_group=3)
    assert sorted(pages) == [("mixed", "talk2car", "val"), ("oracle", "talk2car", "val")]
    assert pages[("mixed", "talk2car", "val")] == site / "galleries" / "mixed" / "talk2car.val" / "index.html"
    page = pages[("mixed", "talk2car", "val")].read_text()
    assert '<a href="../../../index.html">&larr; back</a>' in page and "Error gallery: Mixed" in page
    assert "hits (" in pages[("oracle", "talk2car", "val")].read_text()
