"""GGUF files for the transformers backend: found, checked, dequantized to float32 once and cached.

    folder = convert_gguf("/models/gemma-3-270m-q4_k_m.gguf")   # CACHE/gguf-<sha256[:16]>/

The cache is ``$LLMRG_DATA_MODEL_CACHE`` (default ``~/.cache/llmrg-data/models``); each
conversion is written under a temporary name and renamed, so a killed one leaves nothing.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, write_json_atomic
from methods.backends.hf_common import CONVERSION_INFO, EXTRA_HINT, MODEL_CACHE_ENV, _load_error, _require_models_extra


def model_cache_dir() -> Path:
    """Where GGUF conversions are kept: ``$LLMRG_DATA_MODEL_CACHE`` or ``~/.cache/llmrg-data/models``."""
    configured = os.environ.get(MODEL_CACHE_ENV)
    return Path(configured).expanduser() if configured else Path.home() / ".cache" / "llmrg-data" / "models"


def resolve_gguf(path: str | Path, gguf_file: str | None) -> Path:
    """The GGUF file meant by ``path`` (a folder) and ``gguf_file`` (a name in it, or a path), or ``path`` itself."""
    base = Path(path).expanduser()
    if gguf_file is None:
        candidate = base
    else:
        candidate = base / gguf_file if base.is_dir() else Path(gguf_file).expanduser()
        if not candidate.is_file() and Path(gguf_file).expanduser().is_file():
            candidate = Path(gguf_file).expanduser()
    if not candidate.is_file():
        raise InputError(candidate, "GGUF file not found (models are never downloaded: point at a local file)")
    with open(candidate, "rb") as handle:
        magic = handle.read(4)
    if magic != b"GGUF":
        raise InputError(candidate, f"not a GGUF file (starts with {magic!r}, expected b'GGUF')")
    return candidate


def convert_gguf(gguf_path: str | Path, cache_dir: str | Path | None = None) -> Path:
    """A Hugging Face folder (float32 safetensors + tokenizer) for a GGUF file, converted once and cached.

    The folder is ``CACHE/gguf-<sha256[:16]>``; it is written under a temporary name and renamed
    into place, so a killed conversion leaves nothing half-written and is simply redone.
    """
    gguf_path = resolve_gguf(gguf_path, None)
    torch, transformers = _require_models_extra(gguf_path)
    try:
        import gguf  # noqa: F401 - transformers reads GGUF files with it
    except ImportError:
        raise InputError(gguf_path, f"reading GGUF needs the gguf package: {EXTRA_HINT}") from None
    digest = sha256_file(gguf_path)
    root = Path(cache_dir).expanduser() if cache_dir is not None else model_cache_dir()
    final = root / f"gguf-{digest[:16]}"
    info_path = final / CONVERSION_INFO
    if info_path.is_file():
        try:
            if json.loads(info_path.read_text(encoding="utf-8")).get("sha256") == digest:
                return final
        except ValueError:
            pass
        raise InputError(final, "holds a conversion of another GGUF file: remove the folder and load again")
    from transformers import AutoModelForCausalLM, AutoTokenizer, GgufConfig

    root.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=root))
    started = time.perf_counter()
    try:
        folder, name = str(gguf_path.parent), gguf_path.name
        try:
            tokenizer = AutoTokenizer.from_pretrained(folder, gguf_file=name, local_files_only=True)
            model = AutoModelForCausalLM.from_pretrained(
                folder,
                gguf_file=name,
                local_files_only=True,
                dtype=torch.float32,
                quantization_config=GgufConfig(dequantize=True),
            )
        except (OSError, ValueError, KeyError, RuntimeError) as error:
            raise _load_error(gguf_path, "GGUF file", error) from None
        # Dequantized weights are plain tensors: drop the quantizer so save_pretrained writes them.
        model.hf_quantizer = None  # type: ignore[assignment]  # transformers types it without None, its "no quantizer"
        if hasattr(model.config, "quantization_config"):
            del model.config.quantization_config
        model.save_pretrained(work)
        tokenizer.save_pretrained(work)
        write_json_atomic(
            work / CONVERSION_INFO,
            {
                "source": str(gguf_path.resolve()),
                "sha256": digest,
                "architecture": model.config.model_type,
                "dtype": "float32",
                "transformers": transformers.__version__,
                "seconds": round(time.perf_counter() - started, 1),
            },
        )
        del model
        try:
            os.replace(work, final)
        except OSError:  # another process finished the same conversion first
            if not (final / CONVERSION_INFO).is_file():
                raise
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    return final
