"""Stage (D) of LLM-RG and the id question of the other model methods: read the id a model answered.

    prediction = choose_from_reply(method, row, candidates, reply, conversation)   # one row
    predictions = ask_ids(method, "llm", rows, chosen, asked, conversations)       # ask, then read each

The reply is read by :func:`methods.parsing.read_id`; an unreadable id or a failed call gets its error
type and the run's declared fallback, and the row records how the answer was read, how the reply ended
and the candidates the model saw.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

from methods.backends.base import BackendError, reply_evidence
from methods.base import Method, call_error, conversation_text
from methods.parsing import read_id
from methods.records import NO_CANDIDATES, NO_REPLY, NOT_ASKED, Prediction, StageFailure


def choose_from_reply(
    method: Method,
    row: Mapping[str, Any],
    candidates: Sequence[Mapping[str, Any]],
    reply: str | BackendError,
    conversation: Sequence[Mapping[str, Any]] | None = None,
    *,
    reader: str = "strict",
    bare_number: bool = False,
) -> Prediction:
    """The prediction for a model's id answer over ``candidates``: read from the reply only
    (:func:`methods.parsing.read_id` by ``reader``, ``strict`` or ``official_first_int``;
    ``bare_number`` where the prompt asks for the bare index; ``conversation``, the messages the
    model answered, lets it tell an echo from an answer). A backend error or an unreadable id gets
    its error type and the declared fallback; the row records how the answer was read, how the
    reply ended and what the model saw."""
    prompt = conversation_text(conversation) if conversation is not None else None
    if isinstance(reply, BackendError):
        prediction = method.choose(row, candidates, None, error=call_error(reply), raw_output=str(reply))
        prediction.parse = NO_REPLY
    else:
        parsed = read_id(reply, len(candidates), prompt, reader=reader, bare_number=bare_number)
        pick = candidates[parsed.index] if parsed.index is not None else None
        prediction = method.choose(
            row, candidates, pick, error=parsed.error, raw_output=str(reply), reasoning=parsed.reasoning
        )
        prediction.parse = parsed.how
        prediction.add_evidence(reply_evidence(reply))
    prediction.shown = shown(candidates)
    if prompt is not None:
        prediction.prompt_sha256 = hashlib.sha256(prompt.encode("utf-8")).hexdigest()
    return prediction


def ask_ids(
    method: Method,
    role: str,
    rows: Sequence[Mapping[str, Any]],
    chosen: Sequence[Sequence[Mapping[str, Any]]],
    asked: Sequence[int],
    conversations: Sequence[Any],
    failed: Mapping[int, StageFailure] | None = None,
    json_schema: dict[str, Any] | None = None,
    extractions: Sequence[Any] = (),
    reader: str = "strict",
    bare_number: bool = False,
) -> list[Prediction]:
    """Send ``role`` the id question of each row in ``asked`` (``conversations``, in that order;
    ``max_tokens`` option) and read each answer over the row's ``chosen`` candidates: one
    prediction per row, ``no_candidates`` where a row has none, and for a row in ``failed``
    (an earlier stage's :class:`StageFailure`) that failure. ``json_schema`` only for prompts
    that ask for the answer alone (``methods.parsing.ID_SCHEMA``); a prompt that asks the model
    to reason first is sent without one, so the reasoning stays outside the JSON.
    ``extractions`` (one :class:`methods.stages.extract.Extraction` per row, when the candidates
    are detections): each row records the categories extracted, and a row the detector found
    nothing for records how the extraction was read and its prompt's hash. ``reader`` and
    ``bare_number``: how each reply is read (:func:`choose_from_reply`)."""
    replies = method.context.chat(role, conversations, json_schema=json_schema, max_tokens=method.opts["max_tokens"])
    answers = dict(zip(asked, replies))
    asked_conversations = dict(zip(asked, conversations))
    predictions = []
    for i, row in enumerate(rows):
        if failed and i in failed:
            prediction = method.choose_failed(row, chosen[i], failed[i])
        elif chosen[i]:
            prediction = choose_from_reply(
                method, row, chosen[i], answers[i], asked_conversations[i], reader=reader, bare_number=bare_number
            )
        else:
            prediction = Prediction(row["sample_id"], None, error=NO_CANDIDATES, parse=NOT_ASKED)
        if extractions:
            extractions[i].record(prediction, detected_nothing=not chosen[i])
        predictions.append(prediction)
    return predictions


def shown(candidates: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The candidates a model was shown, as the row records them: ``{"id", "box"}`` in order."""
    return [
        {"id": None if c.get("id") is None else str(c["id"]), "box": [round(float(v), 2) for v in c["box"]]}
        for c in candidates
    ]
