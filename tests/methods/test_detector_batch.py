"""The HF Grounding DINO backend's batched detection: one forward pass, each image read with its own labels."""

from __future__ import annotations

import pytest

from methods.backends.base import Detection


@pytest.mark.models
def test_hf_detector_decodes_each_image_of_a_batch_with_its_own_labels(tmp_path):
    """One forward pass for the batch (tiny Grounding DINO); scripted outputs check that item b is read with
    its own labels' token spans, its own text length and its own image size."""
    torch = pytest.importorskip("torch")
    from types import SimpleNamespace

    from PIL import Image

    from methods.backends.hf import load_detector
    from methods.backends.hf_tiny import build_tiny_grounding_dino

    detector = load_detector(
        str(build_tiny_grounding_dino(tmp_path / "tiny-gdino")), box_threshold=0.35, text_threshold=0.25
    )
    images = [Image.new("RGB", (200, 100)), Image.new("RGB", (100, 50))]
    labels = [["car"], ["traffic light", "truck"]]
    real = detector.detect_many(images, labels)
    assert detector.calls == 1 and len(real) == 2
    assert {d.label for d in real[0]} <= {"car"} and {d.label for d in real[1]} <= {"traffic light", "truck"}

    # Tokens: [CLS] car . [SEP] [PAD]... and [CLS] traffic light . truck . [SEP]
    logits = torch.full((2, 2, detector.max_text_len), float("-inf"))
    logits[0, 0, :4] = torch.logit(torch.tensor([0.01, 0.9, 0.1, 0.01]))  # car
    logits[0, 1, :7] = torch.logit(torch.tensor([0.01, 0.1, 0.1, 0.01, 0.9, 0.9, 0.9]))  # only padding is high
    logits[1, 0, :7] = torch.logit(torch.tensor([0.01, 0.2, 0.1, 0.1, 0.7, 0.1, 0.01]))  # truck
    logits[1, 1, :7] = torch.logit(torch.tensor([0.01, 0.6, 0.2, 0.1, 0.2, 0.1, 0.01]))  # traffic (not light)
    boxes = torch.tensor([[[0.5, 0.5, 0.2, 0.4], [0.5, 0.5, 0.1, 0.1]], [[0.5, 0.5, 0.2, 0.4], [0.25, 0.25, 0.1, 0.1]]])
    detector.model = lambda **inputs: SimpleNamespace(logits=logits, pred_boxes=boxes)
    first, second = detector.detect_many(images, labels)
    assert [(d.label, round(d.score, 3), tuple(round(v, 2) for v in d.box)) for d in first] == [
        ("car", 0.9, (80.0, 30.0, 40.0, 40.0))
    ]
    assert [(d.label, round(d.score, 3), tuple(round(v, 2) for v in d.box)) for d in second] == [
        ("truck", 0.7, (40.0, 15.0, 20.0, 20.0)),
        ("traffic light", 0.6, (20.0, 10.0, 10.0, 5.0)),
    ]
    # The phrase is the label's words above the text threshold: Grounding DINO's own phrase.
    assert [d.phrase for d in first] == ["car"] and [d.phrase for d in second] == ["truck", "traffic"]
    assert detector.detect_many(images, [[], []]) == [[], []]
    assert isinstance(first[0], Detection)
