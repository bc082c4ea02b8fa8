"""Hugging Face transformers backends, loaded from local folders only (the ``[models]`` extra).

    from methods.backends.hf import load_chat_model, load_detector

    llm = load_chat_model("/models/Qwen2.5-7B-Instruct", device="cuda")           # AutoModelForCausalLM
    llm = load_chat_model("/models", gguf_file="gemma-3-270m-q4_k_m.gguf")        # GGUF, converted once
    vlm = load_chat_model("/models/Qwen2-VL-2B-Instruct", kind="vlm")             # AutoModelForImageTextToText
    replies = vlm.chat_many([[{"role": "user", "content": [
        {"type": "image", "image": pil_image}, {"type": "text", "text": "Describe the car."}]}]])
    dino = load_detector("/models/grounding-dino-tiny", box_threshold=0.35, text_threshold=0.25)
    dino.detect(pil_image, ["car", "traffic light"])     # list[Detection], xywh pixels, best first

Nothing is ever downloaded: every ``from_pretrained`` runs with ``local_files_only=True``, and a
path that is not a local folder (or GGUF file) is a one-line :class:`InputError`. torch and
transformers are imported inside the loaders, so importing this module costs nothing and
preparing or scoring never pulls them in.

Generation is greedy (``do_sample=False``, the temperature-0 contract) and batched: a batch of
``batch_size`` conversations, sorted by prompt length to limit padding, is left-padded and
generated at once. ``json_schema`` is accepted for the protocol but not enforced (transformers has
no constrained decoding); the prompts ask for JSON and the answer parser reads plain text too.

GGUF files (``gguf_file=``, needs ``gguf``) are dequantized to float32 once and saved, keyed by
the file's sha256, under ``$LLMRG_DATA_MODEL_CACHE`` (default ``~/.cache/llmrg-data/models``), so
later loads read safetensors in about a second instead of converting for a minute. A GGUF carries
no chat template: give ``chat_template=`` (a Jinja string, a file, or ``"gemma"``), or the
built-in one for the model's family (Gemma) is used.

Grounding DINO: the labels are lower-cased and joined as ``"car. traffic light."``; a query box is
kept when its best token probability exceeds ``box_threshold`` (Grounding DINO's box score), and
it is labelled with the requested label whose tokens score highest among those above
``text_threshold`` (no such token: the box is dropped). Boxes are clipped to the image.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, write_json_atomic
from methods.backends.base import Detection, Message
from methods.backends.templates import (  # noqa: F401 - re-exported
    BUILTIN_TEMPLATES,
    FAMILY_TEMPLATES,
    GEMMA_CHAT_TEMPLATE,
    chat_template_source,
    resolve_chat_template,
)

MODEL_CACHE_ENV = "LLMRG_DATA_MODEL_CACHE"
KINDS = ("llm", "vlm")
DTYPES = {
    "float32": "float32",
    "fp32": "float32",
    "float16": "float16",
    "fp16": "float16",
    "half": "float16",
    "bfloat16": "bfloat16",
    "bf16": "bfloat16",
}
# Tokens that end an assistant turn in common chat formats; those a tokenizer has are stop tokens.
END_OF_TURN_TOKENS = ("<end_of_turn>", "<|im_end|>", "<|eot_id|>", "<|end|>", "<|endoftext|>")
CONVERSION_INFO = "llmrg_gguf.json"
EXTRA_HINT = "install the [models] extra: pip install 'llmrg-data[models]' (see docs/models.md)"


# -- shared helpers ----------------------------------------------------------------------------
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


# -- GGUF ------------------------------------------------------------------------------------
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
        model.hf_quantizer = None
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


# -- messages --------------------------------------------------------------------------------
def _text_only(messages: Sequence[Message], name: str) -> list[dict[str, str]]:
    """Messages with string content (text parts joined); an error for image parts."""
    converted = []
    for message in messages:
        content = message.get("content")
        if isinstance(content, list):
            texts = []
            for part in content:
                if part.get("type") == "image":
                    raise ValueError(f"{name} is a text-only LLM (kind='llm'): image parts need a VLM (kind='vlm')")
                if part.get("type") == "text":
                    texts.append(str(part.get("text", "")))
            content = "\n".join(texts)
        converted.append({"role": str(message["role"]), "content": "" if content is None else str(content)})
    return converted


def _with_images(messages: Sequence[Message]) -> tuple[list[dict[str, Any]], list[Any]]:
    """Messages in the processor's chat-template form (image placeholders) and the images, in order."""
    converted: list[dict[str, Any]] = []
    images: list[Any] = []
    for message in messages:
        content = message.get("content")
        if isinstance(content, list):
            parts: list[dict[str, Any]] = []
            for part in content:
                kind = part.get("type")
                if kind == "image":
                    image = part.get("image")
                    if image is None or not hasattr(image, "convert"):
                        raise ValueError("an image part needs a PIL image under 'image'")
                    images.append(image.convert("RGB"))
                    parts.append({"type": "image"})
                elif kind == "text":
                    parts.append({"type": "text", "text": str(part.get("text", ""))})
                else:
                    raise ValueError(f"unknown message part type {kind!r} (use 'text' or 'image')")
            converted.append({"role": str(message["role"]), "content": parts})
        else:
            text = "" if content is None else str(content)
            converted.append({"role": str(message["role"]), "content": [{"type": "text", "text": text}]})
    return converted, images


# -- chat backend ----------------------------------------------------------------------------
class HFChatModel:
    """A causal LLM or an image-text-to-text VLM answering chat messages greedily, in batches."""

    thread_safe = False  # one model in one process: the runner keeps one batch in flight

    def __init__(
        self,
        *,
        name: str,
        kind: str,
        model: Any,
        tokenizer: Any,
        processor: Any | None,
        chat_template: str,
        device: str,
        batch_size: int,
        source: Path,
        dtype: str = "float32",
        template_source: str = "model's own",
    ) -> None:
        self.name = name
        self.kind = kind
        self.dtype = dtype
        self.template_source = template_source
        self._weights_sha256: str | None = None
        self.model = model
        self.tokenizer = tokenizer
        self.processor = processor
        self.chat_template = chat_template
        self.device = device
        self.batch_size = batch_size
        self.source = source
        self.calls = 0
        self.prompt_tokens = 0
        self.completion_tokens = 0
        tokenizer.padding_side = "left"
        self.pad_token_id = tokenizer.pad_token_id if tokenizer.pad_token_id is not None else tokenizer.eos_token_id
        self.stop_token_ids = self._stop_tokens()

    def weights_sha256(self) -> str | None:
        """The sha256 of the weights this model was loaded from (a GGUF file, or the folder's files)."""
        if self._weights_sha256 is None:
            from methods.backends.weights import weights_sha256

            self._weights_sha256 = weights_sha256(self.source)
        return self._weights_sha256

    def identity(self) -> dict[str, Any]:
        """Everything about this model that changes its answers: part of every cache key."""
        import hashlib

        return {
            "name": self.name,
            "weights_sha256": self.weights_sha256(),
            "dtype": self.dtype,
            "chat_template_sha256": hashlib.sha256(self.chat_template.encode()).hexdigest(),
        }

    def describe(self) -> dict[str, Any]:
        """What the run metadata records about this model."""
        import torch
        import transformers

        from methods.backends.weights import revision_of

        device = torch.device(self.device)
        if device.type == "cuda":
            device_name = torch.cuda.get_device_name(device)
        else:
            import platform

            device_name = platform.processor() or platform.machine()
        return {
            "backend": "hf",
            "kind": self.kind,
            "source": str(self.source),
            "revision": revision_of(self.source),
            **self.identity(),
            "chat_template": self.template_source,
            "structured_output": "off (transformers has no constrained decoding)",
            "device": self.device,
            "device_name": device_name,
            "torch": torch.__version__,
            "transformers": transformers.__version__,
            "tokens": {"prompt": self.prompt_tokens, "completion": self.completion_tokens},
        }

    def _stop_tokens(self) -> list[int]:
        ids: list[int] = []
        configured = getattr(self.model.generation_config, "eos_token_id", None)
        for value in [configured, self.tokenizer.eos_token_id]:
            if isinstance(value, int):
                ids.append(value)
            elif isinstance(value, (list, tuple)):
                ids.extend(int(v) for v in value)
        vocab = self.tokenizer.get_vocab()
        special = set(getattr(self.tokenizer, "all_special_tokens", [])) | set(
            getattr(self.tokenizer, "added_tokens_encoder", {})
        )
        ids.extend(vocab[token] for token in END_OF_TURN_TOKENS if token in vocab and token in special)
        return sorted({i for i in ids if i is not None})

    def render(self, messages: Sequence[Message]) -> tuple[str, list[Any]]:
        """The prompt text for one conversation (generation prompt added) and its images."""
        if self.kind == "vlm":
            converted, images = _with_images(messages)
            text = self.processor.apply_chat_template(
                converted, chat_template=self.chat_template, tokenize=False, add_generation_prompt=True
            )
            return text, images
        text = self.tokenizer.apply_chat_template(
            _text_only(messages, self.name),
            chat_template=self.chat_template,
            tokenize=False,
            add_generation_prompt=True,
        )
        return text, []

    def chat(
        self, messages: Sequence[Message], *, max_tokens: int = 512, json_schema: dict[str, Any] | None = None
    ) -> str:
        """The model's reply to one conversation."""
        return self.chat_many([messages], max_tokens=max_tokens, json_schema=json_schema)[0]

    def chat_many(
        self,
        conversations: Sequence[Sequence[Message]],
        *,
        max_tokens: int = 512,
        json_schema: dict[str, Any] | None = None,
    ) -> list[str]:
        """Replies in order; generated ``batch_size`` at a time, similar prompt lengths together."""
        rendered = [self.render(conversation) for conversation in conversations]
        order = sorted(range(len(rendered)), key=lambda i: (len(rendered[i][1]), len(rendered[i][0])))
        replies: list[str] = [""] * len(rendered)
        for start in range(0, len(order), self.batch_size):
            chunk = order[start : start + self.batch_size]
            texts = [rendered[i][0] for i in chunk]
            images = [image for i in chunk for image in rendered[i][1]]
            for i, reply in zip(chunk, self._generate(texts, images, max_tokens)):
                replies[i] = reply
        return replies

    def _generate(self, texts: list[str], images: list[Any], max_tokens: int) -> list[str]:
        import torch

        if self.kind == "vlm":
            inputs = self.processor(text=texts, images=images or None, padding=True, return_tensors="pt")
        else:
            inputs = self.tokenizer(texts, padding=True, add_special_tokens=False, return_tensors="pt")
        inputs = inputs.to(self.device)
        with torch.inference_mode():
            output = self.model.generate(
                **inputs,
                max_new_tokens=int(max_tokens),
                do_sample=False,
                num_beams=1,
                temperature=None,
                top_p=None,
                top_k=None,
                pad_token_id=self.pad_token_id,
                eos_token_id=self.stop_token_ids or None,
            )
        # Only what the model wrote after the prompt is decoded (the reply never contains the prompt).
        new_tokens = output[:, inputs["input_ids"].shape[1] :]
        self.calls += len(texts)
        self.prompt_tokens += int(inputs["attention_mask"].sum())
        pad = self.pad_token_id
        self.completion_tokens += int((new_tokens != pad).sum()) if pad is not None else int(new_tokens.numel())
        decoded = self.tokenizer.batch_decode(new_tokens, skip_special_tokens=True)
        return [text.strip() for text in decoded]

    def close(self) -> None:
        """Release the model's memory."""
        self.model = None
        import gc

        gc.collect()


def load_chat_model(
    path: str,
    *,
    kind: str = "llm",
    device: str = "cpu",
    dtype: str = "auto",
    gguf_file: str | None = None,
    chat_template: str | None = None,
    batch_size: int = 8,
) -> HFChatModel:
    """A local LLM (``kind="llm"``, AutoModelForCausalLM) or VLM (``kind="vlm"``, AutoModelForImageTextToText).

    ``path`` is a model folder (``save_pretrained`` layout), or with ``gguf_file`` the folder holding
    that GGUF file (a path ending in ``.gguf`` is taken as the file itself). ``dtype``: auto
    (float32 on CPU), float32, float16, bfloat16. ``chat_template``: a Jinja string, a file or
    ``"gemma"``, replacing the model's own.
    """
    if kind not in KINDS:
        raise InputError(path, f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if not isinstance(batch_size, int) or isinstance(batch_size, bool) or batch_size < 1:
        raise InputError(path, f"batch_size must be a positive integer, got {batch_size!r}")
    torch, _ = _require_models_extra(path)
    device = _check_device(torch, device)
    torch_dtype = _torch_dtype(torch, dtype, device)
    name = Path(path).expanduser().name
    if gguf_file is not None or str(path).lower().endswith(".gguf"):
        if kind != "llm":
            raise InputError(path, "GGUF files load as text-only LLMs (kind='llm')")
        source = resolve_gguf(path, gguf_file)
        name = source.stem
        folder = convert_gguf(source)
    else:
        folder = _model_folder(path)
        source = folder
    from transformers import AutoModelForCausalLM, AutoModelForImageTextToText, AutoProcessor, AutoTokenizer

    model_type = _check_architecture(folder, kind)
    processor = None
    try:
        if kind == "vlm":
            processor = AutoProcessor.from_pretrained(folder, local_files_only=True)
            tokenizer = processor.tokenizer
        else:
            tokenizer = AutoTokenizer.from_pretrained(folder, local_files_only=True)
    except (OSError, ValueError, KeyError, ImportError) as error:
        raise _load_error(source, "tokenizer/processor", error) from None
    own_template = getattr(processor if processor is not None else tokenizer, "chat_template", None)
    template = resolve_chat_template(chat_template, own_template, model_type, source)
    template_label = chat_template_source(chat_template, own_template, model_type)
    auto_class = AutoModelForImageTextToText if kind == "vlm" else AutoModelForCausalLM
    try:
        model = auto_class.from_pretrained(folder, local_files_only=True, dtype=torch_dtype)
    except (OSError, ValueError, KeyError) as error:
        raise _load_error(source, f"{kind.upper()} model", error) from None
    model = model.to(device).eval()
    return HFChatModel(
        name=name,
        kind=kind,
        model=model,
        tokenizer=tokenizer,
        processor=processor,
        chat_template=template,
        device=device,
        batch_size=batch_size,
        source=source,
        dtype=str(model.dtype).replace("torch.", ""),
        template_source=template_label,
    )


# -- detector --------------------------------------------------------------------------------
def _label_prompt(labels: Sequence[str]) -> tuple[list[str], list[str], str, list[tuple[int, int]]]:
    """Unique cleaned labels, the originals they came from, the prompt text and each label's character span."""
    cleaned: list[str] = []
    originals: list[str] = []
    for label in labels:
        text = " ".join(str(label).replace(".", " ").split()).lower()
        if text and text not in cleaned:
            cleaned.append(text)
            originals.append(str(label).strip())
    spans = []
    position = 0
    for text in cleaned:
        spans.append((position, position + len(text)))
        position += len(text) + 2  # ". "
    return cleaned, originals, ". ".join(cleaned) + "." if cleaned else "", spans


class HFDetector:
    """Grounding DINO (AutoModelForZeroShotObjectDetection) detecting named labels in one image."""

    thread_safe = False

    def __init__(
        self, *, name: str, model: Any, processor: Any, device: str, box_threshold: float, text_threshold: float
    ) -> None:
        self.name = name
        self.model = model
        self.processor = processor
        self.device = device
        self.box_threshold = float(box_threshold)
        self.text_threshold = float(text_threshold)
        self.max_text_len = int(getattr(model.config, "max_text_len", 256))
        self.calls = 0
        self.source: Path | None = None

    def identity(self) -> dict[str, Any]:
        """What changes this detector's boxes: part of every detection cache key."""
        from methods.backends.weights import weights_sha256

        return {
            "name": self.name,
            "weights_sha256": None if self.source is None else weights_sha256(self.source),
            "dtype": str(getattr(self.model, "dtype", "")).replace("torch.", ""),
            "box_threshold": self.box_threshold,
            "text_threshold": self.text_threshold,
        }

    def describe(self) -> dict[str, Any]:
        """What the run metadata records about this detector."""
        import torch
        import transformers

        from methods.backends.weights import revision_of

        device = torch.device(self.device)
        name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
        return {
            "backend": "hf",
            "kind": "detector",
            "source": None if self.source is None else str(self.source),
            "revision": None if self.source is None else revision_of(self.source),
            **self.identity(),
            "device": self.device,
            "device_name": name,
            "torch": torch.__version__,
            "transformers": transformers.__version__,
        }

    def detect(self, image: Any, labels: Sequence[str]) -> list[Detection]:
        """Boxes for ``labels`` in ``image`` (a PIL image), best first; ``[]`` when no label is given."""
        import torch

        cleaned, originals, text, spans = _label_prompt(labels)
        if not cleaned:
            return []
        image = image.convert("RGB")
        width, height = image.size
        encoded = self.processor.tokenizer(text, return_offsets_mapping=True, add_special_tokens=True)
        if len(encoded["input_ids"]) > self.max_text_len:
            raise ValueError(
                f"{len(cleaned)} labels take {len(encoded['input_ids'])} tokens; {self.name} reads at most {self.max_text_len}"
            )
        token_sets = []
        for start, end in spans:
            tokens = [i for i, (a, b) in enumerate(encoded["offset_mapping"]) if b > a and a < end and b > start]
            token_sets.append(tokens)
        inputs = self.processor(images=image, text=text, return_tensors="pt").to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        self.calls += 1
        probs = outputs.logits[0].sigmoid().float().cpu()  # (queries, max_text_len)
        boxes = outputs.pred_boxes[0].float().cpu()  # (queries, 4) cx, cy, w, h in 0-1
        valid = int(inputs["input_ids"].shape[1])
        box_scores = probs[:, :valid].max(dim=1).values
        found: list[Detection] = []
        for query in torch.nonzero(box_scores > self.box_threshold).flatten().tolist():
            best, best_prob = None, self.text_threshold
            for j, tokens in enumerate(token_sets):
                if tokens:
                    prob = float(probs[query, tokens].max())
                    if prob > best_prob:
                        best, best_prob = j, prob
            if best is None:
                continue
            cx, cy, w, h = (float(v) for v in boxes[query])
            x1 = min(max((cx - w / 2) * width, 0.0), width)
            y1 = min(max((cy - h / 2) * height, 0.0), height)
            x2 = min(max((cx + w / 2) * width, 0.0), width)
            y2 = min(max((cy + h / 2) * height, 0.0), height)
            if x2 <= x1 or y2 <= y1:
                continue
            found.append(Detection((x1, y1, x2 - x1, y2 - y1), originals[best], float(box_scores[query])))
        found.sort(key=lambda d: -d.score)
        return found

    def close(self) -> None:
        """Release the model's memory."""
        self.model = None


def load_detector(
    path: str, *, device: str = "cpu", box_threshold: float = 0.35, text_threshold: float = 0.25
) -> HFDetector:
    """A local Grounding DINO folder as a :class:`~methods.backends.base.DetectorBackend`."""
    for key, value in (("box_threshold", box_threshold), ("text_threshold", text_threshold)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
            raise InputError(path, f"{key} must be a number in [0, 1], got {value!r}")
    torch, _ = _require_models_extra(path)
    device = _check_device(torch, device)
    folder = _model_folder(path)
    from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

    _check_architecture(folder, "detector")
    try:
        processor = AutoProcessor.from_pretrained(folder, local_files_only=True)
        model = AutoModelForZeroShotObjectDetection.from_pretrained(folder, local_files_only=True)
    except (OSError, ValueError, KeyError, ImportError) as error:
        raise _load_error(folder, "detector", error) from None
    if not getattr(processor, "tokenizer", None) or not getattr(processor.tokenizer, "is_fast", False):
        raise InputError(folder, "the detector's processor needs a fast tokenizer (tokenizer.json) for label spans")
    model = model.to(device).eval()
    detector = HFDetector(
        name=folder.name,
        model=model,
        processor=processor,
        device=device,
        box_threshold=box_threshold,
        text_threshold=text_threshold,
    )
    detector.source = folder
    return detector
