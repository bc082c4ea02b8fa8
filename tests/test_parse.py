"""Answer parsing: the documented order (JSON closing the reply, then an explicit answer line,
nothing else), echo detection from the rendered prompt, extraction answers, boxes in every convention."""

from __future__ import annotations

import pytest

from methods.parsing import (
    is_echo,
    parse_box_answer,
    parse_extraction,
    parse_id,
    prompt_parts,
    smart_resize,
)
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


def parse_box(*args, **kwargs):
    """``(box, error)`` of :func:`methods.parsing.parse_box_answer`, as these cases read them."""
    parsed = parse_box_answer(*args, **kwargs)
    return parsed.box, parsed.error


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
        "official": store.get("llm_wrapper_official").render(
            n=2,
            objects="* In box 0: 'bus' with xyxy coordinates '[300.0, 400.0, 500.0, 600.0]' with score 0.9,\n"
            "* In box 1: 'woman' with xyxy coordinates '[880.0, 450.0, 920.0, 590.0]' with score 0.62.",
            expression=expression,
        ),
    }


def test_the_example_block_is_found_from_the_prompt_itself(prompts):
    parts = prompt_parts(prompts["select"])
    # the examples end at the prompt's last line that is itself an answer (the second example's JSON)
    assert parts.examples[-1].startswith('Answer: {"reasoning": "Object 2 is the man next to the traffic cone."')
    assert parts.own.startswith("Now the real command.") and "Turn left at the bus stop" in parts.own
    extract = prompt_parts(prompts["extract"])
    first = '{"objects": [{"type": "car", "attributes": ["white"]}, {"type": "tree", "attributes": []}]}'
    assert extract.example_answers[0] == first and len(extract.example_answers) == 3
    # each example answer comes with its example's own lines (command, reasoning), labels left out
    assert extract.example_texts[0] == [
        '"Park near the white car under the tree."',
        "The referred object is a white car; the tree is a landmark.",
    ]
    assert extract.own == 'Command: "Turn left at the bus stop next to the woman." Reasoning:'
    assert prompt_parts(prompts["wrapper"]).examples == []  # zero-shot: no example block
    # the official LLM-Wrapper prompt ends in a bare "Answer:" cue: a cue, not an example's answer
    official = prompt_parts(prompts["official"])
    assert official.examples == [] and official.example_answers == []
    assert official.own.endswith("No explanation. Answer:")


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


def test_the_official_wrapper_prompt_reads_a_bare_index_and_counts_echoes(prompts):
    official = prompts["official"]
    for reply, index in ((" 1.", 1), ("0", 0), ("Answer: 1", 1), ("[1]", 1), ('{"id": 0}', 0)):
        parsed = parse_id(reply, 2, official)
        assert (parsed.index, parsed.error) == (index, None) and parsed.how in ("answer_line", "json")
    assert parse_id("box two", 2, official).error == "parse_failure"
    assert parse_id("7", 2, official).error == "id_out_of_range"
    # a base model continuing the prompt: its opening line repeated, its box lines with their numbers
    assert parse_id(official + " 0\n" + official, 2, official).error == "echo"
    box_lines = "\n".join(line for line in official.splitlines() if line.startswith("* In box"))
    assert parse_id(official.splitlines()[0] + "\n1", 2, official).error == "echo"  # cut short by the limit
    # the row's own boxes restated, then the index: the model's own answer (no example block to copy)
    assert parse_id(box_lines + "\nSo the answer is 1.", 2, official).index == 1


WHITE_CAR = '{"objects": [{"type": "car", "attributes": ["white"]}, {"type": "tree", "attributes": []}]}'


@pytest.mark.parametrize(
    ("text", "expected", "how"),
    [
        # 1. a JSON object that closes the reply
        (WHITE_CAR, [("car", ["white"]), ("tree", [])], "json"),
        (
            'Reasoning: the car.\n{"objects": [{"type": "Car", "attributes": ["White", "parked"]}, {"type": "car"}]}',
            [("car", ["white", "parked"])],  # lower-cased, each type once
            "json",
        ),
        ('I see a bus.\nAnswer: {"objects": [{"type": "bus", "attributes": ["red"]}]}', [("bus", ["red"])], "json"),
        ('```json\n{"objects": [\n  {"type": "truck", "attributes": []}\n]}\n```', [("truck", [])], "json"),
        (
            '{"reasoning": "r", "objects": [{"attributes": ["red"]}, {"type": "bus", "attributes": "red"}]}',
            [("bus", [])],
            "json",
        ),
        ('{"objects": []}', [], "json"),
        # 2. an explicit answer on the last non-empty line: types only
        ("Objects: truck, the man", [("truck", []), ("man", [])], "answer_line"),
        ("Answer: bus, woman.", [("bus", []), ("woman", [])], "answer_line"),
        # 3. nothing else
        ('Answer: {"objects": [{"type": "car", "attributes": []}]}\nI think so.', [], "none"),  # not the last line
        ('["car", "tree"]', [], "none"),  # a bare list is no extraction
        ('{"categories": ["car", "tree"]}', [], "none"),  # another format than the prompt's
        ("car, tree", [], "none"),  # no label: not an explicit answer
        ("Answer: I cannot say which.", [], "none"),
        ("nothing useful", [], "none"),
        ("", [], "none"),
        (None, [], "none"),
        ("{}", [], "none"),
    ],
)
def test_parse_extraction_order(text, expected, how):
    parsed = parse_extraction(text, 6)
    assert (parsed.objects, parsed.how) == (expected, how)
    assert parsed.error == (None if expected else "parse_failure")
    assert parsed.categories == [name for name, _ in expected]


def test_parse_extraction_keeps_at_most_limit_objects():
    assert parse_extraction(WHITE_CAR, 1).objects == [("car", ["white"])]


def test_echoed_extractions_are_echo(prompts):
    extract = prompts["extract"]  # the row's command: "Turn left at the bus stop next to the woman."
    # the first example's answer for a command that names neither a car nor a tree
    assert parse_extraction(WHITE_CAR, 6, prompt=extract).error == "echo"
    # ... also with other attributes or written without spaces: its types are the example's
    assert parse_extraction('{"objects":[{"type":"car","attributes":[]},{"type":"tree"}]}', 6, extract).error == "echo"
    # the prompt continued from its first line
    assert parse_extraction(extract[:400], 6, prompt=extract).error == "echo"
    # an example's answer with its example's reasoning, even a one-object one
    truck = "Only a big truck is named, it is the referred object.\n"
    third = '{"objects": [{"type": "truck", "attributes": ["big"]}]}'
    reply = "The referred object is a white car; the tree is a landmark.\n" + WHITE_CAR
    assert parse_extraction(reply, 6, prompt=extract).error == "echo"
    pull_over = PromptStore().get("llm_rg_extract").render(expression="Pull up behind the big truck.")
    assert parse_extraction("Only a big truck is named.\n" + third, 6, prompt=pull_over).error == "echo"
    # the row's own answer, and an example's answer that the row's command does name
    own = '{"objects": [{"type": "bus stop", "attributes": []}, {"type": "woman", "attributes": []}]}'
    assert parse_extraction(own, 6, prompt=extract).categories == ["bus stop", "woman"]
    car_tree = PromptStore().get("llm_rg_extract").render(expression="Stop next to the car by the tree.")
    assert parse_extraction(WHITE_CAR, 6, prompt=car_tree).objects == [("car", ["white"]), ("tree", [])]
    # one object equal to an example's may be the model's own normalisation ("pickup" -> truck), with
    # its own reasoning; the example's answer alone is no echo (its words are the answer, not text)
    assert parse_extraction(third, 6, prompt=pull_over).objects == [("truck", ["big"])]
    assert parse_extraction(truck + third, 6, prompt=pull_over).objects == [("truck", ["big"])]
    pickup = PromptStore().get("llm_rg_extract").render(expression="Follow the pickup.")
    assert parse_extraction('{"objects": [{"type": "truck", "attributes": []}]}', 6, pickup).categories == ["truck"]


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


def test_box_answers_record_how_they_were_read():
    gemini = parse_box_answer('```json\n{"box_2d": [100, 250, 500, 750]}\n```', "gemini", (1600, 900))
    assert (gemini.how, gemini.error) == ("json", None) and gemini.box == pytest.approx([400.0, 90.0, 800.0, 360.0])
    assert parse_box_answer("the car at [100, 250, 500, 750]", "gemini", (1600, 900)).how == "box_text"
    assert parse_box_answer('{"bbox_2d": [1, 2, 30, 40]}', "qwen2.5-vl", (1600, 900)).how == "json"
    assert parse_box_answer("<|box_start|>(100,200),(300,500)<|box_end|>", "qwen2-vl", (1600, 900)).how == "box_text"
    assert parse_box_answer("[10, 20, 110, 220]", "xyxy-pixels", (1600, 900)).how == "box_text"
    empty = parse_box_answer("[10, 20, 10, 220]", "xyxy-pixels", (1600, 900))
    assert (empty.box, empty.error, empty.how) == (None, "invalid_box", "box_text")
    assert parse_box_answer("no box here", "gemini", (1600, 900)) == parse_box_answer(None, "gemini", (1600, 900))
    assert parse_box_answer("no box here", "gemini", (1600, 900)).how == "none"
