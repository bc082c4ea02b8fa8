"""Small file helpers: sha256, atomic writes (temporary file, then rename), the run-metadata sidecar path."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Union

from llmrg_data.errors import InputError

# A JSON document as Python values (lists and dicts inside; read-only types, so a list[str] is one):
# the type of the results the toolkit writes, such as the scorer's report.
JSONValue = Union[None, bool, int, float, str, Sequence["JSONValue"], Mapping[str, "JSONValue"]]
JSONObject = dict[str, JSONValue]


def sha256_file(path: str | Path, chunk_size: int = 8 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_size):
            digest.update(chunk)
    return digest.hexdigest()


def sidecar_path(path: str | Path) -> Path:
    """The run-metadata sidecar of a predictions file: the last suffix replaced by ``.meta.json``
    (``preds`` -> ``preds.meta.json``)."""
    path = Path(path)
    return path.with_suffix(".meta.json") if path.suffix else path.with_name(path.name + ".meta.json")


def read_sidecar(predictions: str | Path, advice: str = "") -> dict[str, Any] | None:
    """The run metadata beside a predictions file (:func:`sidecar_path`) as a dict, or None where there is none.

    One reader for the runner, the scorer and the leaderboard: a sidecar that cannot be read, is not
    valid JSON or is not a JSON object is an InputError naming it, its message ending in ``advice``
    where one is given (what the caller's user can do about it)."""
    side = sidecar_path(predictions)
    if not side.is_file():
        return None
    suffix = f": {advice}" if advice else ""
    try:
        payload = json.loads(side.read_bytes())  # (bytes: a UTF-8 byte order mark is read past)
    except OSError as error:
        raise InputError(side, f"run metadata cannot be read ({error.strerror or error}){suffix}") from None
    except ValueError as error:  # json.JSONDecodeError, or UnicodeDecodeError for bytes that are not text
        where = f"line {error.lineno} column {error.colno}" if isinstance(error, json.JSONDecodeError) else "encoding"
        raise InputError(side, f"run metadata is not valid JSON ({where}){suffix}") from None
    if not isinstance(payload, dict):
        raise InputError(side, f"run metadata must be a JSON object, got {type(payload).__name__}{suffix}")
    return payload


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(final_path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``final_path``; rename it into place only on success.

    On any exception the temporary file is removed, so a reader never sees a half-written file.
    """
    final_path = Path(final_path)
    if final_path.is_dir():
        raise InputError(final_path, "is a folder; expected the path of a file to write")
    try:
        final_path.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocking = next((p for p in final_path.parents if p.exists() and not p.is_dir()), final_path.parent)
        raise InputError(blocking, "is a file, not a folder to write into") from None
    except OSError as error:  # a read-only file system, no permission
        raise InputError(final_path, f"cannot be written ({error.strerror or error})") from None
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{final_path.name}.", suffix=".tmp", dir=final_path.parent)
    except OSError as error:  # /proc, a read-only file system, no permission
        raise InputError(final_path, f"cannot be written ({error.strerror or error})") from None
    os.close(fd)
    tmp_path = Path(tmp_name)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; a finished file gets the usual modes
    try:
        yield tmp_path
        try:
            os.replace(tmp_path, final_path)
        except OSError as error:
            raise InputError(final_path, f"cannot be written ({error.strerror or error})") from None
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json_atomic(path: str | Path, payload: Any, indent: int | None = 2) -> None:
    """Write ``payload`` as JSON to ``path`` atomically."""
    write_text_atomic(path, json.dumps(payload, indent=indent, sort_keys=False, ensure_ascii=False) + "\n")


def check_output_path(path: str | Path | None, what: str) -> None:
    """Fail early (before any work) when an output path cannot be written: a folder, or a parent that is a file."""
    if path is None:
        return
    target = Path(path)
    if target.is_dir():
        raise InputError(target, f"is a directory; {what} needs a file path")
    parent = target.parent if str(target.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise InputError(parent, f"is not a folder (for {what})")


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except OSError:
        return False


def check_outputs_apart(outputs: Mapping[str, str | Path | None], inputs: Sequence[tuple[str, str | Path]]) -> None:
    """Fail early when an output path is one of the input files (``--json PRED.jsonl`` would
    replace the predictions with the result) or two outputs are one file (one would be lost).

    ``outputs``: option name -> path or None; ``inputs``: (what the file is, path) pairs.
    """
    given = {name: Path(path) for name, path in outputs.items() if path is not None}
    for name, path in given.items():
        for what, source in inputs:
            if _same_file(path, Path(source)):
                raise InputError(path, f"is the {what}: {name} would overwrite it; choose another path")
    names = list(given)
    for i, first in enumerate(names):
        for second in names[i + 1 :]:
            if _same_file(given[first], given[second]):
                raise InputError(given[first], f"is given as both {first} and {second}; choose two paths")
