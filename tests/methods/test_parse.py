"""Answer parsing: the documented order (think blocks left out, echo, JSON answers, explicit answers,
a bare number only where the prompt asks for one, hedges ambiguous), echo detection from the rendered
prompt, extraction answers, LLM-Wrapper's official reader, boxes in every convention. The reader's
agreement with hand labels: tests/methods/test_reply_corpus.py."""

from __future__ import annotations

import pytest

from methods.parsing import (
    is_echo,
    official_first_int,
    parse_box_answer,
    parse_extraction,
    parse_id,
    prompt_parts,
    read_id,
    smart_resize,
)
from methods.prompting import PromptStore


@pytest.mark.parametrize(
    ("text", "n", "index", "error", "how"),
    [
        # 1. a JSON answer, text around it allowed
        ('{"reasoning": "the white one", "id": 2}', 5, 2, None, "json"),
        ('```json\n{"reasoning": "x", "id": "3"}\n```', 5, 3, None, "json"),
        ('Step 1: objects 0 and 4 are cars.\nAnswer: {"reasoning": "left", "id": 4}', 5, 4, None, "json"),
        ('Object 1 is red.\n{\n  "id": 1\n}\n', 5, 1, None, "json"),  # pretty-printed over several lines
        ('{"id": [1]}', 3, 1, None, "json"),
        ('{"answer": 7}', 5, None, "id_out_of_range", "json"),
        ('{"id": null, "reasoning": "none fits"}', 5, None, "parse_failure", "json"),
        ('{"id": 1}.', 5, 1, None, "json"),
        ('{"id": 2}\n\nLet me know if you need anything else!', 5, 2, None, "json"),
        ('<think>{"id": 0}?</think>\n{"id": 2}', 5, 2, None, "json"),  # think blocks are left out
        ('{"id": 1}\n{"id": 3}', 5, None, "ambiguous", "json"),  # two different answers
        ('{"id": "1 or 3"}', 5, None, "ambiguous", "json"),
        # 2. explicit answers, markdown left out, text after them allowed
        ("Objects 0 and 2 are cars, 2 is on the left, so the referred object is 2.", 5, 2, None, "answer_line"),
        ("Objects 0 and 3 match. The answer is 3.", 5, 3, None, "answer_line"),
        ("I compared 1 with 2.\nFinal answer: 2", 5, 2, None, "answer_line"),
        ('the box: "id": 4', 5, 4, None, "answer_line"),
        ("id: 9", 5, None, "id_out_of_range", "answer_line"),
        ("answer: 1600", 5, None, "id_out_of_range", "answer_line"),
        ("**Answer:** 3", 5, 3, None, "answer_line"),
        ("Answer: **3**", 5, 3, None, "answer_line"),
        ("Answer: 2\nThe white car is next to the cone.", 5, 2, None, "answer_line"),
        ("### Answer\n2", 5, 2, None, "answer_line"),
        ("The final answer is: $\\boxed{4}$", 5, 4, None, "answer_line"),
        ("Answer: 3 or 4", 5, None, "ambiguous", "answer_line"),  # a hedge is never an answer
        ("Answer: 3/4", 5, None, "ambiguous", "answer_line"),
        ("The referred object is probably 2, but it might also be 3.", 5, None, "ambiguous", "answer_line"),
        ("answer: 0 or answer: 1", 5, None, "ambiguous", "answer_line"),  # two different answers
        ("Answer: 2\nbut it could also be 3", 5, None, "ambiguous", "answer_line"),
        ("It is either object 1 or object 3.", 5, None, "ambiguous", "none"),  # a hedge in prose
        # 3. nothing else: no first-integer rule
        ("object 4 looks right", 5, None, "parse_failure", "none"),
        ("The image is 1600 pixels wide and object 0 is a car.", 5, None, "parse_failure", "none"),
        ("Object 2, or else object 3.", 5, None, "parse_failure", "none"),
        ("Box 3", 5, None, "parse_failure", "none"),  # a bare number only where the prompt asks for one
        ("I think so.\n2", 5, None, "parse_failure", "none"),
        ("<think>Object 2 is the van. Answer: 2", 5, None, "parse_failure", "none"),  # cut inside the thinking
        ('{"reasoning": "only text"}', 5, None, "parse_failure", "none"),
        ("I cannot tell which one.", 5, None, "parse_failure", "none"),
        ("", 5, None, "parse_failure", "none"),
        (None, 5, None, "parse_failure", "none"),
    ],
)
def test_parse_id_order(text, n, index, error, how):
    parsed = parse_id(text, n)
    assert (parsed.index, parsed.error, parsed.how) == (index, error, how)


@pytest.mark.parametrize(
    ("text", "index", "error"),
    [
        ("Box 3", 3, None),
        ("I think so.\n2", 2, None),
        (" 1.", 1, None),
        ("[2]", 2, None),
        ("-1", None, "id_out_of_range"),
    ],
)
def test_a_bare_number_is_read_where_the_prompt_asks_for_it(text, index, error):
    parsed = parse_id(text, 5, bare_number=True)
    assert (parsed.index, parsed.error, parsed.how) == (index, error, "bare_number")
    assert parse_id(text, 5).error == "parse_failure"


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


def test_parse_id_reads_json_anywhere_but_only_one_answer():
    assert parse_id('{"reasoning": "r", "id": 2}\nHope this helps: {"id": 2}', 3).index == 2  # the same answer twice
    text = 'Example: {"id": 0}. My answer: {"reasoning": "r", "id": 2}'
    assert parse_id(text, 3).error == "ambiguous"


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
        parsed = parse_id(reply, 2, official, bare_number=True)
        assert (parsed.index, parsed.error) == (index, None) and parsed.how in ("bare_number", "answer_line", "json")
    assert parse_id("box two", 2, official, bare_number=True).error == "parse_failure"
    assert parse_id("7", 2, official, bare_number=True).error == "id_out_of_range"
    # a base model continuing the prompt: its opening line repeated, its box lines with their numbers
    assert parse_id(official + " 0\n" + official, 2, official).error == "echo"
    box_lines = "\n".join(line for line in official.splitlines() if line.startswith("* In box"))
    assert parse_id(official.splitlines()[0] + "\n1", 2, official).error == "echo"  # cut short by the limit
    # the row's own boxes restated, then the index: the model's own answer (no example block to copy)
    assert parse_id(box_lines + "\nSo the answer is 1.", 2, official).index == 1


def read(parsed):
    """``(index, error, how)`` of a :class:`methods.parsing.ParsedId`."""
    return parsed.index, parsed.error, parsed.how


OFFICIAL_SIX = (
    "The best box is 2.",
    "2. The pedestrian…",
    "Box 2 is the best match.",
    "I would choose box 2",
    "index: 2",
    "In box 2",
)


def test_the_official_llm_wrapper_reader_takes_the_first_integer(prompts):
    official = prompts["official"]
    for reply in OFFICIAL_SIX:
        assert (
            read(official_first_int(reply, 3, official))
            == read(official_first_int(reply, 3))
            == (2, None, "official_first_int")
        )
        assert read_id(reply, 3, official, reader="official_first_int").index == 2
    # what the strict reader does with them: an explicit choice is read, a number in free text is not
    strict = {reply: parse_id(reply, 3, official, bare_number=True) for reply in OFFICIAL_SIX}
    assert {r: (p.index, p.how) for r, p in strict.items()} == {
        "The best box is 2.": (2, "answer_line"),
        "2. The pedestrian…": (None, "none"),
        "Box 2 is the best match.": (2, "answer_line"),
        "I would choose box 2": (2, "answer_line"),
        "index: 2": (None, "none"),
        "In box 2": (None, "none"),
    }
    # the authors' rule, faithfully: digits only (no sign), the first run of them, out of range is an error
    assert read(official_first_int("'-1'", 3)) == (1, None, "official_first_int")
    assert read(official_first_int("box 12 or 1", 3)) == (None, "id_out_of_range", "official_first_int")
    assert read(official_first_int("box two", 3)) == (None, "parse_failure", "none")
    assert read(official_first_int("", 3)) == (None, "parse_failure", "none")
    # an echo is counted before any integer is taken: the prompt's opening line repeated, then its numbers
    assert (
        official_first_int(official.splitlines()[0] + "\nIn an image, there are 2 boxes", 3, official).error == "echo"
    )
    with pytest.raises(ValueError, match="reader must be one of"):
        read_id("1", 3, reader="first")


WHITE_CAR = '{"objects": [{"type": "car", "attributes": ["white"]}, {"type": "tree", "attributes": []}]}'


@pytest.mark.parametrize(
    ("text", "expected", "how"),
    [
        # 1. a JSON answer, text around it allowed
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
        # 2. an explicit answer line: types only
        ("Objects: truck, the man", [("truck", []), ("man", [])], "answer_line"),
        ("Answer: bus, woman.", [("bus", []), ("woman", [])], "answer_line"),
        ('Answer: {"objects": [{"type": "car", "attributes": []}]}\nI think so.', [("car", [])], "json"),  # text after
        ('{"objects": ["bus", "woman"]}', [("bus", []), ("woman", [])], "json"),  # types as plain strings
        ("**Objects:** truck", [("truck", [])], "answer_line"),
        # 3. nothing else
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
