"""Answer parsing: ids (JSON, pattern, first integer), categories, boxes in every declared convention."""

from __future__ import annotations

import pytest

from methods.parsing import parse_box, parse_categories, parse_id, smart_resize


@pytest.mark.parametrize(
    ("text", "n", "index", "error", "how"),
    [
        ('{"reasoning": "the white one", "id": 2}', 5, 2, None, "json"),
        ('```json\n{"reasoning": "x", "id": "3"}\n```', 5, 3, None, "json"),
        ('Step 1: objects 0 and 4 are cars.\nAnswer: {"reasoning": "left", "id": 4}', 5, 4, None, "json"),
        ('{"id": [1]}', 3, 1, None, "json"),
        ('{"answer": 7}', 5, None, "id_out_of_range", "json"),
        ('{"id": null, "reasoning": "none fits"}', 5, None, "parse_failure", "json"),
        ("Objects 0 and 3 match. The answer is 3.", 5, 3, None, "pattern"),
        ("I compared 1 with 2.\nFinal answer: 2", 5, 2, None, "pattern"),
        ("id: 9", 5, None, "id_out_of_range", "pattern"),
        ("object 4 looks right", 5, 4, None, "integer"),
        ("-1", 5, None, "id_out_of_range", "integer"),
        ("I cannot tell which one.", 5, None, "parse_failure", "none"),
        ("", 5, None, "parse_failure", "none"),
        (None, 5, None, "parse_failure", "none"),
    ],
)
def test_parse_id(text, n, index, error, how):
    parsed = parse_id(text, n)
    assert (parsed.index, parsed.error, parsed.how) == (index, error, how)


def test_parse_id_keeps_reasoning():
    assert parse_id('{"reasoning": "it is white", "id": 1}', 2).reasoning == "it is white"
    assert parse_id("Only object 1 is red.\nAnswer: 1", 2).reasoning == "Only object 1 is red."


def test_parse_id_takes_the_last_json_answer():
    text = 'Example: {"id": 0}. My answer: {"reasoning": "r", "id": 2}'
    assert parse_id(text, 3).index == 2


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('{"categories": ["car", "tree"]}', ["car", "tree"]),
        ('["Car", "car", "traffic cone"]', ["car", "traffic cone"]),
        ("car, tree", ["car", "tree"]),
        ("Categories: truck\n- man", ["truck", "man"]),
        ("the car, a tree", ["car", "tree"]),
        ("nothing useful", []),
        ("I cannot say.", []),
        ("", []),
        ("{}", []),
    ],
)
def test_parse_categories(text, expected):
    assert parse_categories(text) == expected


def test_smart_resize_matches_qwen():
    # 1600x900 stays under max_pixels: sides rounded to multiples of 28.
    assert smart_resize(900, 1600) == (896, 1596)
    # Over max_pixels the area is scaled down, sides floored to multiples of 28.
    h, w = smart_resize(900, 1600, max_pixels=28 * 28 * 256)
    assert h % 28 == 0 and w % 28 == 0 and h * w <= 28 * 28 * 256
    # Same float arithmetic as Qwen's/transformers' smart_resize: 900 / beta / 28 = 11.999... -> 11.
    assert (h, w) == (308, 588)
    # Under min_pixels it is scaled up.
    assert smart_resize(20, 20, min_pixels=56 * 56) == (56, 56)


def test_parse_box_qwen2vl_normalised_corners():
    box, error = parse_box("<|box_start|>(100,200),(300,500)<|box_end|>", "qwen2-vl", (1600, 900))
    assert error is None
    assert box == pytest.approx([160.0, 180.0, 320.0, 270.0])
    # Tokens stripped by the decoder still parse.
    assert parse_box("the car (100,200),(300,500)", "qwen2-vl", (1600, 900))[0] == pytest.approx(box)


def test_parse_box_qwen25vl_resized_pixels():
    # The model saw 1596x896 (smart_resize of 1600x900): scale back per axis.
    box, error = parse_box('[{"bbox_2d": [798, 448, 1596, 896], "label": "car"}]', "qwen2.5-vl", (1600, 900))
    assert error is None
    assert box == pytest.approx([800.0, 450.0, 800.0, 450.0])
    # Downscaled before sending to 800x450: resized input 812x448 -> original 1600x900.
    box, _ = parse_box('{"bbox_2d": [406, 224, 812, 448]}', "qwen2.5-vl", (1600, 900), sent_size=(800, 450))
    assert smart_resize(450, 800) == (448, 812)
    assert box == pytest.approx([800.0, 450.0, 800.0, 450.0])


def test_parse_box_gemini_ymin_first():
    box, error = parse_box('```json\n{"box_2d": [100, 250, 500, 750], "label": "car"}\n```', "gemini", (1600, 900))
    assert error is None
    assert box == pytest.approx([400.0, 90.0, 800.0, 360.0])


def test_parse_box_xyxy_formats():
    assert parse_box('{"bbox": [10, 20, 110, 220]}', "xyxy-pixels", (1600, 900))[0] == [10.0, 20.0, 100.0, 200.0]
    box, _ = parse_box('{"bbox": [10, 20, 110, 220]}', "xyxy-pixels", (1600, 900), sent_size=(800, 450))
    assert box == pytest.approx([20.0, 40.0, 200.0, 400.0])
    assert parse_box("[0.5, 0.5, 1.0, 1.0]", "xyxy-normalized", (1600, 900))[0] == pytest.approx([800, 450, 800, 450])


def test_parse_box_failures():
    assert parse_box("no box here", "gemini", (1600, 900)) == (None, "parse_failure")
    assert parse_box("(100,100),(100,300)", "qwen2-vl", (1600, 900)) == (None, "invalid_box")
    # Clipped to the image; a box wholly outside is degenerate.
    assert parse_box("[2000, 10, 2100, 50]", "xyxy-pixels", (1600, 900)) == (None, "invalid_box")
    assert parse_box("[-10, -10, 50, 50]", "xyxy-pixels", (1600, 900))[0] == [0.0, 0.0, 50.0, 50.0]
    with pytest.raises(ValueError, match="box_format must be one of"):
        parse_box("[1, 2, 3, 4]", "yolo", (1600, 900))
