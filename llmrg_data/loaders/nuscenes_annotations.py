"""The sample_annotation records of the frames read, kept as columns (numpy arrays and token lists).

    annotations = Annotations.from_records(kept, path)          # the kept records, table order
    rows = annotations.by_sample[sample_token]                  # their row numbers, table order
    annotations.translation[rows], annotations.record(token)    # (n, 3) floats; one record as a dict

Tens of thousands of annotations are kept for ~10k frames; as columns they cost a few arrays
instead of a dict per record, and a frame's boxes are one fancy index.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt

from llmrg_data.errors import InputError
from llmrg_data.loaders.nuscenes_json import decode_raw

VECTORS = (("translation", 3), ("size", 3), ("rotation", 4))
STRINGS = ("token", "sample_token", "instance_token", "visibility_token")


@dataclass
class Annotations:
    """Columns of the selected sample_annotation records (row ``i`` of each is one record)."""

    token: list[str]
    sample_token: list[str]
    instance_token: list[Any]
    visibility_token: list[Any]
    translation: npt.NDArray[np.float64]
    size: npt.NDArray[np.float64]
    rotation: npt.NDArray[np.float64]
    category_name: list[str] = field(default_factory=list)
    visibility_level: list[str | None] = field(default_factory=list)
    by_sample: dict[str, npt.NDArray[np.int64]] = field(default_factory=dict)
    row_of: dict[str, int] = field(default_factory=dict)

    @classmethod
    def from_records(cls, records: Sequence[Any], path: Path) -> Annotations:
        """The columns of the kept sample_annotation records (structs with raw JSON vectors);
        InputError naming the first malformed one."""
        strings = {name: [getattr(record, name) for record in records] for name in STRINGS}
        vectors = {}
        for name, length in VECTORS:
            if not records:
                vectors[name] = np.zeros((0, length))
                continue
            raw = [getattr(record, name) for record in records]
            try:  # (decoded as tuples of `length` floats: about 4x faster than lists, and their length checked)
                kind: Any = tuple[(float,) * length]  # type: ignore[misc]  # a runtime type for msgspec: `length` floats
                array = np.array(decode_raw(raw, kind), dtype=np.float64)
            except msgspec.ValidationError:  # not `length` numbers somewhere: name the first such record
                bad = next((row for row, value in enumerate(decode_raw(raw)) if not _numbers(value, length)), 0)
                raise InputError(
                    path, f"{name} is not {length} numbers", f"sample_annotation {strings['token'][bad]}"
                ) from None
            finite = np.isfinite(array).all(axis=1)
            if not finite.all():
                bad = int(np.flatnonzero(~finite)[0])
                raise InputError(path, f"{name} is not finite", f"sample_annotation {strings['token'][bad]}")
            vectors[name] = array
        result = cls(**strings, **vectors)  # type: ignore[arg-type]  # columns by field name: mypy cannot match ** dicts
        rows: dict[str, list[int]] = {}
        for row, sample in enumerate(result.sample_token):
            rows.setdefault(sample, []).append(row)
        result.by_sample = {sample: np.array(r, dtype=np.int64) for sample, r in rows.items()}
        result.row_of = {token: row for row, token in enumerate(result.token)}
        return result

    def record(self, token: str) -> dict[str, Any]:
        """One annotation as the devkit's dict (the fields kept here); KeyError when it was not read."""
        row = self.row_of[token]
        return {
            "token": token,
            "sample_token": self.sample_token[row],
            "instance_token": self.instance_token[row],
            "visibility_token": self.visibility_token[row],
            "translation": self.translation[row].tolist(),
            "size": self.size[row].tolist(),
            "rotation": self.rotation[row].tolist(),
            "category_name": self.category_name[row] if self.category_name else None,
        }


def _numbers(value: Any, length: int) -> bool:
    """True for a list of ``length`` numbers (booleans are not numbers)."""
    return (
        isinstance(value, list)
        and len(value) == length
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )
