"""Reading model answers: an object id, the objects an extraction names, or a box in a declared convention.

    parse_id('Objects 0 and 2 are cars ... so the referred object is 2.', n=5)  # index=2, how="answer_line"
    parse_id('I looked.\n{"id": 3}', n=5)                                       # index=3, how="json"
    parse_id("I pick 7", n=5)                                                   # parse_failure, how="none"
    parse_id(reply, n=5, prompt=rendered_prompt)                                # error="echo" for a copied prompt
    parse_extraction('{"objects": [{"type": "car", "attributes": ["white"]}]}', prompt=rendered_prompt)
    # ParsedObjects(objects=[("car", ["white"])], error=None, how="json")

Only the model's own text is read: for a local causal model the generated tokens, for a chat
server the reply (never the prompt). An answer is read in one documented order, nothing else:

1. ``json``: a JSON object that closes the reply (on its last non-empty line; a pretty-printed
   object may start on an earlier line; code fences and a final full stop are ignored). For ids
   its ``id`` (or ``answer``, ``object_id``, ``index``, ...) key; for an extraction its
   ``objects`` key, a list of ``{"type": str, "attributes": [str]}`` (``llm_rg_extract``'s
   format; items without a type are skipped, types are lower-cased and kept once, in order).
2. ``answer_line``: an explicit answer on the last non-empty line: ``answer: N``,
   ``answer is N``, ``final answer: N``, ``"id": N`` / ``id: N``, the closing phrase
   ``the referred object is N`` (also ``target``/``chosen``/``selected`` object or box), or a
   line that is only the number (``2``, ``Box 2``, ``[2]``). The last such phrase on that line
   counts. For an extraction: ``answer: car, tree`` or ``objects: car, tree`` on the last line
   (types only, no attributes; each at most three words).
3. Anything else is ``parse_failure`` (``how="none"``): no first-integer rule, so an image width
   or an example's id in free text never becomes an answer, and a bare JSON list is no
   extraction. An id outside ``0..n-1`` is ``id_out_of_range``; an extraction with no object is
   ``parse_failure`` (with the ``how`` it was read by).

Echo (``error="echo"``, its own failure type): a reply that repeats the prompt instead of
answering. Given the rendered prompt, a reply is an echo when it contains, verbatim (whitespace
collapsed): the first 40 characters of the prompt's opening line (its task statement; also an
echo the token limit cut short); two consecutive lines of the prompt's example block (each at
least 16 characters); or an example answer line that carries the example's own text (at least
five words besides numbers and JSON keys: an example's reasoning sentence, its
``{"reasoning": ..., "id": 0}``). An extraction is also an echo when it reproduces an example's
answer (the same objects and attributes) together with a text line of that example (its
command or reasoning, five words or more), or when its types are an example's two or more
types none of which occurs in the prompt after the examples (the row's own command); a
one-object answer equal to an example's (``truck`` for "follow the pickup") may be the model's
own normalisation, so it is read. The example block is found from the prompt itself: it ends
at the last prompt line that is itself an answer by the rules above (a bare ``Answer:`` cue
with nothing after it is no answer, so a zero-shot prompt has no example block). Nothing is
hard-coded, so rewritten prompts are covered as they are.

Boxes (``parse_box_answer``, ``smart_resize``, ``BOX_FORMATS``) are read by
:mod:`methods.box_answers`, re-exported here; a box answer's ``how`` is ``json`` (the format's
keyed JSON object), ``box_text`` (the format's corners or ``[x1, y1, x2, y2]`` in the text) or
``none``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from methods.base import ECHO, ID_OUT_OF_RANGE, PARSE_FAILURE
from methods.box_answers import (  # noqa: F401 - re-exported
    BOX_FORMATS,
    BOX_HOWS,
    ParsedBox,
    json_values,
    parse_box_answer,
    smart_resize,
)

ID_KEYS = ("id", "answer", "object_id", "index", "final_id", "final_answer", "choice", "box_id", "object")
REASONING_KEYS = ("reasoning", "reason", "thought", "thoughts", "explanation", "rationale", "analysis")
PARSE_HOWS = ("json", "answer_line", "none")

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

ECHO_OPENING_CHARS = 40  # this many characters of the prompt's opening line, repeated, are an echo
ECHO_BLOCK_CHARS = 16  # each of two consecutive example lines, to count as a copied block
ECHO_TEXT_WORDS = 5  # an example line with this many words (besides numbers, JSON keys) carries example text

_FENCE = re.compile(r"```(?:json|JSON)?")
_INT = r"(-?\d+)(?![\d.]*\d)"
_ANSWER_LINE = re.compile(
    r"\b(?:final\s+)?answer\s*(?:is\b|[:=])\s*(?:object|box|id)?\s*(?:number\s*)?[#\[\(\"']*\s*"
    + _INT
    + r"|[\"']?\bid[\"']?\s*[:=]\s*[\"']?"
    + _INT
    + r"|\b(?:referred|target|chosen|selected)\s+(?:object|box)\s+is\s+(?:object\s+|box\s+)?(?:number\s+)?#?"
    + _INT,
    re.IGNORECASE,
)
_ONLY_NUMBER = re.compile(r"\s*(?:(?:object|box|id)\s*)?[#\[\(]?\s*(-?\d+)\s*[\]\)]?\s*\.?\s*", re.IGNORECASE)
_OBJECTS_LINE = re.compile(r"^\s*(?:final\s+)?(?:answer|objects)\s*:\s*(?P<body>.+)$", re.IGNORECASE)
_JSON_KEY = re.compile(r"\"[^\"]*\"\s*:")
_LABEL = re.compile(r"^[A-Za-z][A-Za-z ]{0,20}:\s*")  # "Answer: ", "Reasoning: " before an example's answer


@dataclass(frozen=True)
class ParsedId:
    """The outcome of reading an id: the 0-based index or an error type, and how it was read."""

    index: int | None
    error: str | None
    how: str  # "json", "answer_line" or "none"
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


def _body(text: str) -> str:
    """The reply without code fences, trailing whitespace and a final full stop."""
    return _FENCE.sub("", text).rstrip().rstrip(".").rstrip()


def _closing_json(body: str) -> tuple[Any, int] | None:
    """The JSON value that closes ``body`` (nothing but whitespace after it) and where it starts."""
    for value, start, end in reversed(json_values(body)):
        if not body[end:].strip():
            return value, start
    return None


def _last_line(body: str) -> str:
    lines = [line for line in body.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def _as_int(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str):
        match = re.fullmatch(r"\s*[\[\(#]?\s*(-?\d+)\s*[\]\)]?\s*", value)
        return int(match.group(1)) if match else None
    if isinstance(value, list) and len(value) == 1:
        return _as_int(value[0])
    return None


def _checked(index: int, n: int, how: str, reasoning: str | None) -> ParsedId:
    if 0 <= index < n:
        return ParsedId(index, None, how, reasoning)
    return ParsedId(None, ID_OUT_OF_RANGE, how, reasoning)


def _read_id(text: str | None) -> tuple[int | None, str, str | None, str | None]:
    """``(index, how, reasoning, answer_text)`` by the documented order; ``(None, "none", ...)`` if none."""
    if not text or not text.strip():
        return None, "none", None, None
    body = _body(text)
    closing = _closing_json(body)
    if closing is not None and isinstance(closing[0], dict):
        value, start = closing
        lowered = {str(k).lower(): v for k, v in value.items()}
        key = next((k for k in ID_KEYS if k in lowered), None)
        if key is not None:
            reasoning = next((str(lowered[k]) for k in REASONING_KEYS if lowered.get(k) is not None), None)
            before = body[:start].strip()
            if reasoning is None and before:
                reasoning = before
            return _as_int(lowered[key]), "json", reasoning, _last_line(body)
    line = _last_line(body)
    matches = list(_ANSWER_LINE.finditer(line))
    if matches:
        number = next(g for g in matches[-1].groups() if g is not None)
        reasoning = body[: body.rfind(line)].strip() + (" " + line[: matches[-1].start()].strip())
        return int(number), "answer_line", reasoning.strip() or None, line
    only = _ONLY_NUMBER.fullmatch(line)
    if only:
        return int(only.group(1)), "answer_line", body[: body.rfind(line)].strip() or None, line
    return None, "none", None, None


def _words(value: Any) -> str:
    return " ".join(value.lower().split()) if isinstance(value, str) else ""


def _json_objects(value: Any, limit: int) -> Objects | None:
    """The objects of an ``{"objects": [{"type", "attributes"}]}`` answer, or None for another value."""
    if not isinstance(value, dict) or not isinstance(value.get("objects"), list):
        return None
    found: Objects = []
    for item in value["objects"]:
        name = _words(item.get("type")) if isinstance(item, dict) else ""
        if not name or name in [n for n, _ in found]:
            continue
        attributes = item.get("attributes") if isinstance(item.get("attributes"), list) else []
        found.append((name, [a for a in (_words(v) for v in attributes) if a]))
    return found[:limit]


def _read_objects(text: str | None, limit: int) -> tuple[Objects, str]:
    """``(objects, how)`` of an extraction reply by the documented order."""
    if not text or not text.strip():
        return [], "none"
    body = _body(text)
    closing = _closing_json(body)
    if closing is not None:
        objects = _json_objects(closing[0], limit)
        if objects is not None:
            return objects, "json"
    match = _OBJECTS_LINE.match(_last_line(body))
    if match:
        pieces = [re.sub(r"^[\s\-\*\"'\[]+|[\s\"'\]\.]+$", "", p) for p in re.split(r"[,;]", match["body"])]
        pieces = [re.sub(r"^(?:the|a|an)\s+", "", p, flags=re.IGNORECASE) for p in pieces]
        if pieces and all(re.fullmatch(r"[A-Za-z][A-Za-z \-]*", p) and len(p.split()) <= 3 for p in pieces):
            names = list(dict.fromkeys(_words(p) for p in pieces))
            return [(name, []) for name in names][:limit], "answer_line"
    return [], "none"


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


def _is_answer(line: str) -> bool:
    return _read_id(line)[1] != "none" or _read_objects(line, 100)[1] != "none"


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
    """Whether ``reply`` repeats ``prompt`` (its opening, example block or an example's answer text)."""
    if not reply or not prompt:
        return False
    text = _squash(reply)
    parts = prompt_parts(prompt)
    if len(parts.opening) >= ECHO_OPENING_CHARS and parts.opening[:ECHO_OPENING_CHARS] in text:
        return True
    for first, second in zip(parts.examples, parts.examples[1:]):
        if min(len(first), len(second)) >= ECHO_BLOCK_CHARS and f"{first} {second}" in text:
            return True
    return any(_text_words(answer) >= ECHO_TEXT_WORDS and answer in text for answer in parts.example_answers)


def _echoes_an_example(objects: Objects, reply: str, parts: PromptParts) -> bool:
    """An example's answer with a text line of that example, or two or more of an example's types
    that the row's own command does not name."""
    text, own, types = _squash(reply), parts.own.lower(), [name for name, _ in objects]
    for answer, example_text in zip(parts.example_answers, parts.example_texts):
        example, how = _read_objects(answer, 100)
        if how == "none" or not example:
            continue
        if example == objects and any(_text_words(line) >= ECHO_TEXT_WORDS and line in text for line in example_text):
            return True
        if len(types) >= 2 and [name for name, _ in example] == types:
            if not any(re.search(rf"\b{re.escape(name)}", own) for name in types):
                return True
    return False


# -- the public readers ----------------------------------------------------------------------
def parse_id(text: str | None, n: int, prompt: str | None = None) -> ParsedId:
    """Read a 0-based candidate index from a model's reply (order and echo rules: module docstring)."""
    if is_echo(text, prompt):
        return ParsedId(None, ECHO, "none")
    index, how, reasoning, _ = _read_id(text)
    if how == "none":
        return ParsedId(None, PARSE_FAILURE, "none")
    if index is None:
        return ParsedId(None, PARSE_FAILURE, how, reasoning)
    return _checked(index, n, how, reasoning)


def parse_extraction(text: str | None, limit: int = 8, prompt: str | None = None) -> ParsedObjects:
    """The objects an extraction reply names, ``[(type, [attributes])]`` (order and echo rules: module docstring)."""
    if is_echo(text, prompt):
        return ParsedObjects([], ECHO, "none")
    objects, how = _read_objects(text, limit)
    if not objects:
        return ParsedObjects([], PARSE_FAILURE, how)
    if prompt and _echoes_an_example(objects, str(text), prompt_parts(prompt)):
        return ParsedObjects([], ECHO, how)
    return ParsedObjects(objects, None, how)
