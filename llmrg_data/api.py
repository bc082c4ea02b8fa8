"""Notebook-facing loading of prepared splits."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa


def resolve_split_path(path_or_dir: str | Path, split: str | None = None, dataset: str | None = None) -> Path:
    """Find the Parquet file for ``split``: a file itself, ``DIR/{split}.parquet`` or ``DIR/*/{split}.parquet``."""
    path = Path(path_or_dir)
    if path.is_file():
        if split is not None or dataset is not None:
            _check_named_split(path, split, dataset)
        return path
    if not path.exists():
        raise InputError(path, "not found")
    if not path.is_dir():
        raise InputError(path, "is not a regular file or a folder: expected a prepared .parquet file")
    if split is None:
        found = sorted(
            str(p.relative_to(path).with_suffix("")) for p in [*path.glob("*.parquet"), *path.glob("*/*.parquet")]
        )
        listing = f" (found: {', '.join(found)})" if found else " (it holds no prepared .parquet files)"
        raise InputError(path, f"is a folder: pass split= to choose the split{listing}")
    direct = path / f"{split}.parquet"
    if direct.is_file():
        return direct
    pattern = f"{dataset}/{split}.parquet" if dataset else f"*/{split}.parquet"
    matches = sorted(path.glob(pattern))
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise InputError(path, f"no {split}.parquet in this folder or its dataset folders")
    names = ", ".join(str(m.parent.name) for m in matches)
    raise InputError(path, f"{split}.parquet exists for several datasets ({names}): pass dataset=")


def _check_named_split(path: Path, split: str | None, dataset: str | None) -> None:
    """A file given with a split (or dataset) name must be that split: the name is never ignored."""
    import pyarrow.parquet as pq

    from llmrg_data.schema import provenance_in

    try:
        meta = provenance_in(pq.read_metadata(path).metadata)
    except Exception:  # noqa: BLE001 (unreadable: reading the file itself reports it)
        return
    for what, asked, verb in (("split", split, "is"), ("dataset", dataset, "is from")):
        held = meta.get(what)
        if asked is not None and held is not None and str(held) != asked:
            raise InputError(
                path,
                f"{verb} the {str(held)!r} {what}, not the {asked!r} {what} asked for: "
                f"give that {what}'s file, or the prepare folder",
            )


def load_table(path_or_dir: str | Path, split: str | None = None, dataset: str | None = None) -> pa.Table:
    """The prepared split as a typed pyarrow Table (validated, metadata kept)."""
    from llmrg_data.schema import read_table

    table, _ = read_table(resolve_split_path(path_or_dir, split, dataset))
    return table


def to_pandas(table: pa.Table) -> pd.DataFrame:
    """``table`` as a DataFrame whose integer and boolean columns stay integer and boolean with nulls.

    Plain ``to_pandas`` turns an integer column holding a null (or only nulls, like ``timestamp``
    outside nuScenes) into float64; here they become pandas' nullable ``Int32``/``Int64``/``boolean``.
    """
    import pandas as pd
    import pyarrow as pa

    nullable = {
        pa.int8(): pd.Int8Dtype(),
        pa.int16(): pd.Int16Dtype(),
        pa.int32(): pd.Int32Dtype(),
        pa.int64(): pd.Int64Dtype(),
        pa.uint8(): pd.UInt8Dtype(),
        pa.uint16(): pd.UInt16Dtype(),
        pa.uint32(): pd.UInt32Dtype(),
        pa.uint64(): pd.UInt64Dtype(),
        pa.bool_(): pd.BooleanDtype(),
    }
    return table.to_pandas(types_mapper=nullable.get)


def load(path_or_dataset: Any, split: str | None = None, dataset: str | None = None) -> pd.DataFrame:
    """The rows of a prepared split as a pandas DataFrame (integer columns nullable integers, see :func:`to_pandas`).

    ``path_or_dataset`` is a Parquet file, a prepare output folder (with ``split``), or a
    Hugging Face ``datasets.Dataset``/``DatasetDict`` loaded from such files.
    """
    if hasattr(path_or_dataset, "keys") and split is not None and hasattr(path_or_dataset[split], "to_pandas"):
        path_or_dataset = path_or_dataset[split]
    if hasattr(path_or_dataset, "to_pandas"):  # datasets.Dataset: its Arrow table, with the same dtypes
        return to_pandas(path_or_dataset.with_format("arrow")[:])
    return to_pandas(load_table(path_or_dataset, split, dataset))
