"""One nuScenes JSON table as a pyarrow StructArray, parsed by pyarrow's JSON reader.

    values, sha256 = read_table_file(path, {"token": "str", "timestamp": "int"})   # only these fields

The table (a JSON array of records) is read as the one value of an object, ``{"r": [...]}``, so
pyarrow's reader takes it as one block (hence at most 2 GiB) and builds one column per declared
field, skipping the others. Anything but a list of records with a string ``token`` each is an
InputError naming the file (and the record or the field).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from llmrg_data.errors import InputError

MAX_TABLE_BYTES = 2**31 - 64  # pyarrow's JSON reader takes the whole array as one block (an int32 size)


def _arrow_schema(fields: dict[str, str]) -> Any:
    import pyarrow as pa

    kinds = {
        "str": pa.string(),
        "int": pa.int64(),
        "bool": pa.bool_(),
        "floats": pa.list_(pa.float64()),
        "matrix": pa.list_(pa.list_(pa.float64())),
    }
    return pa.schema([("r", pa.list_(pa.struct([(name, kinds[kind]) for name, kind in fields.items()])))])


def read_table_file(path: Path, fields: dict[str, str] | None = None) -> tuple[Any, str]:
    """One JSON table as a pyarrow StructArray (one entry per record, the ``fields`` given or all)
    and the sha256 of the bytes parsed; InputError for anything that is not a list of records with
    a string ``token`` each."""
    import pyarrow as pa
    import pyarrow.json as pa_json

    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise InputError(path, f"table of {size:,} bytes is larger than the 2 GiB this reader takes in one block")
    # The array becomes the value "r" of one object: one block for pyarrow's reader, read in place.
    buffer = bytearray(size + 6)
    buffer[:5] = b'{"r":'
    with path.open("rb") as file:
        file.readinto(memoryview(buffer)[5 : 5 + size])
    buffer[-1:] = b"}"
    digest = hashlib.sha256(memoryview(buffer)[5:-1]).hexdigest()

    def parse(buffer: bytearray, schema: Any) -> Any:
        options = pa_json.ParseOptions(
            newlines_in_values=True,
            explicit_schema=schema,
            unexpected_field_behavior="ignore" if schema is not None else "infer",
        )
        return pa_json.read_json(
            pa.BufferReader(pa.py_buffer(buffer)),
            read_options=pa_json.ReadOptions(block_size=len(buffer)),
            parse_options=options,
        )

    try:
        table = parse(buffer, None if fields is None else _arrow_schema(fields))
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as error:
        if fields is None:
            raise InputError(path, f"not a readable JSON table ({str(error).splitlines()[0]})") from None
        values = read_table_file(path)[0]  # as written, to say what differs from the fields expected
        for name, kind in fields.items():
            if values.type.get_field_index(name) >= 0:
                found = values.type.field(name).type
                expected = _arrow_schema({name: kind}).field("r").type.value_type.field(name).type
                if (
                    found != expected
                    and not pa.types.is_null(found)
                    and not (pa.types.is_integer(found) and kind == "floats")
                ):
                    raise InputError(path, f"field {name!r} holds {found} values, expected {expected}") from None
        raise InputError(path, f"not a readable JSON table ({str(error).splitlines()[0]})") from None
    del buffer
    column = table.column("r")
    kind = column.type
    if not pa.types.is_list(kind):
        name = "object" if pa.types.is_struct(kind) else str(kind)
        raise InputError(path, f"expected a list of records, got {name}")
    values = column.chunk(0).values if column.num_chunks else pa.array([], pa.struct([]))
    if pa.types.is_null(values.type) and len(values) == 0:
        return pa.array([], pa.struct([("token", pa.string())])), digest
    if not pa.types.is_struct(values.type):
        raise InputError(path, f"expected a list of records, got a list of {values.type}")
    if values.null_count:
        first = int(np.flatnonzero(values.is_null().to_numpy(zero_copy_only=False))[0])
        raise InputError(path, "record is not an object", f"record {first}")
    if values.type.get_field_index("token") < 0 or not pa.types.is_string(values.type.field("token").type):
        raise InputError(path, "record has no token", "record 0")
    tokens = values.field("token")
    if tokens.null_count:
        first = int(np.flatnonzero(tokens.is_null().to_numpy(zero_copy_only=False))[0])
        raise InputError(path, "record has no token", f"record {first}")
    return values, digest
