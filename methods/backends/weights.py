"""A content hash of a local model's weights, so two checkpoints in same-named folders stay apart.

    weights_sha256("/models/Qwen2-VL-2B-Instruct")   # sha256 over every weight file's sha256
    weights_sha256("/models/gemma.gguf")             # the GGUF file's sha256
    revision_of("/hub/models--x--y/snapshots/0a1b2c")  # "0a1b2c" (a Hugging Face hub snapshot)

Each file's sha256 is remembered by (path, size, mtime) in ``weights-sha256.json`` under the
model cache (``$LLMRG_DATA_MODEL_CACHE``), so a 15 GB checkpoint is read once, not per run.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from llmrg_data.fileio import sha256_file, write_json_atomic

WEIGHT_SUFFIXES = (".safetensors", ".bin", ".pt", ".pth", ".gguf")
MEMO_NAME = "weights-sha256.json"


def _memo_path() -> Path:
    from methods.backends.gguf import model_cache_dir

    return model_cache_dir() / MEMO_NAME


def file_sha256(path: Path) -> str:
    """The sha256 of one file, from the memo when its size and mtime are unchanged."""
    path = path.resolve()
    stat = path.stat()
    memo_path = _memo_path()
    try:
        memo = json.loads(memo_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        memo = {}
    entry = memo.get(str(path)) if isinstance(memo, dict) else None
    if isinstance(entry, dict) and entry.get("size") == stat.st_size and entry.get("mtime_ns") == stat.st_mtime_ns:
        return str(entry["sha256"])
    digest = sha256_file(path)
    memo = memo if isinstance(memo, dict) else {}
    memo[str(path)] = {"size": stat.st_size, "mtime_ns": stat.st_mtime_ns, "sha256": digest}
    try:
        memo_path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(memo_path, memo)
    except OSError:  # a read-only cache: the hash is still right, only not remembered
        pass
    return digest


def weights_sha256(path: str | Path) -> str | None:
    """A file's sha256, or for a folder the sha256 over ``name  sha256`` of each weight file (None if none)."""
    path = Path(path).expanduser()
    if path.is_file():
        return file_sha256(path)
    if not path.is_dir():
        return None
    files = sorted(p for p in path.iterdir() if p.is_file() and p.name.endswith(WEIGHT_SUFFIXES))
    if not files:
        return None
    lines = "".join(f"{p.name}  {file_sha256(p)}\n" for p in files)
    return hashlib.sha256(lines.encode()).hexdigest()


def revision_of(path: str | Path) -> str | None:
    """The hub commit of a snapshot folder (``.../snapshots/<commit>``), else None."""
    folder = Path(path).expanduser().resolve()
    if folder.is_file():
        folder = folder.parent
    return folder.name if folder.parent.name == "snapshots" else None
