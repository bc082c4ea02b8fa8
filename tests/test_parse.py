"""Answer parsing: the documented order (JSON closing the reply, then an explicit answer line,
nothing else), echo detection from the rendered prompt, categories, boxes in every convention."""

from __future__ import annotations

import pytest

from methods.parsing import is_echo, parse_box, parse_categories, parse_id, prompt_parts, smart_resize
from methods.prompting import PromptStore


@pytest.mark.parametrize(
    ("text", "n", "index", "error", "how"),
    [
        # 1. a JSON object that closes the reply
        ('{"reasoning": "the white one", "id": 2}', 5, 2, None, "json"),
        ('```json\n{"reasoning": "x", "id": "3"}\n```', 5, 3, None, "json"),
        ('Step 1: objects 0 and 4 are cars.\nAnswer: {"reasoning": "left", "id": 4}', 5, 4, None, "json"),
        ('Object 1 is red.\n{\n  "id": 1\n}\n', 5, 1, None, "json"),  # pretty-printed over several lines
        ('{"id": [1]}', 3, 1, None, "json"),
        ('{"answer": 7}', 5, None, "id_out_of_range", "json"),
        ('{"id": null, "reasoning": "none fits"}', 5, None, "parse_failure", "json"),
        ('{"id": 1}.', 5, 1, None, "json"),
        # 2. an explicit answer on the last non-empty line
        ("Objects 0 and 2 are cars, 2 is on the left, so the referred object is 2.", 5, 2, None, "answer_line"),
        ("Objects 0 and 3 match. The answer is 3.", 5, 3, None, "answer_line"),
        ("I compared 1 with 2.\nFinal answer: 2", 5, 2, None, "answer_line"),
        ('the box: "id": 4', 5, 4, None, "answer_line"),
        ("id: 9", 5, None, "id_out_of_range", "answer_line"),
        ("answer: 1600", 5, None, "id_out_of_range", "answer_line"),
        ("Box 3", 5, 3, None, "answer_line"),
        ("I think so.\n2", 5, 2, None, "answer_line"),
        ("-1", 5, None, "id_out_of_range", "answer_line"),
        ("answer: 0 or answer: 1", 5, 1, None, "answer_line"),  # the last phrase on the line
        # 3. nothing else: no first-integer rule
        ("object 4 looks right", 5, None, "parse_failure", "none"),
        ("The image is 1600 pixels wide and object 0 is a car.", 5, None, "parse_failure", "none"),
        ("Object 2, or else object 3.", 5, None, "parse_failure", "none"),
        ("Answer: 2\nbut maybe not", 5, None, "parse_failure", "none"),  # the answer line must be the last
        ('{"reasoning": "only text"}', 5, None, "parse_failure", "none"),
        ("I cannot tell which one.", 5, None, "parse_failure", "none"),
        ("", 5, None, "parse_failure", "none"),
        (None, 5, None, "parse_failure", "none"),
    ],
)
def test_parse_id_order(text, n, index, error, how):
    parsed = parse_id(text, n)
    assert (parsed.index, parsed.error, parsed.how) == (index, error, how)


def test_objects_0_and_2_so_2_is_2_not_0():
    parsed = parse_id("Objects 0 and 2 are cars. Object 2 is white. So the referred object is 2.", 3)
    assert (parsed.index, parsed.how) == (2, "answer_line")


def test_parse_id_keeps_reasoning():
    assert parse_id('{"reasoning": "it is white", "id": 1}', 2).reasoning == "it is white"
    assert parse_id("Only object 1 is red.\nAnswer: 1", 2).reasoning == "Only object 1 is red."
    assert parse_id('Only object 1 is red.\n{"id": 1}', 2).reasoning == "Only object 1 is red."


def test_parse_id_takes_the_closing_json_answer():
    text = 'Example: {"id": 0}. My answer: {"reasoning": "r", "id": 2}'
    assert parse_id(text, 3).index == 2


@pytest.fixture(scope="module")
def prompts():
    store = PromptStore()
    objects = "[0, 'bus', 'a red bus', [400, 500]]\n[1, 'pedestrian', 'a woman walking', [900, 520]]"
    expression = "Turn left at the bus stop next to the woman."
    return {
        "select": store.get("llm_rg_select").render(width=1600, height=900, objects=objects, expression=expression),
        "extract": store.get("llm_rg_extract").render(expression=expression),
        "wrapper": store.get("llm_wrapper").render(
            width=1600, height=900, objects="Box 0: bus, [300, 400, 500, 600]", expression=expression
        ),
    }


def test_the_example_block_is_found_from_the_prompt_itself(prompts):
    parts = prompt_parts(prompts["select"])
    # the examples end at the prompt's last line that is itself an answer (the second example's JSON)
    assert parts.examples[-1].startswith('Answer: {"reasoning": "Object 2 is the man next to the traffic cone."')
    assert parts.own.startswith("Now the real command.") and "Turn left at the bus stop" in parts.own
    assert '{"categories": ["car", "tree"]}' in prompt_parts(prompts["extract"]).example_answers
    assert prompt_parts(prompts["wrapper"]).examples == []  # zero-shot: no example block


def test_an_echoed_prompt_is_echo_not_an_answer(prompts):
    select = prompts["select"]
    # a base model continuing the prompt from its first line (what Gemma 270M does)
    assert parse_id(select[:600] + ' ... Answer: {"id": 0}', 2, select).error == "echo"
    # the second example copied, ending in its answer
    example = select[select.index("Example 2") : select.index("Now the real command")]
    assert parse_id(example, 2, select).error == "echo"
    # an example's answer with its own text (its reasoning), alone
    assert parse_id('{"reasoning": "Object 0 is the white car on the left.", "id": 0}', 2, select).error == "echo"
    line = next(line for line in select.splitlines() if line.startswith("Reasoning: The command asks"))
    assert parse_id(line.removeprefix("Reasoning: "), 2, select).error == "echo"
    # zero-shot: the task statement repeated, then the prompt's own numbers (no longer read as an id)
    wrapper = prompts["wrapper"]
    assert parse_id(wrapper + " mendatang\n" + wrapper[:300], 1, wrapper).error == "echo"


def test_an_own_answer_is_not_echo(prompts):
    select = prompts["select"]
    reply = (
        "The command names a bus stop and a woman. Object 0 is a bus and object 1 is a woman walking next to it.\n"
        "[0, 'bus', 'a red bus', [400, 500]]\n"  # restating the row's own objects is fine
        '{"reasoning": "Object 0 is the bus at the stop.", "id": 0}'
    )
    parsed = parse_id(reply, 2, select)
    assert (parsed.index, parsed.error, parsed.how) == (0, None, "json")
    assert parse_id("So the referred object is 1.", 2, select).index == 1  # the same phrase as the examples
    assert parse_id('{"id": 0}', 2, select).index == 0  # a bare answer equal to an example's is no echo
    assert not is_echo("anything", None) and not is_echo(None, select)


@pytest.mark.parametrize(
    ("text", "expected", "how"),
    [
        ('{"categories": ["car", "tree"]}', ["car", "tree"], "json"),
        ('["Car", "car", "traffic cone"]', ["car", "traffic cone"], "json"),
        ('I see a bus.\nAnswer: {"categories": ["bus"]}', ["bus"], "json"),
        ("Categories: truck, the man", ["truck", "man"], "answer_line"),
        ("Answer: bus, woman.", ["bus", "woman"], "answer_line"),
        ("car, tree", [], "none"),  # no label: not an explicit answer
        ("nothing useful", [], "none"),
        ("Answer: I cannot say which.", [], "none"),
        ("", [], "none"),
        ("{}", [], "none"),
        ('{"categories": []}', [], "json"),
    ],
)
def test_parse_categories_order(text, expected, how):
    parsed = parse_categories(text)
    assert (parsed.categories, parsed.how) == (expected, how)
    assert parsed.error == (None if expected else "parse_failure")


def test_echoed_categories_are_echo(prompts):
    extract = prompts["extract"]
    # the first example's answer for a command that names neither a car nor a tree
    assert parse_categories('{"categories": ["car", "tree"]}', prompt=extract).error == "echo"
    # the prompt continued from its first line
    assert parse_categories(extract[:400], prompt=extract).error == "echo"
    # the row's own answer, and an example's answer that the row's command does name
    assert parse_categories('{"categories": ["bus", "woman"]}', prompt=extract).categories == ["bus", "woman"]
    truck = PromptStore().get("llm_rg_extract").render(expression="Pull up behind that truck.")
    assert parse_categories('{"categories": ["truck"]}', prompt=truck).categories == ["truck"]
    # one word equal to an example's answer may be the model's own normalisation ("pickup" -> truck)
    assert parse_categories('{"categories": ["truck"]}', prompt=extract).categories == ["truck"]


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
