"""The sample_annotation records of the frames read, kept as columns (numpy arrays and token lists).

    annotations = Annotations.from_struct(struct_array, path)   # the selected records, table order
    rows = annotations.by_sample[sample_token]                  # their row numbers, table order
    annotations.translation[rows], annotations.record(token)    # (n, 3) floats; one record as a dict

Tens of thousands of annotations are kept for ~10k frames; as columns they cost a few arrays
instead of a dict per record, and a frame's boxes are one fancy index.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from llmrg_data.errors import InputError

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
    def from_struct(cls, values: Any, path: Path) -> Annotations:
        """The columns of a pyarrow StructArray of annotation records; InputError for a malformed one."""
        import pyarrow.compute as pc

        names = {values.type.field(i).name for i in range(values.type.num_fields)}
        count = len(values)
        strings: dict[str, list[Any]] = {}
        for name in STRINGS:
            strings[name] = values.field(name).to_pylist() if name in names else [None] * count
        vectors = {}
        for name, length in VECTORS:
            column = values.field(name) if name in names else None
            good = np.zeros(count, dtype=bool)
            if column is not None and count:
                lengths = pc.fill_null(pc.list_value_length(column), -1).to_numpy(zero_copy_only=False)
                good = lengths == length
            if not good.all():
                bad = int(np.flatnonzero(~good)[0])
                raise InputError(path, f"{name} is not {length} numbers", f"sample_annotation {strings['token'][bad]}")
            flat = column.flatten() if count else None
            array = (
                np.zeros((0, length))
                if flat is None
                else np.asarray(flat.to_numpy(zero_copy_only=False), dtype=np.float64).reshape(count, length)
            )
            finite = np.isfinite(array).all(axis=1)
            if not finite.all():
                bad = int(np.flatnonzero(~finite)[0])
                raise InputError(path, f"{name} is not finite", f"sample_annotation {strings['token'][bad]}")
            vectors[name] = array
        result = cls(**strings, **vectors)  # type: ignore[arg-type]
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
