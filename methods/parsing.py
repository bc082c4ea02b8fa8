"""Reading model answers: an object id, the objects an extraction names, or a box in a declared convention.

    parse_id('Objects 0 and 2 are cars ... so the referred object is 2.', n=5)  # index=2, how="answer_line"
    parse_id('I looked.\n{"id": 3}\n\nLet me know if...', n=5)                  # index=3, how="json"
    parse_id("**Answer:** 3 or 4", n=5)                                          # error="ambiguous"
    parse_id("Object 4 looks right", n=5)                                        # parse_failure, how="none"
    parse_id(" 2.", n=5, bare_number=True)                                       # index=2, how="bare_number"
    parse_id(reply, n=5, prompt=rendered_prompt)                                 # error="echo" for a copied prompt
    official_first_int("The best box is 2.", n=5)                                # index=2, how="official_first_int"
    parse_extraction('{"objects": [{"type": "car", "attributes": ["white"]}]}', prompt=rendered_prompt)
    # ParsedObjects(objects=[("car", ["white"])], error=None, how="json")

Only the model's own text is read: for a local causal model the generated tokens, for a chat
server the reply (never the prompt). The strict reader (``parse_id``, ``parse_extraction``)
reads a reply in one documented order, nothing else; it was measured against hand-labelled
replies of instruction-tuned chat models (``tests/fixtures/replies/``,
``benchmarks/reply_reader.py``):

1. ``<think>`` blocks are left out: only the text after the last ``</think>`` is read, and a
   ``<think>`` never closed (the token limit cut the thinking) leaves nothing to read.
2. Echo (``error="echo"``): the reply repeats the prompt's template instead of answering (rules
   below). Restating the task in the model's own words, or the row's own objects and command,
   is no echo.
3. ``json``: every JSON object in the reply (code fences ignored, text before and after it
   allowed: "Let me know if..."). For ids, the objects with an ``id`` key (or ``answer``,
   ``object_id``, ``index``, ...); for an extraction, those with an ``objects`` key, a list of
   ``{"type": str, "attributes": [str]}`` (``llm_rg_extract``'s format; a plain string is a type
   without attributes; items without a type are skipped, types are lower-cased and kept once, in
   order). Exactly one distinct answer is the answer; two different ones (``{"id": 1}`` then
   ``{"id": 3}``, or ``"id": "1 or 3"``) are ``ambiguous``; ``"id": null`` or an empty list is
   ``parse_failure``.
4. ``answer_line``: explicit answers, markdown left out (``**Answer:** 3``, ``Answer: **3**``,
   ``### Answer`` with the number on the next line, ``$\\boxed{3}$``), anywhere in the reply
   (text may follow): ``answer: N``, ``answer is N``, ``final answer: N``, ``id: N``, the
   closing phrases ``the referred object is N`` (also ``target``, ``chosen``, ``selected``,
   ``correct``, ``best`` or ``matching`` object or box, ``the best match is N``), ``object N is
   the best match`` and ``I choose object N`` / ``I'd pick N``. All of them must agree, else ``ambiguous``. An answer that names a
   second id (``3 or 4``, ``3/4``, ``3 and 4``, ``3, or possibly 4``, ``... might also be 4``)
   is a hedge: ``ambiguous``, never an answer. For an extraction: ``answer: car, tree`` or
   ``objects: car, tree`` (types only, each at most three words; ``car or truck`` is a hedge).
5. ``bare_number``: only where the prompt asks for the bare index (``bare_number=True``, the
   official LLM-Wrapper prompt): a last line that is only the number (``2``, `` 1.``, ``Box 2``,
   ``[2]``). Under a prompt that asks for JSON a bare number is no answer.
6. Anything else is ``parse_failure`` (``how="none"``), or ``ambiguous`` when the reply hedges in
   prose (``either 1 or 3``, ``could be 1 or 3``, ``object 1 or maybe object 0``, ``can't decide``). No first-integer rule: an
   image width or an example's id in free text never becomes an answer. An id outside
   ``0..n-1`` is ``id_out_of_range``.

``how`` (the row's ``parse``) says which step read the answer: ``json``, ``answer_line``,
``bare_number``, ``official_first_int`` or ``none``.

``official_first_int`` is LLM-Wrapper's own reader (``extract_int_result_from_LLM_gen`` in
valeoai/LLM_wrapper): after the echo check, the first run of digits in the generated text
("The best box is 2." -> 2, "index: 2" -> 2); no digit is ``parse_failure``.

Echo, given the rendered prompt: a reply is an echo when it contains, verbatim (whitespace
collapsed), the prompt's opening line (its first 80 characters when it is longer), or is itself
a piece of at least 40 characters of the prompt's start (a copy the token limit cut short); two
consecutive lines of the prompt's template block (its opening line and example block, each line
at least 16 characters); or an example answer line that carries the example's own text (at
least five words besides numbers and JSON keys: an example's reasoning sentence, its
``{"reasoning": ..., "id": 0}``). An extraction is also an echo when it reproduces an example's
answer (the same objects and attributes) together with a text line of that example (its command
or reasoning, five words or more), or when its types are an example's two or more types none of
which occurs in the prompt after the examples (the row's own command); a one-object answer equal
to an example's (``truck`` for "follow the pickup") may be the model's own normalisation, so it
is read. The example block is found from the prompt itself: it ends at the last prompt line that
is itself an answer (a JSON answer, ``Answer: N`` or ``Answer: car, tree``; a bare ``Answer:``
cue with nothing after it is no answer, so a zero-shot prompt has no example block). Nothing is
hard-coded, so rewritten prompts are covered as they are.

Boxes (``parse_box_answer``, ``smart_resize``, ``ANSWER_BOX_FORMATS``) are read by
:mod:`methods.box_answers`, re-exported here; a box answer's ``how`` is ``json`` (the format's
keyed JSON object), ``box_text`` (the format's corners or ``[x1, y1, x2, y2]`` in the text) or
``none``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from methods.box_answers import (  # noqa: F401 - re-exported
    ANSWER_BOX_FORMATS,
    BOX_HOWS,
    ParsedBox,
    json_values,
    parse_box_answer,
    smart_resize,
)
from methods.records import AMBIGUOUS, ECHO, ID_OUT_OF_RANGE, PARSE_FAILURE

ID_KEYS = ("id", "answer", "object_id", "index", "final_id", "final_answer", "choice", "box_id", "object")
REASONING_KEYS = ("reasoning", "reason", "thought", "thoughts", "explanation", "rationale", "analysis")
PARSE_HOWS = ("json", "answer_line", "bare_number", "official_first_int", "none")
# How an id answer is read (a method's ``reader`` option): the strict reader above, or LLM-Wrapper's own.
READERS = ("strict", "official_first_int")

# The answer only: prompts that ask the model to reason first are sent without a schema (a schema
# would make the whole reply JSON and squeeze the chain-of-thought into a string field).
ID_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"id": {"type": "integer"}},
    "required": ["id"],
    "additionalProperties": False,
}
# The extraction answer (llm_rg_extract): reasoning stays outside the objects, before them.
EXTRACTION_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "reasoning": {"type": "string"},
        "objects": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "type": {"type": "string"},
                    "attributes": {"type": "array", "items": {"type": "string"}},
                },
                "required": ["type", "attributes"],
            },
        },
    },
    "required": ["objects"],
}

ECHO_OPENING_CHARS = 80  # the prompt's opening line (at most this many of its characters), repeated, is an echo
ECHO_CUT_CHARS = 40  # a reply that is only the prompt's start, this long or longer, is an echo cut short
ECHO_BLOCK_CHARS = 16  # each of two consecutive template lines, to count as a copied block
ECHO_TEXT_WORDS = 5  # an example line with this many words (besides numbers, JSON keys) carries example text

_FENCE = re.compile(r"```(?:json|JSON)?")
_THINK_CLOSE = re.compile(r"</think\s*>", re.IGNORECASE)
_THINK_OPEN = re.compile(r"<think\s*>", re.IGNORECASE)
_MARKDOWN = re.compile(r"\*+|__|`+|^\s*#+\s*|^\s*>\s*", re.MULTILINE)
_BOXED = re.compile(r"\$*\\boxed\{\s*([^{}]*?)\s*\}\$*")
_NUM = r"#?(-?\d+)(?![\d.]*\d)"
_OBJ = r"(?:(?:the\s+)?(?:object|box|id)\s*)?(?:number\s*)?"
_QUALIFIER = r"(?:(?:probably|likely|most\s+likely|clearly|definitely|either)\s+)?"
# Explicit answers; the number is each pattern's only group.
_ANSWERS = [
    re.compile(
        r"\b(?:final\s+)?answer\s*(?:is\b\s*:?|[:=])[ \t]*" + _QUALIFIER + _OBJ + r"[\[\(\"']*\s*" + _NUM, re.IGNORECASE
    ),
    re.compile(r"(?:^|[\s{,])[\"']?\b(?:id|object_id)[\"']?\s*[:=]\s*[\"']?" + _NUM, re.IGNORECASE),
    re.compile(
        r"\b(?:referred|target|chosen|selected|correct|best|matching|right)\s+(?:object|box|one|match)\s+is\s+"
        + _QUALIFIER
        + _OBJ
        + _NUM,
        re.IGNORECASE,
    ),
    re.compile(
        r"\b(?:object|box)\s+" + _NUM + r"\s+is\s+the\s+(?:referred|target|correct|best|matching|right)\b",
        re.IGNORECASE,
    ),
    re.compile(
        r"\bI(?:'d|\s+would|\s+will)?\s+(?:choose|pick|select|go\s+with)\s+(?:(?:object|box)\s+)?" + _NUM,
        re.IGNORECASE,
    ),
]
# An answer label alone on its line ("Answer:", "Final Answer"), its value on the next non-empty line.
_LABEL_THEN_VALUE = re.compile(
    r"^[ \t]*(?:final\s+)?answer[ \t]*[:=]?[ \t]*\n(?:[ \t]*\n)*([^\n]*)", re.IGNORECASE | re.MULTILINE
)
_ONLY_NUMBER = re.compile(r"\s*(?:(?:object|box|id)\s*)?[#\[\(]?\s*(-?\d+)\s*[\]\)]?\s*\.?\s*", re.IGNORECASE)
# A second id right after an answer's number ("3 or 4", "3/4", "3 and 4", "3, or possibly 4") ...
_HEDGE_NEXT = re.compile(
    r"^\s*[\)\]\"']?\s*[,;]?\s*\(?\s*(?:(?:or|and)\s+(?:maybe\s+|possibly\s+|perhaps\s+|probably\s+)?|/\s*)"
    r"(?:(?:object|box|id)\s+)?#?\d",
    re.IGNORECASE,
)
# ... or anywhere after it ("..., but it might also be 2", "4 is also possible").
_HEDGE_LATER = re.compile(
    r"\b(?:might|could|may)\s+(?:also\s+)?be\s+(?:object\s+|box\s+)?#?\d+|\b\d+\s+(?:is|would\s+be)\s+also\s+(?:possible|plausible)",
    re.IGNORECASE,
)
# A hedge in prose when no answer was given.
_HEDGE_PROSE = re.compile(
    r"\beither\b[^.\n]*\bor\b|\bcould\s+be\b[^.\n]*\bor\b|\bcan(?:not|'t|\s+not)\s+decide\b"
    r"|\b(?:object|box)\s+#?\d+\s*,?\s+or\s+(?:maybe\s+|possibly\s+|perhaps\s+)?(?:object|box)\s+#?\d",
    re.IGNORECASE,
)
_OBJECTS_LINE = re.compile(r"^\s*(?:final\s+)?(?:answer|objects)\s*[:=]\s*(?P<body>.*)$", re.IGNORECASE)
_JSON_KEY = re.compile(r"\"[^\"]*\"\s*:")
_LABEL = re.compile(r"^[A-Za-z][A-Za-z ]{0,20}:\s*")  # "Answer: ", "Reasoning: " before an example's answer


@dataclass(frozen=True)
class ParsedId:
    """The outcome of reading an id: the 0-based index or an error type, and how it was read."""

    index: int | None
    error: str | None
    how: str  # one of PARSE_HOWS
    reasoning: str | None = None


Objects = list[tuple[str, list[str]]]  # [(type, [attributes])], in the answer's order


@dataclass(frozen=True)
class ParsedObjects:
    """The outcome of reading an extraction answer: ``[(type, [attributes])]`` or an error type, and how."""

    objects: Objects = field(default_factory=list)
    error: str | None = None
    how: str = "none"  # "json", "answer_line" or "none"

    @property
    def categories(self) -> list[str]:
        """The object types, in order."""
        return [name for name, _ in self.objects]


def visible_text(text: str | None) -> str:
    """The reply without ``<think>`` blocks: what follows the last ``</think>``; nothing after an unclosed ``<think>``."""
    if not text:
        return ""
    closes = list(_THINK_CLOSE.finditer(text))
    if closes:
        text = text[closes[-1].end() :]
    opened = _THINK_OPEN.search(text)
    return text[: opened.start()] if opened else text


def _unfenced(text: str) -> str:
    return _FENCE.sub("", text)


def _plain(text: str) -> str:
    """``text`` without markdown emphasis, code ticks, heading marks and ``$\\boxed{}``."""
    return _MARKDOWN.sub("", _BOXED.sub(r"\1", text))


def _dicts(text: str) -> list[tuple[dict[str, Any], int]]:
    """Every JSON object in ``text`` (also inside a top-level list) with where its value starts."""
    found = []
    for value, start, _ in json_values(text):
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, dict):
                found.append((item, start))
    return found


def _ints(value: Any) -> list[int]:
    """The ids a JSON value names: ``2``, ``"2"``, ``"object 2"``, ``[2]``; ``"2 or 3"`` names two."""
    if isinstance(value, bool) or value is None:
        return []
    if isinstance(value, int):
        return [value]
    if isinstance(value, float):
        return [int(value)] if value.is_integer() else []
    if isinstance(value, str):
        only = _ONLY_NUMBER.fullmatch(value)
        if only:
            return [int(only.group(1))]
        numbers = [int(v) for v in re.findall(r"-?\d+", value)]
        return numbers if len(numbers) > 1 and re.search(r"\bor\b|\band\b|/", value, re.IGNORECASE) else []
    if isinstance(value, list):
        return [i for item in value for i in _ints(item)]
    return []


def _distinct(values: list[int]) -> list[int]:
    return list(dict.fromkeys(values))


def _checked(index: int, n: int, how: str, reasoning: str | None) -> ParsedId:
    if 0 <= index < n:
        return ParsedId(index, None, how, reasoning)
    return ParsedId(None, ID_OUT_OF_RANGE, how, reasoning)


@dataclass(frozen=True)
class _IdReading:
    ids: list[int]  # the distinct ids answered (two or more: ambiguous)
    how: str
    reasoning: str | None = None
    hedged: bool = False


def _json_ids(body: str) -> _IdReading | None:
    keyed = []
    for value, start in _dicts(body):
        lowered = {str(k).lower(): v for k, v in value.items()}
        key = next((k for k in ID_KEYS if k in lowered), None)
        if key is not None:
            keyed.append((lowered, key, start))
    if not keyed:
        return None
    ids = _distinct([i for lowered, key, _ in keyed for i in _ints(lowered[key])])
    lowered, _, start = keyed[0]
    reasoning = next((str(lowered[k]) for k in REASONING_KEYS if lowered.get(k) is not None), None)
    return _IdReading(ids, "json", reasoning or body[:start].strip() or None)


def _explicit_ids(text: str) -> _IdReading | None:
    """The explicit answers of ``text`` (markdown left out), and whether one of them hedges."""
    plain = _plain(text)
    found: list[tuple[int, int, int]] = []  # (start, end, id)
    for pattern in _ANSWERS:
        found += [(m.start(), m.end(), int(m.group(1))) for m in pattern.finditer(plain)]
    for m in _LABEL_THEN_VALUE.finditer(plain):
        only = _ONLY_NUMBER.fullmatch(m.group(1))
        if only:
            found.append((m.start(1), m.end(1), int(only.group(1))))
    if not found:
        return None
    found.sort()
    hedged = any(_HEDGE_NEXT.match(plain[end:].split("\n", 1)[0]) for _, end, _ in found)
    hedged = hedged or bool(_HEDGE_LATER.search(plain[found[0][1] :]))
    first = found[0][0]
    line_start = plain.rfind("\n", 0, first) + 1
    reasoning = (plain[:line_start].strip() + " " + plain[line_start:first].strip()).strip()
    return _IdReading(_distinct([i for _, _, i in found]), "answer_line", reasoning or None, hedged)


def _bare_number(text: str) -> _IdReading | None:
    lines = [line for line in _plain(text).splitlines() if line.strip()]
    only = _ONLY_NUMBER.fullmatch(lines[-1]) if lines else None
    if not only:
        return None
    before = "\n".join(lines[:-1]).strip()
    return _IdReading([int(only.group(1))], "bare_number", before or None)


def _read_id(text: str | None, bare_number: bool = False) -> _IdReading:
    """The ids a reply answers, by the documented order (no echo check)."""
    body = _unfenced(visible_text(text)).strip()
    if not body:
        return _IdReading([], "none")
    reading = _json_ids(body) or _explicit_ids(body) or (_bare_number(body) if bare_number else None)
    if reading is None:
        return _IdReading([], "none", hedged=bool(_HEDGE_PROSE.search(body)))
    return reading


def _words(value: Any) -> str:
    return " ".join(value.lower().split()) if isinstance(value, str) else ""


def _json_objects(value: Any, limit: int) -> Objects | None:
    """The objects of an ``{"objects": [{"type", "attributes"}]}`` answer, or None for another value."""
    if not isinstance(value, dict) or "objects" not in value:
        return None
    found: Objects = []
    for item in value["objects"] if isinstance(value["objects"], list) else []:
        if isinstance(item, str):
            item = {"type": item}
        name = _words(item.get("type")) if isinstance(item, dict) else ""
        if not name or name in [n for n, _ in found]:
            continue
        attributes = item.get("attributes") if isinstance(item.get("attributes"), list) else []
        found.append((name, [a for a in (_words(v) for v in attributes) if a]))
    return found[:limit]


def _line_objects(body: str) -> str | Objects | None:
    """``answer: car, tree`` / ``objects: car, tree`` (the last such line): its types, AMBIGUOUS for a hedge."""
    lines = [line for line in _plain(body).splitlines() if line.strip()]
    for line in reversed(lines):
        match = _OBJECTS_LINE.match(line)
        if not match or not match["body"].strip():
            continue
        if re.search(r"\bor\b", match["body"], re.IGNORECASE):  # "car or truck", "woman (or person)": a hedge
            return AMBIGUOUS
        pieces = [re.sub(r"^[\s\-\"'\[]+|[\s\"'\]\.]+$", "", p) for p in re.split(r"[,;]", match["body"])]
        pieces = [re.sub(r"^(?:the|a|an)\s+", "", p, flags=re.IGNORECASE) for p in pieces]
        if pieces and all(re.fullmatch(r"[A-Za-z][A-Za-z \-]*", p) and len(p.split()) <= 3 for p in pieces):
            return [(name, []) for name in dict.fromkeys(_words(p) for p in pieces)]
    return None


def _read_objects(text: str | None, limit: int) -> tuple[Objects, str, bool]:
    """``(objects, how, ambiguous)`` of an extraction reply by the documented order (no echo check)."""
    body = _unfenced(visible_text(text)).strip()
    if not body:
        return [], "none", False
    answers = [objects for value, _ in _dicts(body) if (objects := _json_objects(value, limit)) is not None]
    if answers:
        given = [objects for objects in answers if objects]
        distinct = set(tuple(name for name, _ in objects) for objects in given)
        return (given[0] if len(distinct) == 1 else []), "json", len(distinct) > 1
    line = _line_objects(body)
    if line == AMBIGUOUS:
        return [], "answer_line", True
    if isinstance(line, list):
        return line[:limit], "answer_line", False
    return [], "none", bool(_HEDGE_PROSE.search(body))


# -- echo ------------------------------------------------------------------------------------
def _squash(text: str) -> str:
    return " ".join(text.split())


@dataclass(frozen=True)
class PromptParts:
    """A rendered prompt split the way echo detection needs it."""

    opening: str  # the first non-empty line
    examples: list[str]  # non-empty lines up to the last line that is itself an answer
    example_answers: list[str]  # those of them that are answers, their label ("Answer: ") left out
    example_texts: list[list[str]]  # per example answer: the example's lines before it, labels left out
    own: str  # everything after the examples (the row's own content), squashed


@lru_cache(maxsize=4096)  # a template's lines repeat in every row's prompt
def _is_answer(line: str) -> bool:
    return _read_id(line).how != "none" or _read_objects(line, 100)[1] != "none"


@lru_cache(maxsize=64)  # read once per reply by the echo rules (twice for an extraction)
def prompt_parts(prompt: str) -> PromptParts:
    """The prompt's opening line, its example block (ending at its last answer line) and the rest."""
    lines = [_squash(line) for line in prompt.splitlines() if line.strip()]
    answers = [i for i, line in enumerate(lines) if _is_answer(line)]
    end = answers[-1] + 1 if answers else 0
    starts = [1, *(i + 1 for i in answers[:-1])]  # an example's text begins after the opening or the last answer
    return PromptParts(
        opening=lines[0] if lines else "",
        examples=lines[:end],
        example_answers=[_LABEL.sub("", lines[i]) for i in answers],
        example_texts=[[_LABEL.sub("", line) for line in lines[s:i]] for s, i in zip(starts, answers)],
        own=" ".join(lines[end:]),
    )


def _text_words(line: str) -> int:
    """Words of two letters or more in ``line``, JSON keys left out (``{"type": "car"}`` has one)."""
    return len(re.findall(r"[A-Za-z]{2,}", _JSON_KEY.sub(" ", line)))


def is_echo(reply: str | None, prompt: str | None) -> bool:
    """Whether ``reply`` repeats ``prompt``'s template (its opening, example block or an example's answer text)."""
    if not reply or not prompt:
        return False
    text = _squash(reply)
    parts = prompt_parts(prompt)
    opening = parts.opening[:ECHO_OPENING_CHARS]
    if len(opening) >= ECHO_BLOCK_CHARS and opening in text:
        return True
    if len(text) >= ECHO_CUT_CHARS and _squash(prompt).startswith(text):
        return True
    template = [parts.opening, *parts.examples[1:]] if parts.examples else [parts.opening]
    for first, second in zip(template, template[1:]):
        if min(len(first), len(second)) >= ECHO_BLOCK_CHARS and f"{first} {second}" in text:
            return True
    return any(_text_words(answer) >= ECHO_TEXT_WORDS and answer in text for answer in parts.example_answers)


def _echoes_an_example(objects: Objects, reply: str, parts: PromptParts) -> bool:
    """An example's answer with a text line of that example, or two or more of an example's types
    that the row's own command does not name."""
    text, own, types = _squash(reply), parts.own.lower(), [name for name, _ in objects]
    for answer, example_text in zip(parts.example_answers, parts.example_texts):
        example, how, _ = _read_objects(answer, 100)
        if how == "none" or not example:
            continue
        if example == objects and any(_text_words(line) >= ECHO_TEXT_WORDS and line in text for line in example_text):
            return True
        if len(types) >= 2 and [name for name, _ in example] == types:
            if not any(re.search(rf"\b{re.escape(name)}", own) for name in types):
                return True
    return False


# -- the public readers ----------------------------------------------------------------------
def parse_id(text: str | None, n: int, prompt: str | None = None, *, bare_number: bool = False) -> ParsedId:
    """Read a 0-based candidate index from a model's reply (order and echo rules: module docstring).

    ``bare_number``: the prompt asks for the bare index, so a last line that is only a number is an answer."""
    if is_echo(visible_text(text), prompt):
        return ParsedId(None, ECHO, "none")
    reading = _read_id(text, bare_number)
    if len(reading.ids) > 1 or reading.hedged:
        return ParsedId(None, AMBIGUOUS, reading.how, reading.reasoning)
    if not reading.ids:
        return ParsedId(None, PARSE_FAILURE, reading.how, reading.reasoning)
    return _checked(reading.ids[0], n, reading.how, reading.reasoning)


def official_first_int(text: str | None, n: int, prompt: str | None = None) -> ParsedId:
    """LLM-Wrapper's reader (``extract_int_result_from_LLM_gen``): the first run of digits of the reply, after the echo check."""
    if is_echo(text, prompt):
        return ParsedId(None, ECHO, "none")
    match = re.search(r"[0-9]+", (text or "").strip().strip("'").strip('"'))
    if match is None:
        return ParsedId(None, PARSE_FAILURE, "none")
    return _checked(int(match.group()), n, "official_first_int", None)


def read_id(
    text: str | None, n: int, prompt: str | None = None, *, reader: str = "strict", bare_number: bool = False
) -> ParsedId:
    """The id answer of ``text`` by ``reader`` (``READERS``): the strict reader or ``official_first_int``."""
    if reader == "official_first_int":
        return official_first_int(text, n, prompt)
    if reader != "strict":
        raise ValueError(f"reader must be one of {', '.join(READERS)}, got {reader!r}")
    return parse_id(text, n, prompt, bare_number=bare_number)


def parse_extraction(text: str | None, limit: int = 8, prompt: str | None = None) -> ParsedObjects:
    """The objects an extraction reply names, ``[(type, [attributes])]`` (order and echo rules: module docstring)."""
    if is_echo(visible_text(text), prompt):
        return ParsedObjects([], ECHO, "none")
    objects, how, ambiguous = _read_objects(text, limit)
    if ambiguous:
        return ParsedObjects([], AMBIGUOUS, how)
    if not objects:
        return ParsedObjects([], PARSE_FAILURE, how)
    if prompt and _echoes_an_example(objects, visible_text(text), prompt_parts(prompt)):
        return ParsedObjects([], ECHO, how)
    return ParsedObjects(objects, None, how)
