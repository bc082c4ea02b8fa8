"""The taxonomy's vocabularies: one versioned JSON file of word lists, phrases and rules per domain.

    load_vocabulary("driving-v2")          # a Vocabulary: frozen word sets as attributes, phrases, rules
    load_vocabulary("1.0").name            # "driving-v1" (taxonomy 1.0, by its alias)
    vocabulary_for_dataset("robot")        # "tabletop-v1"
    vocabulary_for_data("val.parquet")     # the default of a prepared file, from its metadata

The files lie beside this module (``taxonomy-driving-v2.json``, ``taxonomy-tabletop-v1.json``,
...). A vocabulary names its word lists, its multi-word phrases and the rules it switches on; a
tabletop vocabulary ``extends`` a driving one with ``add``/``remove`` per list. The vocabulary's
name is the taxonomy version every result carries, so changing a rule or a word means a new
file; old files stay, so published breakdowns can be reproduced (``driving-v1`` is taxonomy 1.0
exactly). :func:`vocabulary_for_dataset` picks by a prepared file's metadata: its ``taxonomy``
key when the loader wrote one, else its ``dataset`` (``robot`` -> tabletop, anything else -> driving).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

TAGS = ("color", "spatial", "relational", "ordinal", "action", "category-only")
HERE = Path(__file__).resolve().parent
DEFAULT_VOCABULARIES = {"driving": "driving-v2", "tabletop": "tabletop-v1"}
# The vocabulary of a call that names none (the driving default); results carry the one they used.
TAXONOMY_VERSION = DEFAULT_VOCABULARIES["driving"]
DATASET_DOMAINS = {"robot": "tabletop"}  # every other dataset (talk2car, talk2car-nuscenes, demo) is driving
WORD_LISTS = (
    "hyphen_words determiners relatives copulas skip_in_chain pronoun_subjects pronoun_objects ego_words "
    "ego_possessives ego_verbs vocatives ego_nouns object_nouns layout_words landmark_words clothing_words "
    "accessory_words time_words colors ordinals spatial_adjectives directions spatial_preps weak_preps "
    "appearance_preps actions action_adjectives action_particles size_adjectives numbers np_modifiers"
).split()
# Lists that vocabularies from driving-v2 on carry (a v1 file has none of them: they are empty there).
V2_WORD_LISTS = ("path_preps", "part_words", "group_nouns", "material_words", "let_verbs", "base_actions", "modals")
RULES = frozenset(
    {
        "waited-actions",  # "let the bike pass", "wait for that man to cross", "the truck has passed"
        "motion-paths",  # "coming out of his car", "driving over the lines": the path of an action
        "comma-locatives",  # "that car on the right, close to the building"
        "seen-clauses",  # "the white truck (that) you see in front of us"
        "of-phrases",  # "the next set of garbage cans", "in that line of cars", "in the middle of the road"
        "ordinal-anchors",  # "closest to us" is spatial too
        "has-objects",  # "the car that has no cars behind it"; "with its hazard lights on" is not
        "action-there",  # "my wife standing there"
        "fallback-head",  # "the silver chevy malibu": an unknown head noun after a determiner
        "adjective-forms",  # "the white, work truck"; "the one in white parked on the left"
        "predicate-nouns",  # "he is the man near the motorcycle"
        "temporal-clauses",  # "after the gold car has moved": a time, not a place
        "appearance-preps",  # worn/ridden things count as looks only after in/on/with: "behind that motorcycle"
    }
)
BOUNDARY = frozenset(".!?;:")  # tokens that end a clause


class Vocabulary:
    """One vocabulary file, resolved: frozen word sets as attributes, phrases, rules."""

    # the word lists (WORD_LISTS, then V2_WORD_LISTS), each set from the file in __init__
    hyphen_words: frozenset[str]
    determiners: frozenset[str]
    relatives: frozenset[str]
    copulas: frozenset[str]
    skip_in_chain: frozenset[str]
    pronoun_subjects: frozenset[str]
    pronoun_objects: frozenset[str]
    ego_words: frozenset[str]
    ego_possessives: frozenset[str]
    ego_verbs: frozenset[str]
    vocatives: frozenset[str]
    ego_nouns: frozenset[str]
    object_nouns: frozenset[str]
    layout_words: frozenset[str]
    landmark_words: frozenset[str]
    clothing_words: frozenset[str]
    accessory_words: frozenset[str]
    time_words: frozenset[str]
    colors: frozenset[str]
    ordinals: frozenset[str]
    spatial_adjectives: frozenset[str]
    directions: frozenset[str]
    spatial_preps: frozenset[str]
    weak_preps: frozenset[str]
    appearance_preps: frozenset[str]
    actions: frozenset[str]
    action_adjectives: frozenset[str]
    action_particles: frozenset[str]
    size_adjectives: frozenset[str]
    numbers: frozenset[str]
    np_modifiers: frozenset[str]
    path_preps: frozenset[str]
    part_words: frozenset[str]
    group_nouns: frozenset[str]
    material_words: frozenset[str]
    let_verbs: frozenset[str]
    base_actions: frozenset[str]
    modals: frozenset[str]

    def __init__(self, name: str, payload: Mapping[str, Any], path: Path) -> None:
        self.name = name
        self.domain = str(payload.get("domain", "driving"))
        self.description = str(payload.get("description", ""))
        self.path = path
        self.rules = frozenset(payload.get("rules", ()))
        unknown = self.rules - RULES
        if unknown:
            raise ValueError(f"{path}: unknown rules {sorted(unknown)} (known: {sorted(RULES)})")
        self.contractions: dict[str, str] = dict(payload["contractions"])
        self.phrases: dict[str, str] = dict(payload["phrases"])
        words = payload["words"]
        missing = [k for k in WORD_LISTS if k not in words]
        extra = sorted(set(words) - set(WORD_LISTS) - set(V2_WORD_LISTS))
        if missing or extra:
            raise ValueError(f"{path}: word lists missing {missing}, unknown {extra}")
        for key in (*WORD_LISTS, *V2_WORD_LISTS):
            setattr(self, key, frozenset(words.get(key, ())))
        self.nouns = (
            self.object_nouns | self.layout_words | self.landmark_words | self.clothing_words | self.accessory_words
        )
        self.phrase_starts: dict[str, int] = {}  # first word of a phrase -> the longest phrase it starts
        for phrase in self.phrases:
            first, *rest = phrase.split()
            if rest:
                self.phrase_starts[first] = max(self.phrase_starts.get(first, 0), len(rest) + 1)
        self.token_parts: dict[str, tuple[str, ...]] = {}  # (a cache: the same few thousand tokens recur)

    def __repr__(self) -> str:
        return f"Vocabulary({self.name!r}, domain={self.domain!r}, rules={len(self.rules)})"

    def word_lists(self) -> dict[str, list[str]]:
        """Every word list, sorted, plus the phrases (``"in front of -> in_front_of"``)."""
        out = {key.upper(): sorted(getattr(self, key)) for key in (*WORD_LISTS, *V2_WORD_LISTS)}
        out["PHRASES"] = sorted(f"{k} -> {v}" for k, v in self.phrases.items())
        return out


def vocabulary_files() -> dict[str, Path]:
    """Every vocabulary shipped beside this module, by name (aliases such as ``1.0`` included)."""
    found: dict[str, Path] = {}
    for path in sorted(HERE.glob("taxonomy-*.json")):
        name = path.stem.removeprefix("taxonomy-")
        found[name] = path
        for alias in json.loads(path.read_text(encoding="utf-8")).get("aliases", ()):
            found[alias] = path
    return found


def _raw(name: str, seen: tuple[str, ...] = ()) -> dict[str, Any]:
    """A vocabulary file's payload with its ``extends`` chain applied."""
    files = vocabulary_files()
    if name not in files:
        raise KeyError(name)
    payload = json.loads(files[name].read_text(encoding="utf-8"))
    base_name = payload.get("extends")
    if not base_name:
        return payload
    if base_name in seen:
        raise ValueError(f"{files[name]}: extends {base_name} in a cycle")
    base = _raw(base_name, (*seen, name))
    words = {key: set(values) for key, values in base["words"].items()}
    words.update({key: set(values) for key, values in payload.get("words", {}).items()})
    for key, values in payload.get("add", {}).items():
        words.setdefault(key, set()).update(values)
    for key, values in payload.get("remove", {}).items():
        words[key] = words.get(key, set()) - set(values)
    phrases = {**base["phrases"], **payload.get("phrases", {})}
    for phrase in payload.get("remove_phrases", ()):
        phrases.pop(phrase, None)
    return {
        **base,
        **{k: v for k, v in payload.items() if k not in ("words", "add", "remove", "phrases", "aliases")},
        "words": {key: sorted(values) for key, values in words.items()},
        "phrases": phrases,
        "contractions": {**base["contractions"], **payload.get("contractions", {})},
    }


@lru_cache(maxsize=32)
def load_vocabulary(name: str) -> Vocabulary:
    """The vocabulary called ``name`` (``driving-v2``, ``tabletop-v1``, ``driving-v1`` or its alias ``1.0``).

    An unknown name raises ``KeyError`` with the known names in its message.
    """
    try:
        payload = _raw(name)
    except KeyError:
        known = ", ".join(sorted(vocabulary_files()))
        raise KeyError(f"unknown taxonomy {name!r} (known: {known})") from None
    canonical = vocabulary_files()[name].stem.removeprefix("taxonomy-")
    return Vocabulary(canonical, payload, vocabulary_files()[name])


def vocabulary_for_dataset(dataset: str | None, meta: Mapping[str, Any] | None = None) -> str:
    """The default vocabulary of a dataset: the metadata's ``taxonomy`` (top level or under
    ``options``) when the loader wrote one, else the default of the dataset's domain."""
    options = (meta or {}).get("options")
    named = (meta or {}).get("taxonomy") or (options.get("taxonomy") if isinstance(options, Mapping) else None)
    if named:
        return str(named)
    return DEFAULT_VOCABULARIES[DATASET_DOMAINS.get(str(dataset or ""), "driving")]


def vocabulary_for_data(path: str | Path) -> str:
    """The default vocabulary of a prepared Parquet file, from its metadata (driving when the file
    cannot be read: the scorer reports a bad file itself)."""
    from llmrg_data.metadata import read_metadata

    try:
        meta = read_metadata(path)
    except (OSError, ValueError, TypeError):
        return vocabulary_for_dataset(None)
    return vocabulary_for_dataset(meta.get("dataset"), meta)


def resolve_vocabulary(vocabulary: str | Vocabulary | None) -> Vocabulary:
    """``vocabulary`` itself, the vocabulary of that name, or (None) the driving default."""
    if isinstance(vocabulary, Vocabulary):
        return vocabulary
    return load_vocabulary(vocabulary or TAXONOMY_VERSION)
