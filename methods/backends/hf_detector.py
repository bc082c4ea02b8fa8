"""Grounding DINO through transformers (AutoModelForZeroShotObjectDetection), from a local folder.

    dino = load_detector("/models/grounding-dino-tiny", box_threshold=0.35, text_threshold=0.25)
    dino.detect(pil_image, ["car", "traffic light"])     # list[Detection], xywh pixels, best first

The labels are lower-cased and joined as ``"car. traffic light."``; a query box is kept when its
best token probability exceeds ``box_threshold`` (Grounding DINO's box score), and it is
labelled with the requested label whose tokens score highest among those above
``text_threshold`` (no such token: the box is dropped). Boxes are clipped to the image.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from methods.backends.base import Detection
from methods.backends.hf_common import (
    _check_architecture,
    _check_device,
    _load_error,
    _model_folder,
    _require_models_extra,
)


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
        self._weights_sha256: str | None = None

    def weights_sha256(self) -> str | None:
        """The sha256 of the weights this detector was loaded from (hashed once per detector)."""
        if self._weights_sha256 is None and self.source is not None:
            from methods.backends.weights import weights_sha256

            self._weights_sha256 = weights_sha256(self.source)
        return self._weights_sha256

    def identity(self) -> dict[str, Any]:
        """What changes this detector's boxes: part of every detection cache key and of the run metadata."""
        from methods.backends.weights import revision_of

        return {
            "name": self.name,
            "weights_sha256": self.weights_sha256(),
            "revision": None if self.source is None else revision_of(self.source),
            "dtype": str(getattr(self.model, "dtype", "")).replace("torch.", ""),
            "box_threshold": self.box_threshold,
            "text_threshold": self.text_threshold,
        }

    def describe(self) -> dict[str, Any]:
        """What the run metadata records about this detector."""
        import torch
        import transformers

        device = torch.device(self.device)
        name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
        return {
            "backend": "hf",
            "kind": "detector",
            "source": None if self.source is None else str(self.source),
            **self.identity(),
            "device": self.device,
            "device_name": name,
            "torch": torch.__version__,
            "transformers": transformers.__version__,
        }

    def detect(self, image: Any, labels: Sequence[str]) -> list[Detection]:
        """Boxes for ``labels`` in ``image`` (a PIL image), best first; ``[]`` when no label is given."""
        return self.detect_many([image], [labels])[0]

    def _label_tokens(self, labels: Sequence[str]) -> tuple[list[str], str, list[list[int]], list[int]]:
        """The labels kept, the prompt text, each label's token positions (one label per span) and the token ids."""
        cleaned, originals, text, spans = _label_prompt(labels)
        if not cleaned:
            return originals, text, [], []
        encoded = self.processor.tokenizer(text, return_offsets_mapping=True, add_special_tokens=True)
        if len(encoded["input_ids"]) > self.max_text_len:
            raise ValueError(
                f"{len(cleaned)} labels take {len(encoded['input_ids'])} tokens; {self.name} reads at most {self.max_text_len}"
            )
        token_sets = []
        for start, end in spans:
            token_sets.append(
                [i for i, (a, b) in enumerate(encoded["offset_mapping"]) if b > a and a < end and b > start]
            )
        return originals, text, token_sets, list(encoded["input_ids"])

    def detect_many(self, images: Sequence[Any], label_lists: Sequence[Sequence[str]]) -> list[list[Detection]]:
        """:meth:`detect` for several images in one forward pass (texts padded to the longest)."""
        import torch

        prompts = [self._label_tokens(labels) for labels in label_lists]
        asked = [i for i, prompt in enumerate(prompts) if prompt[2]]
        results: list[list[Detection]] = [[] for _ in images]
        if not asked:
            return results
        batch = [images[i].convert("RGB") for i in asked]
        inputs = self.processor(
            images=batch, text=[prompts[i][1] for i in asked], return_tensors="pt", padding=True
        ).to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        self.calls += 1
        mask = inputs.get("attention_mask")
        for b, i in enumerate(asked):
            valid = int(mask[b].sum()) if mask is not None else int(inputs["input_ids"].shape[1])
            results[i] = self._decode(
                outputs.logits[b].sigmoid().float().cpu(),
                outputs.pred_boxes[b].float().cpu(),
                valid,
                prompts[i],
                batch[b].size,
            )
        return results

    def _decode(
        self,
        probs: Any,
        boxes: Any,
        valid: int,
        prompt: tuple[list[str], str, list[list[int]], list[int]],
        size: tuple[int, int],
    ) -> list[Detection]:
        """One image's detections from its (queries, text_len) probabilities and (queries, 4) cxcywh boxes.

        A detection's ``phrase`` is the words of its label whose tokens score above ``text_threshold``
        (Grounding DINO's own phrase: "white car" of the label "the white car on the left").
        """
        import torch

        originals, _, token_sets, ids = prompt
        width, height = size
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
            above = [ids[t] for t in token_sets[best] if float(probs[query, t]) > self.text_threshold]
            phrase = self.processor.tokenizer.decode(above).strip() or originals[best]
            found.append(Detection((x1, y1, x2 - x1, y2 - y1), originals[best], float(box_scores[query]), phrase))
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
