"""Tiny random-weight transformers models built from small configs, for tests (no download).

    from methods.backends.hf_tiny import build_tiny_grounding_dino, build_tiny_qwen2_vl, build_tiny_causal_lm

    folder = build_tiny_qwen2_vl(tmp_path / "qwen2-vl")       # config, safetensors, tokenizer, processor
    vlm = load_chat_model(str(folder), kind="vlm")             # the real transformers code path
    dino = load_detector(str(build_tiny_grounding_dino(tmp_path / "gdino")))

Each builder trains a small tokenizer from scratch with the ``tokenizers`` library (a byte-level
BPE with Qwen's special tokens; a BERT WordPiece vocabulary of label words and letters for
Grounding DINO), builds the model from a
config a few layers deep and a few dozen units wide, as transformers' own model tests do, and
writes both with ``save_pretrained``. The weights are random (seeded), so the answers are noise:
these models exercise loading, prompting, batching and post-processing, not accuracy. Building
one takes well under a second and a folder is under 2 MB. Needs the ``[models]`` extra
(Qwen2-VL's processor also needs torchvision).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

QWEN_SPECIAL_TOKENS = (
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|image_pad|>",
    "<|video_pad|>",
)
# Qwen2-VL's chat layout (ChatML with vision placeholders), written for the tiny tokenizer.
QWEN_CHAT_TEMPLATE = (
    "{% for message in messages %}<|im_start|>{{ message['role'] }}\n"
    "{% if message['content'] is string %}{{ message['content'] }}"
    "{% else %}{% for part in message['content'] %}"
    "{% if part['type'] == 'image' %}<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif part['type'] == 'text' %}{{ part['text'] }}{% endif %}"
    "{% endfor %}{% endif %}<|im_end|>\n{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)
_CORPUS = (
    "park behind the silver car next to the truck",
    "follow the red bus, stop next to the walking pedestrian",
    'answer: {"reasoning": "the car on the left", "id": 3}',
    "a white car facing left, a parked yellow truck, a cyclist riding",
    "user assistant system objects image box [12, 40, 300, 220]",
    "0 1 2 3 4 5 6 7 8 9 car truck bus pedestrian cyclist tree traffic light",
)


def _qwen_tokenizer(vocab_size: int = 400) -> Any:
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    tokenizer = Tokenizer(models.BPE())
    tokenizer.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tokenizer.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=list(QWEN_SPECIAL_TOKENS),
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tokenizer.train_from_iterator(list(_CORPUS) * 4, trainer)
    return PreTrainedTokenizerFast(
        tokenizer_object=tokenizer,
        eos_token="<|im_end|>",
        pad_token="<|endoftext|>",
        additional_special_tokens=list(QWEN_SPECIAL_TOKENS[1:]),
    )


def _qwen_text_config(tokenizer: Any, hidden_size: int = 32) -> dict[str, Any]:
    ids = {token: tokenizer.convert_tokens_to_ids(token) for token in QWEN_SPECIAL_TOKENS}
    return {
        "vocab_size": len(tokenizer),
        "hidden_size": hidden_size,
        "intermediate_size": 48,
        "num_hidden_layers": 2,
        "num_attention_heads": 4,
        "num_key_value_heads": 2,
        "max_position_embeddings": 2048,
        "bos_token_id": ids["<|endoftext|>"],
        "eos_token_id": ids["<|im_end|>"],
        "pad_token_id": ids["<|endoftext|>"],
    }


def build_tiny_qwen2_vl(folder: str | Path, seed: int = 0) -> Path:
    """A random Qwen2-VL (2 text layers, 2 vision blocks, ~0.1 M weights) with its processor, saved to ``folder``."""
    import torch
    from transformers import Qwen2VLConfig, Qwen2VLForConditionalGeneration, Qwen2VLProcessor
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import Qwen2VLImageProcessorPil
    from transformers.models.qwen2_vl.video_processing_qwen2_vl import Qwen2VLVideoProcessor

    folder = Path(folder)
    tokenizer = _qwen_tokenizer()
    ids = {token: tokenizer.convert_tokens_to_ids(token) for token in QWEN_SPECIAL_TOKENS}
    text = _qwen_text_config(tokenizer)
    # mrope_section splits head_dim / 2 (= 32 / 4 / 2 = 4) over time, height and width.
    text["rope_parameters"] = {"rope_type": "default", "rope_theta": 10000.0, "mrope_section": [2, 1, 1]}
    config = Qwen2VLConfig(
        text_config=text,
        vision_config={
            "depth": 2,
            "embed_dim": 32,
            "hidden_size": text["hidden_size"],
            "num_heads": 4,
            "mlp_ratio": 2,
            "patch_size": 14,
            "spatial_merge_size": 2,
            "temporal_patch_size": 2,
        },
        image_token_id=ids["<|image_pad|>"],
        video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"],
        vision_end_token_id=ids["<|vision_end|>"],
    )
    torch.manual_seed(seed)
    model = Qwen2VLForConditionalGeneration(config).eval()
    # Small images: at most 112 x 112 pixels -> at most 16 image tokens after the 2 x 2 merge.
    pixels = {"min_pixels": 56 * 56, "max_pixels": 112 * 112}
    processor = Qwen2VLProcessor(
        image_processor=Qwen2VLImageProcessorPil(**pixels),
        tokenizer=tokenizer,
        video_processor=Qwen2VLVideoProcessor(**pixels),
        chat_template=QWEN_CHAT_TEMPLATE,
    )
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


def build_tiny_causal_lm(folder: str | Path, seed: int = 0) -> Path:
    """A random Qwen2 causal LM (2 layers, ~30 k weights) with a ChatML template, saved to ``folder``."""
    import torch
    from transformers import Qwen2Config, Qwen2ForCausalLM

    folder = Path(folder)
    tokenizer = _qwen_tokenizer()
    tokenizer.chat_template = QWEN_CHAT_TEMPLATE
    torch.manual_seed(seed)
    model = Qwen2ForCausalLM(Qwen2Config(**_qwen_text_config(tokenizer))).eval()
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    return folder


# Grounding DINO's label words: whole words get one token each, anything else falls back to letters.
_LABEL_WORDS = (
    "car truck bus van pedestrian person man woman child cyclist bicycle motorcycle tree traffic light "
    "sign cone barrier trailer vehicle stroller dog road lane a the of"
)


def _bert_tokenizer() -> Any:
    import string

    from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, processors
    from transformers import BertTokenizerFast  # type: ignore[attr-defined]  # a lazy export transformers' stubs omit

    specials = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    pieces = list(string.punctuation) + list(string.ascii_lowercase + string.digits)
    pieces += [f"##{c}" for c in string.ascii_lowercase + string.digits] + _LABEL_WORDS.split()
    vocab = {token: i for i, token in enumerate(dict.fromkeys(specials + pieces))}
    tokenizer = Tokenizer(models.WordPiece(vocab=vocab, unk_token="[UNK]"))
    tokenizer.normalizer = normalizers.BertNormalizer(lowercase=True)
    tokenizer.pre_tokenizer = pre_tokenizers.BertPreTokenizer()
    tokenizer.decoder = decoders.WordPiece()
    tokenizer.post_processor = processors.TemplateProcessing(
        single="[CLS] $A [SEP]",
        pair="[CLS] $A [SEP] $B:1 [SEP]:1",
        special_tokens=[("[CLS]", vocab["[CLS]"]), ("[SEP]", vocab["[SEP]"])],
    )
    return BertTokenizerFast(
        tokenizer_object=tokenizer,
        unk_token="[UNK]",
        pad_token="[PAD]",
        cls_token="[CLS]",
        sep_token="[SEP]",
        mask_token="[MASK]",
    )


def build_tiny_grounding_dino(folder: str | Path, seed: int = 0, num_queries: int = 12) -> Path:
    """A random Grounding DINO (Swin backbone, 1-layer BERT, ~0.2 M weights) with its processor, saved to ``folder``."""
    import torch
    from transformers import (
        BertConfig,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoProcessor,
        SwinConfig,
    )
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import GroundingDinoImageProcessorPil

    folder = Path(folder)
    tokenizer = _bert_tokenizer()
    config = GroundingDinoConfig(
        backbone_config=SwinConfig(  # type: ignore[call-arg]  # out_features/out_indices: set via kwargs, unstubbed
            image_size=64,
            patch_size=4,
            embed_dim=8,
            depths=[1, 1, 1, 1],
            num_heads=[1, 1, 1, 1],
            window_size=4,
            out_features=["stage2", "stage3", "stage4"],
            out_indices=[2, 3, 4],
        ),
        text_config=BertConfig(
            vocab_size=len(tokenizer),
            hidden_size=32,
            num_hidden_layers=1,
            num_attention_heads=2,
            intermediate_size=32,
            max_position_embeddings=64,
        ),
        d_model=32,  # GroupNorm(32, d_model) needs a multiple of 32
        encoder_layers=1,
        decoder_layers=2,  # the shared box heads tie layer 0 to the others: at least 2
        encoder_ffn_dim=32,
        decoder_ffn_dim=32,
        encoder_attention_heads=2,
        decoder_attention_heads=2,
        num_queries=num_queries,
        encoder_n_points=2,
        decoder_n_points=2,
        max_text_len=32,
    )
    torch.manual_seed(seed)
    model = GroundingDinoForObjectDetection(config).eval()
    processor = GroundingDinoProcessor(
        image_processor=GroundingDinoImageProcessorPil(size={"shortest_edge": 64, "longest_edge": 96}),
        tokenizer=tokenizer,
    )
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder
