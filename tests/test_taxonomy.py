"""The expression-type taxonomy on hand-written examples of every type and the structural cases."""

from __future__ import annotations

import pytest

from evaluators.taxonomy import TAGS, TAXONOMY_VERSION, explain, expression_tags, tags_for, tokenize, word_lists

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
    ("pull up to the truck nearest to us", ["ordinal"]),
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


@pytest.mark.parametrize(("text", "expected"), CASES, ids=[c[0] for c in CASES])
def test_examples(text: str, expected: list[str]) -> None:
    assert expression_tags(text) == expected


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


@pytest.mark.parametrize(("text", "expected"), STRUCTURE, ids=[c[0] for c in STRUCTURE])
def test_structure_not_just_words(text: str, expected: list[str]) -> None:
    assert expression_tags(text) == expected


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
    assert TAXONOMY_VERSION == "1.0"
    lists = word_lists()
    assert "red" in lists["COLORS"] and "second" in lists["ORDINALS"] and "parked" in lists["ACTIONS"]
    assert "lane" in lists["LAYOUT_WORDS"] and "us" in lists["EGO_WORDS"]
