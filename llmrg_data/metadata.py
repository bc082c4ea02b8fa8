"""The provenance record a prepared Parquet file carries (key ``llmrg_data`` of its metadata).

    read_metadata("prepared/talk2car/val.parquet")   # {"schema_version", "dataset", "split", "sources", ...}

A leaf module: the schema writes the record, and the taxonomy reads a file's default vocabulary
from it, without importing each other.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

METADATA_KEY = b"llmrg_data"


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The provenance record of a prepared Parquet file (empty dict if it has none)."""
    import pyarrow.parquet as pq

    return provenance_in(pq.read_schema(path).metadata)


def provenance_in(metadata: Mapping[bytes, bytes] | None) -> dict[str, Any]:
    """The provenance record in a Parquet file's key-value metadata (empty dict if none);
    ValueError when it is not valid JSON."""
    raw = (metadata or {}).get(METADATA_KEY)
    return json.loads(raw) if raw else {}
