"""The transformers backends on tiny random-weight models built here and loaded back from disk.

Qwen2-VL (AutoModelForImageTextToText + AutoProcessor), a Qwen2 causal LM (AutoModelForCausalLM)
and Grounding DINO (AutoModelForZeroShotObjectDetection) are built from small configs with
tokenizers trained from scratch, saved with ``save_pretrained`` and loaded through
``load_chat_model`` / ``load_detector`` with ``local_files_only``. The answers are noise; the tests
check loading, prompts, batching, image plumbing, the detector's post-processing and the errors.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from llmrg_data.errors import InputError

# -- tiny models -------------------------------------------------------------------------------
torch = pytest.importorskip("torch", reason="the [models] extra (torch) is not installed")
transformers = pytest.importorskip("transformers", reason="the [models] extra (transformers) is not installed")


def _torchvision_works() -> bool:
    """Whether torchvision imports (a CUDA torchvision beside a CPU torch raises RuntimeError, not ImportError)."""
    try:
        import torchvision  # noqa: F401
    except Exception:  # noqa: BLE001
        return False
    return True


TORCHVISION = _torchvision_works()
pytestmark = pytest.mark.models
NO_TORCHVISION = "transformers 5's Qwen2-VL processor needs torchvision (not installed)"


def _need_torchvision() -> None:
    if not TORCHVISION:
        pytest.skip(NO_TORCHVISION)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> SimpleNamespace:
    from methods.backends.hf_tiny import build_tiny_causal_lm, build_tiny_grounding_dino

    root = tmp_path_factory.mktemp("tiny-models")
    return SimpleNamespace(
        llm=build_tiny_causal_lm(root / "tiny-qwen2"), dino=build_tiny_grounding_dino(root / "tiny-gdino")
    )


@pytest.fixture(scope="module")
def tiny_vlm_folder(tmp_path_factory) -> Path:
    _need_torchvision()
    from methods.backends.hf_tiny import build_tiny_qwen2_vl

    return build_tiny_qwen2_vl(tmp_path_factory.mktemp("tiny-vlm") / "tiny-qwen2-vl")


@pytest.fixture(scope="module")
def vlm(tiny_vlm_folder):
    from methods.backends.hf import load_chat_model

    return load_chat_model(str(tiny_vlm_folder), kind="vlm", batch_size=2)


def _image(colour=(200, 30, 30), size=(160, 90)):
    from PIL import Image

    return Image.new("RGB", size, colour)


def test_missing_and_wrong_folders_are_one_line_errors(tmp_path, tiny):
    from methods.backends.hf import load_chat_model, load_detector

    with pytest.raises(InputError) as caught:
        load_chat_model(str(tmp_path / "absent"))
    assert (
        caught.value.line()
        == f"{tmp_path / 'absent'}: model folder not found (models are never downloaded: point at a local folder)"
    )
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"empty: has no config.json: not a Hugging Face model folder"):
        load_detector(str(tmp_path / "empty"))
    (tmp_path / "file.bin").write_bytes(b"x")
    with pytest.raises(InputError, match=r"file.bin: not a folder"):
        load_chat_model(str(tmp_path / "file.bin"))
    with pytest.raises(
        InputError,
        match=r"tiny-gdino: model_type 'grounding-dino' cannot be loaded by AutoModelForImageTextToText \(as vlm;",
    ):
        load_chat_model(str(tiny.dino), kind="vlm")
    with pytest.raises(
        InputError, match=r"tiny-qwen2: model_type 'qwen2' cannot be loaded by AutoModelForZeroShotObjectDetection"
    ):
        load_detector(str(tiny.llm))
    with pytest.raises(InputError, match=r"dtype must be auto or one of bfloat16, float16, float32, got 'int8'"):
        load_chat_model(str(tiny.llm), dtype="int8")
    with pytest.raises(InputError, match=r"device must be cpu, cuda, cuda:N or mps, got 'gpu0'"):
        load_chat_model(str(tiny.llm), device="gpu0")


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_cuda_without_a_gpu_is_refused(tiny):
    from methods.backends.hf import load_chat_model

    with pytest.raises(InputError, match=r"device 'cuda' requested but torch .* sees no CUDA device"):
        load_chat_model(str(tiny.llm), device="cuda")


def test_llm_loads_renders_and_answers_in_order(tiny):
    from methods.backends.base import ChatBackend
    from methods.backends.hf import load_chat_model

    llm = load_chat_model(str(tiny.llm), batch_size=2)
    assert isinstance(llm, ChatBackend)
    assert llm.name == "tiny-qwen2"
    assert llm.model.dtype == torch.float32 and llm.model.training is False
    end = llm.tokenizer.convert_tokens_to_ids("<|im_end|>")
    assert end in llm.stop_token_ids
    text, images = llm.render(
        [
            {"role": "system", "content": "Be brief."},
            {"role": "user", "content": [{"type": "text", "text": "park behind"}, {"type": "text", "text": "the car"}]},
        ]
    )
    assert images == []
    assert (
        text
        == "<|im_start|>system\nBe brief.<|im_end|>\n<|im_start|>user\npark behind\nthe car<|im_end|>\n<|im_start|>assistant\n"
    )
    conversations = [
        [{"role": "user", "content": "follow the red bus"}],
        [{"role": "user", "content": "a much longer command: stop next to the walking pedestrian near the truck"}],
        [{"role": "user", "content": "car"}],
    ]
    batched = llm.chat_many(conversations, max_tokens=6)
    single = [llm.chat(conversation, max_tokens=6) for conversation in conversations]
    assert batched == single  # left padding + sorting by length change nothing, order is kept
    assert all(isinstance(reply, str) for reply in batched)
    assert llm.calls == 6
    assert llm.chat_many([], max_tokens=4) == []


def test_llm_replies_say_whether_the_token_limit_cut_them(tiny):
    from methods.backends.base import Reply
    from methods.backends.hf import load_chat_model

    llm = load_chat_model(str(tiny.llm), batch_size=2)
    conversations = [[{"role": "user", "content": "follow the red bus"}], [{"role": "user", "content": "car"}]]
    cut = llm.chat_many(conversations, max_tokens=2)  # noise that never reaches <|im_end|> in two tokens
    assert all(isinstance(r, Reply) and r.finish_reason == "length" and r.truncated for r in cut)
    llm.stop_token_ids = list(range(len(llm.tokenizer)))  # every token ends the reply: it stops at once
    stopped = llm.chat_many(conversations, max_tokens=4)
    assert all(r.finish_reason == "stop" and not r.truncated for r in stopped)


def test_llm_refuses_image_parts(tiny):
    from methods.backends.hf import load_chat_model

    llm = load_chat_model(str(tiny.llm))
    with pytest.raises(ValueError, match=r"tiny-qwen2 is a text-only LLM \(kind='llm'\): image parts need a VLM"):
        llm.chat([{"role": "user", "content": [{"type": "image", "image": _image()}]}])


def test_chat_template_argument_replaces_the_models_own(tiny, tmp_path):
    from methods.backends.hf import load_chat_model

    file = tmp_path / "plain.jinja"
    file.write_text("{% for m in messages %}[{{ m['role'] }}] {{ m['content'] }}\n{% endfor %}ANSWER:")
    llm = load_chat_model(str(tiny.llm), chat_template=str(file))
    assert llm.render([{"role": "user", "content": "hi"}])[0] == "[user] hi\nANSWER:"


def test_model_without_a_chat_template_needs_one(tiny, tmp_path):
    import shutil

    from methods.backends.hf import load_chat_model

    folder = tmp_path / "no-template"
    shutil.copytree(tiny.llm, folder)
    (folder / "chat_template.jinja").unlink(missing_ok=True)
    config = json.loads((folder / "tokenizer_config.json").read_text())
    config.pop("chat_template", None)
    (folder / "tokenizer_config.json").write_text(json.dumps(config))
    with pytest.raises(InputError, match=r"no-template: the model has no chat template: pass chat_template"):
        load_chat_model(str(folder))
    assert (
        load_chat_model(str(folder), chat_template="gemma")
        .render([{"role": "user", "content": "x"}])[0]
        .endswith("<start_of_turn>user\nx<end_of_turn>\n<start_of_turn>model\n")
    )


def test_vlm_sends_each_image_through_the_vision_tower(vlm):
    grids = []
    hook = vlm.model.model.visual.register_forward_hook(
        lambda module, args, kwargs, out: grids.append(kwargs["grid_thw"].tolist()), with_kwargs=True
    )
    try:
        red, blue = _image((200, 30, 30), (160, 90)), _image((30, 30, 200), (60, 200))
        conversations = [
            [
                {
                    "role": "user",
                    "content": [{"type": "image", "image": red}, {"type": "text", "text": "Describe the car."}],
                }
            ],
            [{"role": "user", "content": "No image here."}],
            [
                {
                    "role": "user",
                    "content": [
                        {"type": "text", "text": "Two crops:"},
                        {"type": "image", "image": red},
                        {"type": "image", "image": blue},
                    ],
                }
            ],
        ]
        text, images = vlm.render(conversations[2])
        assert text.count("<|vision_start|><|image_pad|><|vision_end|>") == 2 and len(images) == 2
        replies = vlm.chat_many(conversations, max_tokens=4)
    finally:
        hook.remove()
    assert len(replies) == 3 and all(isinstance(r, str) for r in replies)
    # batch_size 2, sorted by image count: [no image, 1 image] then [2 images] -> 3 images in 2 tower calls
    flat = [grid for call in grids for grid in call]
    assert len(grids) == 2 and len(flat) == 3
    red_grid = [1, 6, 10]  # 160 x 90 -> smart_resize -> 84 x 140 px -> 6 x 10 patches of 14 px
    assert flat.count(red_grid) == 2
    assert vlm.chat(conversations[0], max_tokens=4) == replies[0]


def test_vlm_rejects_malformed_parts(vlm):
    with pytest.raises(ValueError, match=r"an image part needs a PIL image under 'image'"):
        vlm.chat([{"role": "user", "content": [{"type": "image", "image": "file.jpg"}]}])
    with pytest.raises(ValueError, match=r"unknown message part type 'image_url'"):
        vlm.chat([{"role": "user", "content": [{"type": "image_url", "image_url": {"url": "x"}}]}])


# -- Grounding DINO ----------------------------------------------------------------------------
def test_detector_matches_transformers_post_processing(tiny):
    from methods.backends.base import DetectorBackend
    from methods.backends.hf import load_detector

    detector = load_detector(str(tiny.dino), box_threshold=0.3, text_threshold=0.0)
    assert isinstance(detector, DetectorBackend)
    assert (detector.name, detector.box_threshold, detector.text_threshold) == ("tiny-gdino", 0.3, 0.0)
    image = _image((120, 120, 120), (160, 90))
    found = detector.detect(image, ["car", "traffic light"])
    assert found and {d.label for d in found} <= {"car", "traffic light"}
    assert [d.score for d in found] == sorted((d.score for d in found), reverse=True)
    for d in found:
        x, y, w, h = d.box
        assert 0 <= x and 0 <= y and w > 0 and h > 0 and x + w <= 160 + 1e-3 and y + h <= 90 + 1e-3

    processor, model = detector.processor, detector.model
    inputs = processor(images=image, text="car. traffic light.", return_tensors="pt")
    with torch.inference_mode():
        outputs = model(**inputs)
    reference = processor.post_process_grounded_object_detection(
        outputs, inputs["input_ids"], threshold=0.3, text_threshold=0.0, target_sizes=[(90, 160)]
    )[0]
    expected = []
    for score, (x1, y1, x2, y2) in zip(reference["scores"].tolist(), reference["boxes"].tolist()):
        x1, x2 = min(max(x1, 0), 160), min(max(x2, 0), 160)
        y1, y2 = min(max(y1, 0), 90), min(max(y2, 0), 90)
        if x2 > x1 and y2 > y1:
            expected.append((round(score, 5), round(x1, 3), round(y1, 3), round(x2 - x1, 3), round(y2 - y1, 3)))
    got = [(round(d.score, 5), *(round(v, 3) for v in d.box)) for d in found]
    assert sorted(got) == sorted(expected)
    assert detector.detect(image, []) == [] and detector.calls == 1


def test_detector_labels_thresholds_and_clipping(tiny):
    """Scripted logits: which label each query gets, which are dropped, how boxes are clipped."""
    from methods.backends.hf import load_detector

    detector = load_detector(str(tiny.dino), box_threshold=0.35, text_threshold=0.25)
    tokens = detector.processor.tokenizer("car. traffic light.").input_ids
    assert detector.processor.tokenizer.convert_ids_to_tokens(tokens) == [
        "[CLS]",
        "car",
        ".",
        "traffic",
        "light",
        ".",
        "[SEP]",
    ]

    def logit(p: float) -> float:
        return float(torch.logit(torch.tensor(p)))

    probs = [  # per query: probability per token position (7 tokens; the rest of max_text_len is -inf)
        [0.01, 0.90, 0.10, 0.20, 0.10, 0.01, 0.01],  # q0: car, score 0.9
        [0.01, 0.30, 0.05, 0.10, 0.50, 0.01, 0.01],  # q1: traffic light (0.5 > car's 0.3), score 0.5
        [0.01, 0.30, 0.05, 0.20, 0.10, 0.01, 0.01],  # q2: best token 0.3 < box_threshold -> dropped
        [0.01, 0.10, 0.80, 0.20, 0.10, 0.01, 0.01],  # q3: score 0.8 on "." but no label token > 0.25 -> dropped
        [0.01, 0.40, 0.05, 0.10, 0.10, 0.01, 0.01],  # q4: car, box runs off the right edge -> clipped
        [0.01, 0.60, 0.05, 0.10, 0.10, 0.01, 0.01],  # q5: car, box entirely off the image -> dropped
    ]
    logits = torch.full((1, len(probs), detector.max_text_len), float("-inf"))
    for q, row in enumerate(probs):
        logits[0, q, : len(row)] = torch.tensor([logit(p) for p in row])
    boxes = torch.tensor(
        [
            [
                [0.5, 0.5, 0.2, 0.4],
                [0.25, 0.25, 0.1, 0.1],
                [0.5, 0.5, 0.1, 0.1],
                [0.5, 0.5, 0.1, 0.1],
                [0.95, 0.5, 0.2, 0.2],
                [1.2, 0.5, 0.1, 0.1],
            ]
        ]
    )
    detector.model = lambda **inputs: SimpleNamespace(logits=logits, pred_boxes=boxes)
    found = detector.detect(_image(size=(200, 100)), ["Car", "traffic light"])
    assert [d.label for d in found] == ["Car", "traffic light", "Car"]
    assert [round(d.score, 4) for d in found] == [0.9, 0.5, 0.4]
    assert [tuple(round(v, 3) for v in d.box) for d in found] == [
        (80.0, 30.0, 40.0, 40.0),
        (40.0, 20.0, 20.0, 10.0),
        (170.0, 40.0, 30.0, 20.0),  # x from 170 to 210, clipped at 200
    ]


def test_detector_refuses_more_labels_than_it_reads(tiny):
    from methods.backends.hf import load_detector

    detector = load_detector(str(tiny.dino))
    with pytest.raises(ValueError, match=r"labels take \d+ tokens; tiny-gdino reads at most 32"):
        detector.detect(_image(), [f"car {i}" for i in range(20)])


@pytest.mark.skipif(TORCHVISION, reason="torchvision is installed: Qwen2-VL's processor loads")
def test_vlm_without_torchvision_says_what_to_install(tmp_path):
    from transformers import Qwen2VLConfig
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import Qwen2VLImageProcessorPil

    from methods.backends.hf import load_chat_model
    from methods.backends.hf_tiny import _qwen_tokenizer

    folder = tmp_path / "qwen2-vl"
    Qwen2VLConfig().save_pretrained(folder)
    _qwen_tokenizer().save_pretrained(folder)
    Qwen2VLImageProcessorPil().save_pretrained(folder)
    (folder / "processor_config.json").write_text(json.dumps({"processor_class": "Qwen2VLProcessor"}))
    with pytest.raises(InputError) as caught:
        load_chat_model(str(folder), kind="vlm")
    assert caught.value.line() == (
        f"{folder}: cannot load the tokenizer/processor: its transformers processor needs torchvision; "
        "install the torch and torchvision pair for your machine (docs/models.md)"
    )
