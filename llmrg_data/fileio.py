"""Small file helpers: sha256, atomic writes (temporary file, then rename)."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    from concurrent.futures import Future


def sha256_file(path: str | Path, chunk_size: int = 8 << 20) -> str:
    """Hex sha256 of a file's bytes (the result of :func:`start_sha256` when it hashed this
    file, unchanged since: same device, inode, size and modification time)."""
    key = _file_identity(path)
    with _STARTED_LOCK:
        started = _STARTED.pop(key, None) if key is not None else None
    if started is not None:
        return started.result()
    return _sha256(path, chunk_size)


def _sha256(path: str | Path, chunk_size: int = 8 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_size):
            digest.update(
                chunk
            )  # (hashlib releases the GIL; in 8 MB chunks, a thread beside a busy one takes it back rarely)
    return digest.hexdigest()


_STARTED: dict[tuple[int, int, int, int], Future[str]] = {}
_STARTED_LOCK = threading.Lock()


def _file_identity(path: str | Path) -> tuple[int, int, int, int] | None:
    try:
        info = os.stat(path)
    except (OSError, ValueError):
        return None
    if not stat.S_ISREG(info.st_mode):
        return None
    return (info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns)


def start_sha256(paths: Iterable[str | Path | None]) -> list[tuple[int, int, int, int]]:
    """Start hashing the regular files among ``paths`` on a background thread, for a later
    :func:`sha256_file` of the same file to pick up (the CLI starts this before numpy and
    pyarrow are imported, on the core the imports leave idle). A file that changed since is
    hashed again; an error is raised by that later call, as it would have been. Returns the
    identities (device, inode, size, modification time) of the files."""
    from concurrent.futures import Future

    jobs: list[tuple[Path, Future[str]]] = []
    keys: list[tuple[int, int, int, int]] = []
    with _STARTED_LOCK:
        for path in paths:
            key = _file_identity(path) if path is not None else None
            if key is None:
                continue
            keys.append(key)
            if key not in _STARTED:
                _STARTED[key] = future = Future()
                jobs.append((Path(path), future))  # type: ignore[arg-type]
    if not jobs:
        return keys

    def work() -> None:
        for path, future in jobs:
            try:
                future.set_result(_sha256(path))
            except BaseException as error:  # handed to the caller of sha256_file
                future.set_exception(error)

    threading.Thread(target=work, name="llmrg-sha256", daemon=True).start()
    return keys


@contextlib.contextmanager
def hashing_ahead(paths: Iterable[str | Path | None]) -> Iterator[None]:
    """:func:`start_sha256` for the length of a block; at its end the hashes of these files that
    no :func:`sha256_file` picked up are dropped (a failed command leaves none behind, so a file
    made later with the same inode, size and time in a long-lived process is never mistaken for it)."""
    keys = start_sha256(paths)
    try:
        yield
    finally:
        with _STARTED_LOCK:
            for key in keys:
                _STARTED.pop(key, None)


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


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except OSError:
        return False


def check_outputs_apart(outputs: dict[str, str | Path | None], inputs: list[tuple[str, str | Path]]) -> None:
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
