"""What the transformers backends share: the lazy import of the [models] extra, dtype and device
checks, local folder checks and one-line load errors (nothing is ever downloaded)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError

MODEL_CACHE_ENV = "LLMRG_DATA_MODEL_CACHE"
DTYPES = {
    "float32": "float32",
    "fp32": "float32",
    "float16": "float16",
    "fp16": "float16",
    "half": "float16",
    "bfloat16": "bfloat16",
    "bf16": "bfloat16",
}
CONVERSION_INFO = "llmrg_gguf.json"
EXTRA_HINT = "install the [models] extra: pip install 'llmrg-data[models]' (see docs/models.md)"


def _require_models_extra(path: str | Path | None) -> tuple[Any, Any]:
    """``(torch, transformers)``, or a one-line InputError saying which package is missing."""
    try:
        import torch
        import transformers
    except ImportError as error:
        raise InputError(path, f"backend 'hf' needs torch and transformers ({error}): {EXTRA_HINT}") from None
    return torch, transformers


def _torch_dtype(torch: Any, dtype: str, device: str) -> Any:
    """The torch dtype for the ``dtype`` option; ``auto`` is float32 on CPU and the checkpoint's own elsewhere."""
    key = str(dtype).lower()
    if key == "auto":
        return torch.float32 if device == "cpu" else "auto"
    if key not in DTYPES:
        raise InputError(None, f"dtype must be auto or one of {', '.join(sorted(set(DTYPES.values())))}, got {dtype!r}")
    return getattr(torch, DTYPES[key])


def _check_device(torch: Any, device: str) -> str:
    """``device`` normalised; an InputError when torch cannot use it."""
    device = str(device).strip().lower()
    try:
        parsed = torch.device(device)
    except (RuntimeError, ValueError):
        raise InputError(None, f"device must be cpu, cuda, cuda:N or mps, got {device!r}") from None
    if parsed.type == "cuda" and not torch.cuda.is_available():
        raise InputError(None, f"device {device!r} requested but torch {torch.__version__} sees no CUDA device")
    if parsed.type == "mps" and not torch.backends.mps.is_available():
        raise InputError(None, f"device {device!r} requested but MPS is not available")
    return device


def _model_folder(path: str | Path) -> Path:
    """The local model folder ``path``, or an InputError (models are never downloaded)."""
    folder = Path(path).expanduser()
    if not folder.exists():
        raise InputError(folder, "model folder not found (models are never downloaded: point at a local folder)")
    if not folder.is_dir():
        raise InputError(folder, "not a folder (give a model folder, or a .gguf file with gguf_file)")
    if not (folder / "config.json").is_file():
        raise InputError(folder, "has no config.json: not a Hugging Face model folder (save_pretrained layout)")
    return folder


AUTO_CLASSES = {
    "llm": ("MODEL_FOR_CAUSAL_LM_MAPPING_NAMES", "AutoModelForCausalLM"),
    "vlm": ("MODEL_FOR_IMAGE_TEXT_TO_TEXT_MAPPING_NAMES", "AutoModelForImageTextToText"),
    "detector": ("MODEL_FOR_ZERO_SHOT_OBJECT_DETECTION_MAPPING_NAMES", "AutoModelForZeroShotObjectDetection"),
}


def _check_architecture(folder: Path, role: str) -> str | None:
    """The folder's ``model_type``; an InputError when the Auto class for ``role`` cannot load it."""
    from transformers.models.auto import modeling_auto

    model_type = _read_model_type(folder)
    mapping_name, auto_name = AUTO_CLASSES[role]
    known = getattr(modeling_auto, mapping_name, {})
    if model_type is None:
        raise InputError(folder / "config.json", "has no model_type: not a transformers model config")
    if model_type not in known:
        raise InputError(
            folder,
            f"model_type {model_type!r} cannot be loaded by {auto_name} (as {role}; "
            f"transformers knows {len(known)} such types, e.g. {', '.join(sorted(known)[:4])})",
        )
    return model_type


def _read_model_type(folder: Path) -> str | None:
    try:
        config = json.loads((folder / "config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return config.get("model_type") if isinstance(config, dict) else None


def _load_error(folder: Path, what: str, error: BaseException) -> InputError:
    first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    if isinstance(error, ImportError) and "torchvision" in str(error).lower():
        return InputError(
            folder,
            f"cannot load the {what}: its transformers processor needs torchvision; install the torch and "
            "torchvision pair for your machine (docs/models.md)",
        )
    return InputError(folder, f"cannot load the {what}: {first}")
