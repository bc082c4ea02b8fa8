"""The expression-type taxonomy on hand-written examples of every type and the structural cases,
for both driving vocabularies (driving-v1 is taxonomy 1.0), plus the tabletop vocabulary, the
selection by data and the measured agreement with the hand labels of real Talk2Car commands."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from benchmark_scripts import benchmark_module

from llmrg_data.taxonomy import (
    DEFAULT_VOCABULARIES,
    TAGS,
    explain,
    expression_tags,
    load_vocabulary,
    tags_for,
    tokenize,
    vocabulary_for_data,
    vocabulary_for_dataset,
    word_lists,
)

DRIVING = ("driving-v1", "driving-v2")

CASES = [
    # color
    ("park behind the red car", ["color"]),
    ("follow that silver-colored hatchback", ["color"]),
    ("stop in front of the man in the yellow hat", ["color"]),
    ("pick up the woman in red", ["color"]),
    ("the car over there is blue, follow it", ["color", "spatial"]),
    # spatial: relative to us, a direction or the road
    ("follow the car in front of us", ["spatial"]),
    ("follow the car in front of us in the left lane", ["spatial"]),
    ("park next to the car on the side of the road", ["spatial"]),
    ("pull over behind the truck on our right", ["spatial"]),
    ("stop next to the person across the street", ["spatial"]),
    ("follow the van ahead", ["spatial"]),
    ("the left car is my friend's, park behind it", ["spatial"]),
    ("on the left there is a man, pick him up", ["spatial"]),
    # relational: relative to another object
    ("follow the car behind the truck", ["relational"]),
    ("stop next to the man standing near the bus stop", ["relational", "action"]),
    ("park behind the van between the two trucks", ["relational"]),
    ("the woman with the dog needs a ride", ["relational"]),
    ("the car in the left lane behind the truck", ["spatial", "relational"]),
    # ordinal
    ("park behind the second car", ["ordinal"]),
    ("follow the last truck", ["ordinal"]),
    ("stop next to the closest pedestrian", ["ordinal"]),
    ("the biggest bus, follow it", ["ordinal"]),
    # action
    ("stop behind the parked car", ["action"]),
    ("wait for the man walking his dog", ["action"]),
    ("let the pedestrian who is crossing pass", ["action"]),
    ("slow down, the truck is turning", ["action"]),
    ("watch out for the oncoming bus", ["action"]),
    ("the car that just passed us, follow it", ["action"]),
    # category-only
    ("follow the truck", ["category-only"]),
    ("park behind that big van", ["category-only"]),
    ("pull over next to the cyclist", ["category-only"]),
]


@pytest.mark.parametrize("vocabulary", DRIVING)
@pytest.mark.parametrize(("text", "expected"), CASES, ids=[c[0] for c in CASES])
def test_examples(text: str, expected: list[str], vocabulary: str) -> None:
    assert expression_tags(text, vocabulary=vocabulary) == expected


# What driving-v2 reads differently from taxonomy 1.0 (driving-v1), each as the labelling guide says.
CHANGED = [
    # text, driving-v1, driving-v2
    ("pull up to the truck nearest to us", ["ordinal"], ["spatial", "ordinal"]),
    ("slow down and let the bike pass", ["category-only"], ["action"]),
    ("wait for that person to cross the road", ["category-only"], ["action"]),
    ("turn left after the truck has passed", ["category-only"], ["action"]),
    ("the truck on the right may be backing out. slow down.", ["spatial"], ["spatial", "action"]),
    ("slow down, a car is in front of you.", ["relational"], ["spatial"]),
    ("stop next to the man coming out of his vehicle.", ["relational", "action"], ["action"]),
    ("park behind that truck with its hazard lights on.", ["relational"], ["category-only"]),
    ("park by that car up on the right, close to the building", ["spatial"], ["spatial", "relational"]),
    ("stop next to the first gray car you see in the parking lot to the right", ["color", "ordinal"],
     ["color", "spatial", "ordinal"]),
    ("park behind the first car in that line of cars on our right.", ["spatial", "relational", "ordinal"],
     ["spatial", "ordinal"]),
    ("get closer to this construction worker in the middle of the roundabout", ["relational"], ["spatial"]),
    ("park behind the car that has no cars behind it", ["category-only"], ["relational"]),
    ("oh that is jack! stop near him, he is the man near the motorcycle", ["category-only"], ["relational"]),
    ("there is a motorcycle behind that other motorcycle.", ["category-only"], ["relational"]),
    ("park near the bike on the sidewalk after the gold car has moved", ["spatial", "relational"], ["spatial"]),
    ("stop beside the silver chevy malibu in front of me", ["category-only"], ["color", "spatial"]),
]  # fmt: skip


@pytest.mark.parametrize(("text", "v1", "v2"), CHANGED, ids=[c[0] for c in CHANGED])
def test_driving_v2_changes_and_v1_keeps_taxonomy_1_0(text: str, v1: list[str], v2: list[str]) -> None:
    assert expression_tags(text, vocabulary="driving-v1") == v1
    assert expression_tags(text, vocabulary="driving-v2") == v2


STRUCTURE = [
    # the manoeuvre's direction or destination is not a modifier of the referent
    ("turn left at the light", ["category-only"]),
    ("park behind the van", ["category-only"]),
    ("take a right after the car", ["category-only"]),
    ("turn right and follow the white car", ["color"]),
    ("move to the left lane and park next to the bus", ["category-only"]),
    # "us", "me" and the road are not another object
    ("pull up next to the man in front of us", ["spatial"]),
    ("drop me off near that car on the other side of the road", ["spatial"]),
    ("stop next to the truck close to me", ["spatial"]),
    # our own car is not the referent
    ("park the car behind this vehicle that is coming up", ["action"]),
    ("pull our car over next to the woman on the left", ["spatial"]),
    # the ego vehicle's actions are not the referent's
    ("keep following the car in front of us", ["spatial"]),
    ("start driving and follow the bus", ["category-only"]),
    # a colour of another object does not describe the referent
    ("follow the car behind the red truck", ["relational"]),
    # a person's wheelchair or bike is part of them, not a second object
    ("stop for the man in a wheelchair", ["category-only"]),
    ("follow the guy on the bike", ["category-only"]),
    # later mentions of the referent count
    ("pick up my son. he is on the left, wearing a white shirt.", ["color", "spatial"]),
    ("stop next to that person, the one on the right", ["spatial"]),
]


@pytest.mark.parametrize("vocabulary", DRIVING)
@pytest.mark.parametrize(("text", "expected"), STRUCTURE, ids=[c[0] for c in STRUCTURE])
def test_structure_not_just_words(text: str, expected: list[str], vocabulary: str) -> None:
    assert expression_tags(text, vocabulary=vocabulary) == expected


def test_tags_are_deterministic_ordered_and_known() -> None:
    text = "the second white car parked behind the truck on our left"
    first = expression_tags(text)
    assert first == expression_tags(text) == ["color", "spatial", "relational", "ordinal", "action"]
    assert all(tag in TAGS for _, tags in CASES for tag in tags)
    assert expression_tags("") == ["category-only"] and expression_tags(None) == ["category-only"]


def test_tags_for_parses_each_text_once() -> None:
    texts = ["follow the red car", "follow the red car", "park behind the van"]
    out = tags_for(texts)
    assert out == [["color"], ["color"], ["category-only"]]
    assert out[0] is out[1]


def test_tokenizer_phrases_and_contractions() -> None:
    assert tokenize("There's a car in front of us, it's parked next to the traffic cone.") == [
        "there", "is", "a", "car", "in_front_of", "us", ",", "it", "is", "parked", "next_to", "the", "traffic_cone", ".",
    ]  # fmt: skip
    assert explain("park behind the van")["referent"] == "van"
    assert explain("park the car behind the van")["mentions"] == ["van"]


def test_tokens_are_the_same_from_the_token_cache() -> None:
    texts = ["Don't pass the man's dog", "make a u-turn behind the pick-up truck", "the car’s left—no, right", "a--b"]
    first = [tokenize(text) for text in texts]  # fills the cache with these tokens
    assert [tokenize(text) for text in texts] == first
    assert first[0] == ["do", "not", "pass", "the", "man", "dog"]
    assert first[1] == ["make", "a", "u-turn", "behind", "the", "pickup_truck"]
    assert first[3] == ["a", "b"]


def test_version_and_word_lists_are_exposed() -> None:
    import llmrg_data.taxonomy as taxonomy
    from evaluators import TAXONOMY_VERSION
    from evaluators import expression_tags as scorer_tags

    assert TAXONOMY_VERSION == taxonomy.TAXONOMY_VERSION == DEFAULT_VOCABULARIES["driving"] == "driving-v2"
    assert scorer_tags is expression_tags  # (evaluators re-exports the taxonomy's)
    lists = word_lists()
    assert "red" in lists["COLORS"] and "second" in lists["ORDINALS"] and "parked" in lists["ACTIONS"]
    assert "lane" in lists["LAYOUT_WORDS"] and "us" in lists["EGO_WORDS"] and "you" in lists["EGO_WORDS"]
    assert "you" not in word_lists("driving-v1")["EGO_WORDS"]
    assert "ball" in word_lists("tabletop-v1")["OBJECT_NOUNS"] and "robot" in word_lists("tabletop-v1")["EGO_WORDS"]


def test_selecting_a_vocabulary() -> None:
    import llmrg_data.taxonomy as taxonomy

    assert load_vocabulary("1.0").name == "driving-v1"  # the published version's name selects it
    assert expression_tags("slow down and let the bike pass", "1.0") == ["category-only"]
    assert tags_for(["slow down and let the bike pass"], load_vocabulary("driving-v1")) == [["category-only"]]
    assert expression_tags("the ball closest to the robot", "tabletop-v1") == ["spatial", "ordinal"]
    assert expression_tags("slow down and let the bike pass") == ["action"]  # no argument: driving-v2
    # each call names its vocabulary: no process-wide choice to set or to leak between calls
    assert not hasattr(taxonomy, "use_vocabulary") and taxonomy.TAXONOMY_VERSION == "driving-v2"
    with pytest.raises(KeyError, match="unknown taxonomy 'driving-v9'.*driving-v2"):
        load_vocabulary("driving-v9")
    assert vocabulary_for_dataset("talk2car") == "driving-v2" and vocabulary_for_dataset("robot") == "tabletop-v1"
    assert vocabulary_for_dataset("robot", {"options": {"taxonomy": "driving-v2"}}) == "driving-v2"


def test_vocabulary_follows_the_prepared_files_metadata(tmp_path: Path) -> None:
    from llmrg_data.loaders.robot import prepare_robot
    from llmrg_data.loaders.robot_synthetic import generate_robot_capture

    result = prepare_robot(generate_robot_capture(tmp_path / "capture", n_images=2), tmp_path / "out")
    assert vocabulary_for_data(result.paths["test"]) == "tabletop-v1"
    assert vocabulary_for_data(tmp_path / "missing.parquet") == "driving-v2"


TABLETOP = [
    ("the red ball", ["color"]),
    ("the blue cup", ["color"]),
    ("the ball on the left", ["spatial"]),
    ("the ball closest to the robot", ["spatial", "ordinal"]),
    ("the cup in front of the robot", ["spatial"]),
    ("the cup on top of the box", ["relational"]),
    ("the mug next to the green bottle", ["relational"]),
    ("the cup on the table", ["spatial"]),
    ("the second block from the left", ["spatial", "ordinal"]),
    ("pick up the green block to the left of the red cup", ["color", "relational"]),
    ("the rolling ball", ["action"]),
    ("the box furthest to the right", ["spatial", "ordinal"]),
    ("grab the toy car", ["category-only"]),
    ("the bottle", ["category-only"]),
]


@pytest.mark.parametrize(("text", "expected"), TABLETOP, ids=[c[0] for c in TABLETOP])
def test_tabletop_expressions(text: str, expected: list[str]) -> None:
    assert expression_tags(text, vocabulary="tabletop-v1") == expected


def test_driving_words_miss_tabletop_relations() -> None:
    # why robot data gets its own vocabulary: the robot is another object and a box is a place to driving words
    assert expression_tags("the cup in front of the robot", vocabulary="driving-v2") == ["relational"]
    assert expression_tags("the cup on top of the box", vocabulary="driving-v2") == ["category-only"]
    assert expression_tags("the ball closest to the robot", vocabulary="driving-v1") == ["category-only"]


def test_a_broken_vocabulary_file_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import llmrg_data.taxonomy.vocabulary as taxonomy

    payload = json.loads((taxonomy.HERE / "taxonomy-driving-v2.json").read_text())
    payload["rules"] = [*payload["rules"], "mind-reading"]
    (tmp_path / "taxonomy-broken-v1.json").write_text(json.dumps(payload))
    monkeypatch.setattr(taxonomy, "HERE", tmp_path)
    load_vocabulary.cache_clear()
    try:
        with pytest.raises(ValueError, match="unknown rules \\['mind-reading'\\]"):
            load_vocabulary("broken-v1")
    finally:
        load_vocabulary.cache_clear()


# ---- the real Talk2Car commands (../shared/data) ----------------------------------------------

V1_DIGEST = "6e7e22ac8b4304b1ca389a176bbb01e50b7c02c2749debfad5a3c0df5f1d9d2b"  # taxonomy 1.0 as shipped


def _commands(shared_data: Path) -> list[dict[str, str]]:
    commands = []
    for split in ("val", "test"):
        path = shared_data / "talk2car" / f"{split}_commands.json"
        if not path.is_file():
            pytest.skip(f"real data not available: {path} is absent")
        commands += json.loads(path.read_text())["commands"]
    return commands


def test_driving_v1_reproduces_taxonomy_1_0_on_every_talk2car_command(shared_data: Path) -> None:
    digest = hashlib.sha256()
    commands = _commands(shared_data)
    for command in commands:
        tags = expression_tags(command["command"], vocabulary="driving-v1")
        digest.update(f"{command['command_token']}:{','.join(tags)}\n".encode())
    assert len(commands) == 3610 and digest.hexdigest() == V1_DIGEST


def _benchmark():
    return benchmark_module("taxonomy_f1")


def test_hand_labels_fixture_holds_tokens_and_tags_only() -> None:
    payload = json.loads(_benchmark().LABELS.read_text())
    rows = payload["labels"]
    assert payload["guide_version"] == "talk2car-labels-1" and len(rows) == 715
    assert len({r["command_token"] for r in rows}) == len(rows)
    assert all(set(r) == {"command_token", "split", "stratum", "tags"} for r in rows)
    assert all(r["tags"] and set(r["tags"]) <= set(TAGS) for r in rows)
    assert all(len(r["tags"]) == 1 for r in rows if "category-only" in r["tags"])
    assert {r["split"] for r in rows} == {"val", "test"} and set(payload["strata"]) == {r["stratum"] for r in rows}
    held_out = [r for r in rows if r["stratum"].startswith("held-out")]
    assert len(held_out) == 140 and {r["stratum"] for r in held_out} == {"held-out-random", "held-out-two-objects"}
    for tag in TAGS:  # every type is represented, in the held-out set too
        assert sum(tag in r["tags"] for r in held_out) >= 4, tag


def test_tagger_agrees_with_the_hand_labels(shared_data: Path) -> None:
    _commands(shared_data)  # skips without the real data
    benchmark = _benchmark()
    rows = benchmark.load_labelled(shared_data / "talk2car")
    new, old = benchmark.measure(rows, "driving-v2"), benchmark.measure(rows, "driving-v1")
    assert new["all"]["macro_f1"] >= 0.90 and new["all"]["min_f1"] >= 0.80, new["all"]
    assert new["held-out"]["macro_f1"] >= 0.85, new["held-out"]  # labelled after the rules were final
    assert old["all"]["macro_f1"] < 0.85  # the fixture can tell the versions apart
    assert new["all"]["types"]["relational"]["f1"] > old["all"]["types"]["relational"]["f1"] + 0.2


def test_score_reproduces_a_taxonomy_1_0_breakdown(  # type: ignore[no-untyped-def]
    cli, prepared_talk2car: Path, c4av_predictions: Path, shared_data: Path, tmp_path: Path
) -> None:
    commands = json.loads((shared_data / "talk2car" / "val_commands.json").read_text())["commands"]
    for name, vocabulary in (("1.0", "driving-v1"), (None, "driving-v2")):
        out = tmp_path / f"{vocabulary}.json"
        extra = ["--taxonomy", name] if name else []
        args = ["score", c4av_predictions, "--data", prepared_talk2car, "--split", "val", "--n-boot", "0"]
        result = cli(*args, "--json", out, *extra)
        assert result.code == 0, result
        payload = json.loads(out.read_text())
        assert payload["taxonomy_version"] == vocabulary and payload["hits"] == 506
        counts = {tag: 0 for tag in TAGS}
        for command in commands:
            for tag in expression_tags(command["command"], vocabulary=vocabulary):
                counts[tag] += 1
        assert {k: v["n"] for k, v in payload["breakdowns"]["expression_type"].items()} == {
            k: v for k, v in counts.items() if v
        }
