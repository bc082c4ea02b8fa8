"""Expression types: a deterministic, versioned, multi-label taxonomy of referring expressions.

    expression_tags("follow the car in front of us in the left lane")   # ["spatial"]
    expression_tags("park behind the van")                              # ["category-only"]
    expression_tags("the ball closest to the robot", vocabulary="tabletop-v1")   # ["spatial", "ordinal"]
    tags_for(list_of_texts)                                             # one list per text, cached per text
    TAXONOMY_VERSION                                                    # the vocabulary in use, e.g. "driving-v2"
    with use_vocabulary("driving-v1"): ...                              # score with the tags of taxonomy 1.0

The tags (``color``, ``spatial``, ``relational``, ``ordinal``, ``action``, ``category-only``) say
how the expression identifies its *referent*: the rules (:mod:`evaluators.taxonomy_rules`) read
the sentence's structure, the words come from a **vocabulary**, one versioned JSON file per domain
beside this module (``taxonomy-driving-v2.json``, ``taxonomy-tabletop-v1.json``, ...). A
vocabulary names its word lists, its multi-word phrases and the rules it switches on; a tabletop
vocabulary ``extends`` a driving one with ``add``/``remove`` per list. The vocabulary's name is the
taxonomy version every result carries, so changing a rule or a word means a new file; old files
stay, so published breakdowns can be reproduced (``driving-v1`` is taxonomy 1.0 exactly).

Which vocabulary: the ``vocabulary=`` argument, else the one made active by
:func:`use_vocabulary` (``llmrg-data score --taxonomy NAME``), else the default of the driving
domain. :func:`vocabulary_for_data` picks by a prepared file's metadata: its ``taxonomy`` key
when the loader wrote one, else its ``dataset`` (``robot`` -> tabletop, anything else -> driving).
docs/scoring.md explains the rules and the labelling guide the tagger is measured against.
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

TAGS = ("color", "spatial", "relational", "ordinal", "action", "category-only")
HERE = Path(__file__).resolve().parent
DEFAULT_VOCABULARIES = {"driving": "driving-v2", "tabletop": "tabletop-v1"}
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
_BOUNDARY = frozenset(".!?;:")
_TOKEN = re.compile(r"[a-z0-9]+(?:['’-][a-z0-9]+)*|[.!?;:,]")


class Vocabulary:
    """One vocabulary file, resolved: frozen word sets as attributes, phrases, rules."""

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


_ACTIVE: list[str] = []  # the stack use_vocabulary pushes onto; empty: the driving default


def active_vocabulary() -> str:
    """The name of the vocabulary used when none is passed."""
    return _ACTIVE[-1] if _ACTIVE else DEFAULT_VOCABULARIES["driving"]


def chosen_vocabulary() -> str | None:
    """The vocabulary of the innermost :func:`use_vocabulary` block, or None outside any."""
    return _ACTIVE[-1] if _ACTIVE else None


@contextlib.contextmanager
def use_vocabulary(name: str) -> Iterator[Vocabulary]:
    """Make ``name`` the vocabulary of every call without ``vocabulary=`` inside the block (threads
    started there included: it is process-wide, so nest it, never run two different ones at once)."""
    vocabulary = load_vocabulary(name)
    _ACTIVE.append(vocabulary.name)
    try:
        yield vocabulary
    finally:
        _ACTIVE.pop()


def __getattr__(name: str) -> Any:
    if name == "TAXONOMY_VERSION":  # the version of the active vocabulary, read at each import
        return active_vocabulary()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    from llmrg_data.schema import read_metadata

    try:
        meta = read_metadata(path)
    except (OSError, ValueError, TypeError):
        return vocabulary_for_dataset(None)
    return vocabulary_for_dataset(meta.get("dataset"), meta)


def _resolve(vocabulary: str | Vocabulary | None) -> Vocabulary:
    if isinstance(vocabulary, Vocabulary):
        return vocabulary
    return load_vocabulary(vocabulary or active_vocabulary())


def _token_parts(token: str, v: Vocabulary) -> tuple[str, ...]:
    """One regex token's words: contractions expanded, a possessive 's dropped, other
    apostrophes removed, a hyphenated word split unless it is a known word or phrase."""
    if token in v.contractions:
        return tuple(v.contractions[token].split())
    if token.endswith("'s"):
        token = token[:-2]
    elif "'" in token:
        token = token.replace("'", "")
    if "-" in token and token not in v.hyphen_words and token not in v.phrases:
        return tuple(part for part in token.split("-") if part)
    return (token,)


def tokenize(text: str, vocabulary: str | Vocabulary | None = None) -> list[str]:
    """Lower-cased word tokens with contractions expanded and the vocabulary's phrases joined."""
    v = _resolve(vocabulary)
    raw: list[str] = []
    cache = v.token_parts
    for token in _TOKEN.findall(text.lower().replace("’", "'")):
        parts = cache.get(token)
        if parts is None:
            parts = _token_parts(token, v)
            if len(cache) < 100_000:
                cache[token] = parts
        raw += parts
    out: list[str] = []
    i, n = 0, len(raw)
    while i < n:
        word = raw[i]
        longest = v.phrase_starts.get(word)  # (most words start no phrase: no join is tried for them)
        found = _phrase_at(raw, i, longest, v.phrases) if longest else None
        if found is None:
            out.append(v.phrases.get(word, word))
            i += 1
        else:
            out.append(found[0])
            i += found[1]
    return out


def _phrase_at(raw: list[str], i: int, longest: int, phrases: Mapping[str, str]) -> tuple[str, int] | None:
    """The joined form and length of the longest phrase (at most ``longest`` words) at ``raw[i]``."""
    for size in range(min(longest, len(raw) - i), 1, -1):
        phrase = " ".join(raw[i : i + size])
        if phrase in phrases:
            return phrases[phrase], size
    return None


@lru_cache(maxsize=65536)
def _tags_cached(text: str, name: str | None = None) -> tuple[str, ...]:
    from evaluators.taxonomy_rules import tag_tokens

    v = load_vocabulary(name or active_vocabulary())
    return tag_tokens(tokenize(text, v), v)


def expression_tags(text: str | None, vocabulary: str | Vocabulary | None = None) -> list[str]:
    """The expression-type tags of one referring expression (see the module docstring)."""
    if not text:
        return ["category-only"]
    name = vocabulary.name if isinstance(vocabulary, Vocabulary) else (vocabulary or active_vocabulary())
    return list(_tags_cached(text, name))


def tags_for(texts: Iterable[str | None], vocabulary: str | Vocabulary | None = None) -> list[list[str]]:
    """Tags for many expressions; each distinct text is parsed once."""
    name = _resolve(vocabulary).name
    cache: dict[str | None, list[str]] = {}
    out = []
    for text in texts:
        tags = cache.get(text)
        if tags is None:
            tags = cache[text] = expression_tags(text, name)
        out.append(tags)
    return out


def explain(text: str, vocabulary: str | Vocabulary | None = None) -> dict[str, object]:
    """The tokens, the mentions, the referent and the tags of ``text`` (for debugging rules)."""
    from evaluators.taxonomy_rules import Parse

    v = _resolve(vocabulary)
    parse = Parse(tokenize(text, v), v)
    mentions = parse.mentions()
    return {
        "tokens": parse.t,
        "mentions": [parse.t[m] for m in mentions],
        "referent": parse.t[mentions[0]] if mentions else None,
        "tags": expression_tags(text, v),
        "version": v.name,
    }


def word_lists(vocabulary: str | Vocabulary | None = None) -> dict[str, Sequence[str]]:
    """Every word list of a vocabulary, sorted (the documentation is generated from this)."""
    return _resolve(vocabulary).word_lists()
