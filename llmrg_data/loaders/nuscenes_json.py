"""One nuScenes JSON table decoded into typed records by msgspec.

    records, sha256 = read_table_file(path, SampleData)   # list of SampleData structs, table order

Each table type is a ``msgspec.Struct`` naming the fields kept (others are skipped while
parsing, never built); every field but ``token`` may be missing or null. Fields declared
``msgspec.Raw`` (the poses and box vectors of the two big tables) stay unparsed bytes until
:func:`decode_raw` turns the few records kept into numbers. Anything but a list of records with a
string ``token`` each is an InputError naming the file, and the record and field where it can.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import msgspec

from llmrg_data.errors import InputError

T = TypeVar("T", bound=msgspec.Struct)
_NULL = msgspec.Raw(b"null")
_KINDS = {str: "a string", int: "an integer", bool: "a boolean", float: "a number"}
_EXPECTED = {
    str | None: "a string",
    int | None: "an integer",
    bool | None: "a boolean",
    list[float] | None: "a list of numbers",
    list[list[float]] | None: "a list of lists of numbers",
}


def raw_field() -> Any:
    """The default of a ``msgspec.Raw`` field: JSON ``null`` when the record lacks it."""
    return _NULL


def read_table_file(path: Path, record_type: type[T]) -> tuple[list[T], str]:
    """The records of one JSON table as ``record_type`` structs and the sha256 of its bytes."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot be read ({error.strerror or error})") from None
    digest = hashlib.sha256(data).hexdigest()
    try:
        return msgspec.json.decode(data, type=list[record_type]), digest  # type: ignore[valid-type]  # a runtime type for msgspec
    except msgspec.ValidationError as error:
        raise _explain(path, data, record_type, error) from None
    except msgspec.DecodeError as error:
        raise InputError(path, f"not a readable JSON table ({error})") from None


def decode_raw(values: Sequence[msgspec.Raw], kind: Any = Any) -> list[Any]:
    """The JSON values of ``Raw`` fields, decoded in one call as ``kind`` (``None`` where a field
    was null); ``msgspec.ValidationError`` when one is not of that kind."""
    return msgspec.json.decode(b"[" + b",".join(values) + b"]", type=list[kind]) if values else []


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    return _KINDS.get(type(value), type(value).__name__)


def _explain(path: Path, data: bytes, record_type: type[msgspec.Struct], error: Exception) -> InputError:
    """The first problem of a table that failed typed decoding, found by reading it untyped."""
    try:
        payload = msgspec.json.decode(data)
    except msgspec.DecodeError as decode_error:
        return InputError(path, f"not a readable JSON table ({decode_error})")
    if not isinstance(payload, list):
        return InputError(path, f"expected a list of records, got {_kind(payload)}")
    fields = [f for f in msgspec.structs.fields(record_type) if f.type is not msgspec.Raw]
    for index, record in enumerate(payload):
        where = f"record {index}"
        if not isinstance(record, dict):
            return InputError(path, f"expected a list of records, got {_kind(record)} as a record", where)
        if not isinstance(record.get("token"), str):
            return InputError(path, "record has no token", where)
        for field in fields:
            value = record.get(field.encode_name)
            try:
                msgspec.convert(value, field.type)
            except msgspec.ValidationError:
                expected = _EXPECTED.get(field.type, str(field.type))
                return InputError(path, f"field {field.encode_name!r} holds {_kind(value)}, expected {expected}", where)
    return InputError(path, f"not a table of nuScenes records ({error})")
