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
Each reply is a :class:`~methods.backends.base.Reply` whose ``finish_reason`` is ``"length"`` when
the model wrote ``max_tokens`` new tokens without a stop token (the limit cut it), else ``"stop"``.

GGUF files (``gguf_file=``, needs ``gguf``) are dequantized to float32 once and saved, keyed by
the file's sha256, under ``$LLMRG_DATA_MODEL_CACHE`` (default ``~/.cache/llmrg-data/models``), so
later loads read safetensors in about a second instead of converting for a minute. A GGUF carries
no chat template: give ``chat_template=`` (a Jinja string, a file, or ``"gemma"``), or the
built-in one for the model's family (Gemma) is used.

The detector lives in :mod:`methods.backends.hf_detector`, GGUF conversion in
:mod:`methods.backends.gguf`, chat templates in :mod:`methods.backends.templates`; all are
importable from here too.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from methods.backends.base import Message, Reply
from methods.backends.gguf import convert_gguf, model_cache_dir, resolve_gguf  # noqa: F401 - re-exported
from methods.backends.hf_common import (  # noqa: F401 - re-exported
    CONVERSION_INFO,
    DTYPES,
    EXTRA_HINT,
    MODEL_CACHE_ENV,
    _check_architecture,
    _check_device,
    _load_error,
    _model_folder,
    _require_models_extra,
    _torch_dtype,
)
from methods.backends.hf_detector import HFDetector, _label_prompt, load_detector  # noqa: F401 - re-exported
from methods.backends.templates import (  # noqa: F401 - re-exported
    BUILTIN_TEMPLATES,
    FAMILY_TEMPLATES,
    GEMMA_CHAT_TEMPLATE,
    chat_template_source,
    resolve_chat_template,
)

KINDS = ("llm", "vlm")
# Tokens that end an assistant turn in common chat formats; those a tokenizer has are stop tokens.
END_OF_TURN_TOKENS = ("<end_of_turn>", "<|im_end|>", "<|eot_id|>", "<|end|>", "<|endoftext|>")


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

        from methods.backends.weights import revision_of

        return {
            "name": self.name,
            "weights_sha256": self.weights_sha256(),
            "revision": revision_of(self.source),
            "dtype": self.dtype,
            "chat_template_sha256": hashlib.sha256(self.chat_template.encode()).hexdigest(),
        }

    def describe(self) -> dict[str, Any]:
        """What the run metadata records about this model."""
        import torch
        import transformers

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
            **self.identity(),
            "chat_template": self.template_source,
            "structured_output": "off (transformers has no constrained decoding)",
            "sent": {"structured_output": "none"},  # a JSON schema is never passed to generate()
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
            assert self.processor is not None  # a VLM is loaded with its processor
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
        replies: list[str] = [Reply("")] * len(rendered)
        for start in range(0, len(order), self.batch_size):
            chunk = order[start : start + self.batch_size]
            texts = [rendered[i][0] for i in chunk]
            images = [image for i in chunk for image in rendered[i][1]]
            for i, reply in zip(chunk, self._generate(texts, images, max_tokens)):
                replies[i] = reply
        return replies

    def _generate(self, texts: list[str], images: list[Any], max_tokens: int) -> list[Reply]:
        import torch

        if self.kind == "vlm":
            assert self.processor is not None  # a VLM is loaded with its processor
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
        # A reply that holds none of the stop tokens ran into max_new_tokens: "length" (as OpenAI says).
        stops = torch.tensor(self.stop_token_ids or [-1], device=new_tokens.device)
        stopped = torch.isin(new_tokens, stops).any(dim=1).tolist()
        return [
            Reply(text.strip(), finish_reason="stop" if ended or new_tokens.shape[1] < max_tokens else "length")
            for text, ended in zip(decoded, stopped)
        ]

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
