"""The error gallery: error kinds, counts, groups, thumbnails (checked at the pixels), missing images."""

from __future__ import annotations

import base64
import io
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_figures import PAPER, demo, demo_frame, demo_samples, is_green, is_red, near, real_frame, real_root  # noqa: F401

from leaderboard.viz.gallery import render_gallery
from leaderboard.viz.kinds import classify_row, parse_rule
from leaderboard.viz.samples import SampleSet, join_samples
from llmrg_data.errors import InputError

TARGET = [100.0, 100.0, 50.0, 100.0]
CANDIDATES = [
    {"id": "t", "box": [102.0, 101.0, 49.0, 98.0], "is_target": True},
    {"id": "x", "box": [400.0, 100.0, 50.0, 100.0], "is_target": False},
]


def _kind(rule: str = PAPER, **row: object) -> str | None:
    compare, threshold = parse_rule(rule)
    base = {"target_box": TARGET, "hit": False, "iou": 0.0, "candidates": CANDIDATES}
    return classify_row({**base, **row}, compare, threshold)


def test_error_kinds_follow_the_documented_order() -> None:
    assert _kind(hit=True, iou=0.9) is None
    assert _kind(target_box=None) is None
    # an error wins, whatever box a fallback gave
    assert _kind(error="parse_failure", pred_box=CANDIDATES[0]["box"], object_id="t") == "parse_failure"
    assert _kind(pred_box=None, error="backend_error") == "parse_failure"
    # chose another candidate while the target's proposal was there
    assert _kind(pred_box=CANDIDATES[1]["box"], object_id="x") == "wrong_object"
    # the same, recognised by the box when no object_id is given
    assert _kind(pred_box=list(CANDIDATES[1]["box"])) == "wrong_object"
    # no candidate reaches the threshold: choosing among them could not score
    poor = [{"id": "a", "box": [100.0, 100.0, 50.0, 40.0]}, {"id": "b", "box": [400.0, 100.0, 50.0, 100.0]}]
    assert _kind(candidates=poor, pred_box=poor[0]["box"], object_id="a", iou=0.4) == "no_candidate_matched"
    assert _kind(candidates=poor, pred_box=poor[1]["box"], object_id="b") == "no_candidate_matched"
    # a free-form box (not a candidate) is judged by its own IoU, not by the candidates
    assert _kind(candidates=poor, pred_box=[90.0, 90.0, 80.0, 130.0], iou=0.4) == "loose_box"
    # the chosen candidate is the target but the method's box around it is loose
    assert _kind(pred_box=[100.0, 100.0, 50.0, 40.0], object_id="t", iou=0.4) == "loose_box"
    assert _kind(pred_box=[100.0, 100.0, 50.0, 30.0], object_id="t", iou=0.1) == "loose_box"
    # a free-form box overlapping the target at IoU >= 0.25 is the right object, loosely boxed
    assert _kind(pred_box=[110.0, 140.0, 50.0, 100.0], iou=0.3) == "loose_box"
    assert _kind(pred_box=[110.0, 170.0, 50.0, 100.0], iou=0.2) == "wrong_object"
    assert _kind(candidates=None, pred_box=[600.0, 100.0, 10.0, 10.0]) == "wrong_object"


def test_candidates_are_judged_by_the_scorers_rule() -> None:
    exact = [{"id": "a", "box": [100.0, 100.0, 50.0, 50.0]}]  # IoU 0.5 exactly with TARGET
    row = {"candidates": exact, "pred_box": exact[0]["box"], "object_id": "a", "iou": 0.5}
    assert _kind("official: IoU > 0.5", **row) == "no_candidate_matched"
    assert _kind("paper: IoU >= 0.5", **row) == "loose_box"  # a hit under the paper rule: miss only by hitting 0.5
    assert _kind("official: IoU > t", **row) == "no_candidate_matched"  # the scorer's wording: t is 0.5
    assert _kind("paper: IoU >= t", **row) == "loose_box"
    with pytest.raises(InputError, match="cannot read the hit rule 'IoU is fine'"):
        parse_rule("IoU is fine")


@pytest.fixture
def gallery_set(demo_frame: pd.DataFrame) -> SampleSet:  # noqa: F811
    """Demo samples with one error row and a hostile expression, as a SampleSet."""
    frame = demo_frame.copy()
    miss = frame.index[~frame["hit"]]
    frame.loc[miss[0], "error"] = "parse_failure"
    frame.loc[miss[0], "raw_output"] = "I think <b>the car</b>"
    frame.loc[miss[1], "expression"] = "<script>alert(1)</script> & follow"
    frame["error_kind"] = [None] * len(frame)
    from leaderboard.viz.kinds import classify_errors

    frame["error_kind"] = classify_errors(frame, PAPER)
    return SampleSet(frame=frame, rule=PAPER, name="demo <method>")


def test_gallery_counts_groups_and_escapes(gallery_set: SampleSet, demo, tmp_path: Path) -> None:  # noqa: F811
    result = render_gallery(gallery_set, demo[0], tmp_path / "g")
    frame = gallery_set.frame
    counts = frame["error_kind"].value_counts().to_dict()
    assert result.counts == {k: counts.get(k, 0) for k in result.counts}
    assert sum(result.counts.values()) == int((~frame["hit"]).sum())
    page = result.index.read_text()
    assert result.index == tmp_path / "g" / "index.html"
    for kind, label in (("parse_failure", "Parse failure (no usable answer)"), ("wrong_object", "Wrong object chosen")):
        n = result.counts[kind]
        assert re.search(rf'<a href="#kind-[a-z-]+">{re.escape(label)}</a></td><td>{n}</td>', page)
        assert f"<h2>{label} — {n}</h2>" in page
    assert "parse failures by error: parse_failure: 1" in page
    for tag in ("spatial", "color", "category", "action"):
        tagged = frame[[tag in t for t in frame["tags"]]]
        misses = int((~tagged["hit"]).sum())
        cell = f'<a href="#type-{tag}">{tag}</a>' if misses else tag
        assert f"<tr><td>{cell}</td><td>{len(tagged)}</td>" in page
        assert (f"<h2>Expression type: {tag} — {misses}</h2>" in page) == bool(misses)
    assert "<script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt; &amp; follow" in page
    assert "Error gallery: demo &lt;method&gt;" in page and "I think &lt;b&gt;the car&lt;/b&gt;" in page
    # every card's pictures exist and are linked relative to the page
    links = re.findall(r'src="(thumbs/[^"]+)"', page) + re.findall(r'href="(frames/[^"]+)"', page)
    assert links and all((tmp_path / "g" / link).is_file() for link in links)
    assert "http" not in page.replace("http-equiv", "")  # nothing fetched from the network
    assert result.missing.count == 0 and "missing" not in page


def test_gallery_thumbnail_has_red_truth_and_green_prediction(real_root: Path, tmp_path: Path) -> None:  # noqa: F811
    frame = real_frame([560.0, 452.0, 40.0, 50.0])
    samples = SampleSet(frame=frame, rule=PAPER, name="real")
    result = render_gallery(samples, real_root, tmp_path, thumb_width=400)
    assert result.counts["wrong_object"] + result.counts["loose_box"] == 1
    thumb = tmp_path / "thumbs" / f"{frame.loc[0, 'sample_id']}.jpg"
    from PIL import Image

    from leaderboard.viz.drawing import panel_region

    x0, y0, x1, _ = panel_region(frame.iloc[0].to_dict(), 1.0, 900 / 1600)
    with Image.open(thumb) as image:
        pixels = np.asarray(image.convert("RGB")).astype(int)
        scale = image.width / (int(np.ceil(x1)) - int(x0))
    x, y, h = 529.0, 458.0, 41.0
    assert near(pixels, (x - int(x0)) * scale, (y + h / 2 - int(y0)) * scale, is_red, radius=3)
    assert near(pixels, (560.0 + 40.0 - int(x0)) * scale, (470.0 - int(y0)) * scale, is_green, radius=3)
    whole = tmp_path / "frames" / thumb.name
    with Image.open(whole) as image:
        assert image.size == (960, 540)


def test_gallery_embed_is_one_self_contained_file(gallery_set: SampleSet, demo, tmp_path: Path) -> None:  # noqa: F811
    result = render_gallery(gallery_set, demo[0], tmp_path / "g", embed=True, max_per_group=2)
    assert sorted(p.name for p in (tmp_path / "g").iterdir()) == ["index.html"]
    page = result.index.read_text()
    uris = re.findall(r'src="data:image/jpeg;base64,([^"]+)"', page)
    assert uris
    from PIL import Image

    with Image.open(io.BytesIO(base64.b64decode(uris[0]))) as image:
        assert image.width == 320
    wrong = result.counts["wrong_object"]
    assert f"showing 2 of {wrong}" in page


def test_gallery_reports_missing_images_and_skips_their_cards(gallery_set: SampleSet, demo, tmp_path: Path) -> None:  # noqa: F811
    root = tmp_path / "slim"
    shutil.copytree(demo[0] / "images", root / "images")
    frame = gallery_set.frame
    misses = frame[~frame["hit"]]
    gone = list(misses["image_path"])[:4]
    for path in gone:
        (root / path).unlink()
    result = render_gallery(gallery_set, root / "images", tmp_path / "g")
    assert result.missing.count == 4
    page = result.index.read_text()
    assert f"4 images missing under {root / 'images'}" in page
    assert "without image" in page
    shown = set(re.findall(r"<code>([0-9a-f]{32})</code>", page))
    assert shown == set(misses["sample_id"]) - set(misses["sample_id"][:4])
    # nothing found at all: the page is still written, with its counts
    empty = tmp_path / "empty"
    empty.mkdir()
    result = render_gallery(gallery_set, empty, tmp_path / "g2")
    assert result.missing.count == len(misses) and "<figure" not in result.index.read_text()
    assert f"<td>{result.counts['wrong_object']}</td>" in result.index.read_text()


def test_gallery_bad_arguments(gallery_set: SampleSet, demo, tmp_path: Path) -> None:  # noqa: F811
    with pytest.raises(InputError, match="max_per_group must be at least 1"):
        render_gallery(gallery_set, demo[0], tmp_path / "g", max_per_group=0)
    with pytest.raises(InputError, match="images folder not found"):
        render_gallery(gallery_set, tmp_path / "none", tmp_path / "g")
    assert not (tmp_path / "g").exists()


def test_join_samples_rejects_scored_ids_not_in_the_data(demo) -> None:  # noqa: F811
    data = pd.read_parquet(demo[1])
    frame = demo_samples(data)
    extra = pd.DataFrame([{"sample_id": "zz", "iou": 0.0, "hit": False, "pred_box": None}])
    per_sample = pd.concat([frame[["sample_id", "iou", "hit", "pred_box"]], extra])
    with pytest.raises(InputError, match="1 scored samples are not in the data .e.g. zz"):
        join_samples(data, per_sample, PAPER)
