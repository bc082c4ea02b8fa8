"""Qualitative figures: drawing (checked at the pixels), grid layout, selection modes, missing images."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from leaderboard.viz.drawing import PanelStyle, panel_region
from leaderboard.viz.figures import MARGIN_IN, render_grid
from leaderboard.viz.images import resolve_image
from leaderboard.viz.samples import join_samples
from leaderboard.viz.selection import select_samples
from llmrg_data.errors import InputError

PAPER = "paper: IoU >= 0.5"
REAL_TOKEN = "4175173f5f60d19ecfc3712e960a1103"
REAL_BOX = [529.0, 458.0, 24.0, 41.0]  # the adult pedestrian of train_0.jpg (talk2car-expr README)


def per_sample_for(data: pd.DataFrame, preds: dict[str, dict]) -> pd.DataFrame:
    """A hand-made stand-in for the scorer's per-sample table (IoU >= 0.5 counts), for drawing tests."""
    from llmrg_data.boxes import iou_xywh

    rows = []
    for sample_id, target in zip(data["sample_id"], data["target_box"]):
        pred = preds.get(sample_id, {})
        box = pred.get("box")
        iou = 0.0 if box is None else float(iou_xywh([box], [list(target)])[0])
        rows.append(
            {
                "sample_id": sample_id,
                "iou": iou,
                "hit": iou >= 0.5,
                "pred_box": box,
                "error": pred.get("error"),
                "object_id": pred.get("object_id"),
                "tags": pred.get("tags", []),
                "category_group": pred.get("category_group"),
                "reasoning": pred.get("reasoning"),
            }
        )
    return pd.DataFrame(rows)


def demo_samples(data: pd.DataFrame) -> pd.DataFrame:
    """Demo rows with a mix of hits and misses: every third row chooses the target's proposal."""
    from llmrg_data.boxes import iou_xywh

    preds = {}
    for index, row in enumerate(data.itertuples()):
        candidates = list(row.candidates)
        ious = [float(iou_xywh([list(c["box"])], [list(row.target_box)])[0]) for c in candidates]
        pick = int(np.argmax(ious)) if index % 3 == 0 else int(np.argmin(ious))
        preds[row.sample_id] = {
            "box": [float(v) for v in candidates[pick]["box"]],
            "object_id": candidates[pick]["id"],
            "tags": [("spatial", "color", "category")[index % 3]] + (["action"] if index % 4 == 0 else []),
            "reasoning": f"candidate {candidates[pick]['id']} is a {candidates[pick]['category']}",
        }
    return join_samples(data, per_sample_for(data, preds), PAPER)


@pytest.fixture(scope="session")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A synthetic Talk2Car (official layout, images, proposals) and its prepared val split."""
    from llmrg_data.demo import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car

    base = tmp_path_factory.mktemp("demo")
    root = generate_demo_talk2car(base / "talk2car", n_frames=9, seed=0)
    result = prepare_talk2car(root, base / "prepared", proposals=root / "talk2car_w_rpn_no_duplicates.json")
    return root, result.paths["val"]


@pytest.fixture
def demo_frame(demo: tuple[Path, Path]) -> pd.DataFrame:
    return demo_samples(pd.read_parquet(demo[1]))


@pytest.fixture(scope="session")
def real_root(tmp_path_factory: pytest.TempPathFactory, shared_data: Path) -> Path:
    """A Talk2Car-Slim-like root holding the one real image as images/img_train_0.jpg."""
    source = shared_data / "talk2car-expr" / "train_0.jpg"
    if not source.is_file():
        pytest.skip(f"real image not available: {source}")
    root = tmp_path_factory.mktemp("slim")
    (root / "images").mkdir()
    shutil.copy(source, root / "images" / "img_train_0.jpg")
    return root


def real_frame(pred_box: list[float] | None, **pred: object) -> pd.DataFrame:
    data = pd.DataFrame(
        [
            {
                "sample_id": REAL_TOKEN,
                "expression": "Stop next to the first adult on the left.",
                "image_path": "images/img_train_0.jpg",
                "image_width": 1600,
                "image_height": 900,
                "target_box": REAL_BOX,
                "target_category": "human.pedestrian.adult",
                "candidates": [
                    {"id": "0", "box": REAL_BOX, "score": 0.9, "category": "pedestrian", "is_target": True},
                    {"id": "1", "box": [700.0, 440.0, 90.0, 60.0], "score": 0.8, "category": "car", "is_target": False},
                ],
            }
        ]
    )
    return join_samples(data, per_sample_for(data, {REAL_TOKEN: {"box": pred_box, **pred}}), PAPER)


def load_png(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB")).astype(int)


def is_red(pixel: np.ndarray) -> bool:
    r, g, b = pixel
    return r > 170 and g < 90 and b < 90


def is_green(pixel: np.ndarray) -> bool:
    r, g, b = pixel
    return g > 150 and r < 90 and b < 140


def near(pixels: np.ndarray, x: float, y: float, test, radius: int = 2) -> bool:  # type: ignore[no-untyped-def]
    """True when a pixel within ``radius`` of (x, y) passes ``test`` (antialiased lines land between pixels)."""
    xi, yi = int(round(x)), int(round(y))
    window = pixels[max(0, yi - radius) : yi + radius + 1, max(0, xi - radius) : xi + radius + 1]
    return any(test(p) for p in window.reshape(-1, 3))


# ---------------------------------------------------------------------------------------------- drawing


def test_real_image_boxes_are_drawn_where_they_belong(real_root: Path, tmp_path: Path) -> None:
    dpi, width = 200, 4.0
    pred = [600.0, 430.0, 80.0, 70.0]
    frame = real_frame(pred, object_id="1", reasoning="the car is the first object on the left")
    result = render_grid(frame, real_root, tmp_path, cols=1, dpi=dpi, panel_width=width, formats=["png"])
    pixels = load_png(tmp_path / "figure.png")
    assert pixels.shape[1] == round((2 * MARGIN_IN + width) * dpi)
    scale = width * dpi / 1600
    origin = MARGIN_IN * dpi

    def at(x: float, y: float) -> tuple[float, float]:
        return origin + x * scale, origin + y * scale

    x, y, w, h = REAL_BOX
    for px, py in (at(x, y + h / 2), at(x + w, y + h / 2), at(x + w / 2, y), at(x + w / 2, y + h)):
        assert near(pixels, px, py, is_red), (px, py, pixels[int(py), int(px)])
    for px, py in (at(pred[0], pred[1] + 35), at(pred[0] + pred[2], pred[1] + 35), at(pred[0] + 40, pred[1])):
        assert near(pixels, px, py, is_green), (px, py)
    # Far from both boxes there is neither red nor green: the real image is there.
    for px, py in (at(200, 700), at(1400, 200), at(1000, 600)):
        assert not near(pixels, px, py, is_red) and not near(pixels, px, py, is_green)
    manifest = json.loads((tmp_path / "figure.json").read_text())
    panel = manifest["pages"][0]["panels"][0]
    assert panel["sample_id"] == REAL_TOKEN and panel["target_box"] == REAL_BOX and panel["pred_box"] == pred
    assert panel["hit"] is False and panel["error_kind"] == "wrong_object" and manifest["dpi"] == dpi
    assert result.missing.count == 0


def test_real_image_crop_keeps_the_boxes_in_place(real_root: Path, tmp_path: Path) -> None:
    dpi, width = 150, 3.0
    frame = real_frame([531.0, 460.0, 22.0, 40.0])
    assert bool(frame.loc[0, "hit"])
    style = PanelStyle(crop_margin=2.0)
    render_grid(frame, real_root, tmp_path, cols=1, dpi=dpi, panel_width=width, formats=["png"], style=style)
    pixels = load_png(tmp_path / "figure.png")
    x0, y0, x1, y1 = panel_region(frame.iloc[0].to_dict(), 2.0, 900 / 1600)
    assert (x1 - x0) / (y1 - y0) == pytest.approx(1600 / 900)
    scale = width * dpi / (x1 - x0)
    origin = MARGIN_IN * dpi
    x, y, w, h = REAL_BOX
    # The GT (wider, underneath) shows outside the prediction's thinner line; the prediction is on top.
    left = (origin + (x - x0) * scale, origin + (y + h / 2 - y0) * scale)
    assert near(pixels, left[0] - 2, left[1], is_red, radius=3)
    assert near(pixels, origin + (531 - x0) * scale, origin + (480 - y0) * scale, is_green, radius=3)


def test_candidates_and_reasoning_are_drawn_and_captioned(real_root: Path, tmp_path: Path) -> None:
    frame = real_frame([700.0, 440.0, 90.0, 60.0], object_id="1", reasoning="it is the only car")
    style = PanelStyle(candidates=True, reasoning=True, letters=True)
    render_grid(frame, real_root, tmp_path, cols=1, dpi=120, panel_width=4.0, formats=["png", "svg"], style=style)
    svg = (tmp_path / "figure.svg").read_text()
    # svg.fonttype "none": the caption text is searchable in the SVG.
    for text in ("(a)", "Stop next to the first adult on the left.", "chosen: 1", "reasoning: it is the only car"):
        assert text.replace("'", "&#39;") in svg or text in svg, text
    assert "miss: wrong object" in svg
    pixels = load_png(tmp_path / "figure.png")
    scale = 4.0 * 120 / 1600
    origin = MARGIN_IN * 120

    def yellow(p: np.ndarray) -> bool:
        return p[0] > 200 and p[1] > 170 and p[2] < 80

    # candidate 0 is the target: its yellow box lies under the red one; its id label sits above it
    assert near(pixels, origin + 540 * scale, origin + 452 * scale, yellow, radius=4)


def test_pdf_embeds_truetype_fonts_and_png_has_the_stated_dpi(demo: tuple[Path, Path], demo_frame, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from PIL import Image

    chosen = select_samples(demo_frame, "worst", n=6)
    result = render_grid(chosen, demo[0], tmp_path, rows=2, cols=3, dpi=100, panel_width=2.0)
    assert [p.name for p in result.files] == ["figure.png", "figure.pdf", "figure.json"]
    pdf = (tmp_path / "figure.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and b"/FontFile2" in pdf and b"/Type3" not in pdf
    assert b"DejaVuSans" in pdf
    with Image.open(tmp_path / "figure.png") as image:
        assert image.size[0] == round((2 * MARGIN_IN + 3 * 2.0 + 2 * 0.08) * 100)
        assert image.info.get("dpi", (0, 0))[0] == pytest.approx(100, abs=0.5)
    manifest = json.loads((tmp_path / "figure.json").read_text())
    assert [p["sample_id"] for p in manifest["pages"][0]["panels"]] == list(chosen["sample_id"])


def test_more_samples_than_a_grid_go_on_further_pages(demo: tuple[Path, Path], demo_frame, tmp_path) -> None:  # type: ignore[no-untyped-def]
    chosen = select_samples(demo_frame, "random", n=5, seed=1)
    result = render_grid(chosen, demo[0] / "images", tmp_path, rows=1, cols=2, dpi=50, formats=["png"])
    assert [p.name for p in result.files] == ["figure-1.png", "figure-2.png", "figure-3.png", "figure.json"]
    assert [len(page) for page in result.pages] == [2, 2, 1]
    assert sum(result.pages, []) == list(chosen["sample_id"])


def test_missing_images_are_counted_listed_and_skipped(demo: tuple[Path, Path], demo_frame, tmp_path) -> None:  # type: ignore[no-untyped-def]
    images = tmp_path / "images"
    shutil.copytree(demo[0] / "images", images)
    chosen = select_samples(demo_frame, "best", n=6)
    gone = list(chosen["image_path"])[1:5]
    for path in gone:
        (tmp_path / path).unlink()
    (tmp_path / gone[0]).write_bytes(b"not a jpeg")  # a broken file counts as missing too
    result = render_grid(chosen, tmp_path, tmp_path / "out", cols=3, dpi=50, formats=["png"])
    assert result.missing.count == 4
    expected = [f"{tmp_path / gone[0]} (unreadable)"] + [str(tmp_path / p) for p in gone[1:3]]
    assert result.missing.examples == expected
    assert result.missing.line().startswith(f"4 images missing under {tmp_path} (e.g. {tmp_path / gone[0]}")
    assert result.pages == [[chosen["sample_id"][0], chosen["sample_id"][5]]]
    manifest = json.loads((tmp_path / "out" / "figure.json").read_text())
    assert manifest["missing_images"]["count"] == 4
    for path in list(chosen["image_path"]):
        (tmp_path / path).unlink(missing_ok=True)
    with pytest.raises(InputError, match="none of the 6 selected samples' images is here .6 images missing"):
        render_grid(chosen, tmp_path, tmp_path / "out2", cols=3, dpi=50, formats=["png"])
    assert not (tmp_path / "out2").exists()


def test_bad_arguments_are_one_clear_error(demo: tuple[Path, Path], demo_frame, tmp_path) -> None:  # type: ignore[no-untyped-def]
    chosen = select_samples(demo_frame, "best", n=2)
    with pytest.raises(InputError, match=r"format\(s\) \['gif'\] not supported"):
        render_grid(chosen, demo[0], tmp_path, formats=["gif"])
    with pytest.raises(InputError, match="dpi 5 is outside"):
        render_grid(chosen, demo[0], tmp_path, dpi=5)
    with pytest.raises(InputError, match="images folder not found"):
        render_grid(chosen, tmp_path / "nope", tmp_path)
    with pytest.raises(InputError, match="no samples to draw"):
        render_grid(chosen.iloc[0:0], demo[0], tmp_path)
    assert not list(tmp_path.iterdir())


def test_image_paths_resolve_under_slim_root_images_folder_and_nuscenes_root(tmp_path: Path) -> None:
    (tmp_path / "slim" / "images").mkdir(parents=True)
    (tmp_path / "slim" / "images" / "img_val_0.jpg").write_bytes(b"x")
    (tmp_path / "nus" / "samples" / "CAM_FRONT").mkdir(parents=True)
    (tmp_path / "nus" / "samples" / "CAM_FRONT" / "n008.jpg").write_bytes(b"x")
    slim = tmp_path / "slim" / "images" / "img_val_0.jpg"
    assert resolve_image(tmp_path / "slim", "images/img_val_0.jpg") == slim
    assert resolve_image(tmp_path / "slim" / "images", "images/img_val_0.jpg") == slim
    nus = tmp_path / "nus" / "samples" / "CAM_FRONT" / "n008.jpg"
    assert resolve_image(tmp_path / "nus", "samples/CAM_FRONT/n008.jpg") == nus
    assert resolve_image(tmp_path / "slim", "images/img_val_1.jpg") is None
    assert resolve_image(tmp_path / "slim", "../slim/images/img_val_0.jpg") is None
    assert resolve_image(tmp_path / "slim", None) is None


# -------------------------------------------------------------------------------------------- selection


def test_select_ids_keeps_the_given_order_and_names_unknown_ids(demo_frame: pd.DataFrame) -> None:
    ids = list(demo_frame["sample_id"])
    chosen = select_samples(demo_frame, "ids", ids=[ids[3], ids[0], ids[3]])
    assert list(chosen["sample_id"]) == [ids[3], ids[0]]
    with pytest.raises(InputError, match="1 sample id\\(s\\) not found in the scored samples: nope"):
        select_samples(demo_frame, "ids", ids=[ids[0], "nope"])
    with pytest.raises(InputError, match="needs sample ids"):
        select_samples(demo_frame, "ids")


def test_select_random_is_seeded(demo_frame: pd.DataFrame) -> None:
    first = list(select_samples(demo_frame, "random", n=4, seed=3)["sample_id"])
    assert first == list(select_samples(demo_frame, "random", n=4, seed=3)["sample_id"])
    assert len(set(first)) == 4
    others = {tuple(select_samples(demo_frame, "random", n=4, seed=s)["sample_id"]) for s in range(6)}
    assert len(others) > 1
    assert len(select_samples(demo_frame, "random", n=999)) == len(demo_frame)


def test_select_worst_and_best_by_iou_with_ties_by_id(demo_frame: pd.DataFrame) -> None:
    worst = select_samples(demo_frame, "worst", n=5)
    best = select_samples(demo_frame, "best", n=3)
    assert list(worst["iou"]) == sorted(demo_frame["iou"])[:5]
    assert list(best["iou"]) == sorted(demo_frame["iou"], reverse=True)[:3]
    zero = worst[worst["iou"] == worst["iou"].iloc[0]]
    assert list(zero["sample_id"]) == sorted(zero["sample_id"])


def test_select_per_expression_type_and_category(demo_frame: pd.DataFrame) -> None:
    by_type = select_samples(demo_frame, "by-type", n=2)
    counts = by_type["group"].value_counts().to_dict()
    assert set(counts) == {"spatial", "color", "category", "action"} and max(counts.values()) == 2
    for tags, group in zip(by_type["tags"], by_type["group"]):
        assert group in tags
    only_color = select_samples(demo_frame, "by-type", n=5, groups=["color"])
    assert set(only_color["group"]) == {"color"} and len(only_color) == sum("color" in t for t in demo_frame["tags"])
    by_category = select_samples(demo_frame, "by-category", n=1)
    assert sorted(by_category["group"]) == sorted(set(demo_frame["target_category"]))
    with pytest.raises(InputError, match="no samples in group\\(s\\) plane \\(groups present: "):
        select_samples(demo_frame, "by-category", groups=["plane"])


def test_select_disagreements_between_two_methods(demo_frame: pd.DataFrame) -> None:
    other = demo_frame.copy()
    other["hit"] = ~demo_frame["hit"]
    other.loc[0, "hit"] = bool(demo_frame.loc[0, "hit"])  # one sample where both agree
    other["iou"] = np.where(other["hit"], 0.9, 0.1)
    a_right = select_samples(demo_frame, "a-right", n=50, other=other)
    b_right = select_samples(demo_frame, "b-right", n=50, other=other)
    assert a_right["hit"].all() and not a_right["hit_b"].any()
    assert not b_right["hit"].any() and b_right["hit_b"].all()
    assert len(a_right) + len(b_right) == len(demo_frame) - 1
    assert set(a_right["group"]) == {"A right, B wrong"} and set(b_right["iou_b"]) == {0.9}
    with pytest.raises(InputError, match="needs a second predictions file"):
        select_samples(demo_frame, "a-right")


def test_select_only_misses_and_unknown_mode(demo_frame: pd.DataFrame) -> None:
    misses = select_samples(demo_frame, "random", n=100, only="misses")
    assert len(misses) == int((~demo_frame["hit"]).sum()) and not misses["hit"].any()
    with pytest.raises(InputError, match="unknown selection 'median'"):
        select_samples(demo_frame, "median")


def test_compare_draws_the_second_prediction_in_blue(real_root: Path, tmp_path: Path) -> None:
    frame = real_frame(list(REAL_BOX))
    other = real_frame([700.0, 440.0, 90.0, 60.0])
    chosen = select_samples(frame, "a-right", n=1, other=other)
    style = PanelStyle(name_a="ours", name_b="baseline")
    render_grid(chosen, real_root, tmp_path, cols=1, dpi=150, panel_width=4.0, formats=["png", "svg"], style=style)
    assert "ours: IoU 1.00 hit" in (tmp_path / "figure.svg").read_text()
    pixels = load_png(tmp_path / "figure.png")
    scale = 4.0 * 150 / 1600
    origin = MARGIN_IN * 150

    def blue(p: np.ndarray) -> bool:
        return p[2] > 180 and p[0] < 100 and p[1] < 160

    assert near(pixels, origin + 700 * scale, origin + 470 * scale, blue, radius=3)
