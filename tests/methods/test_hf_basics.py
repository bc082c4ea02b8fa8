"""The transformers backend's parts that need no torch: lazy imports, option checks, templates, label prompts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from llmrg_data.errors import InputError

REPO = Path(__file__).resolve().parents[2]


# -- no torch needed -------------------------------------------------------------------------
def test_importing_the_backend_module_imports_no_torch():
    code = (
        "import sys; import methods.backends.hf, methods.backends.hf_tiny, methods.backends.factory; "
        "print(sorted(m for m in ('torch', 'transformers', 'torchvision') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert result.stdout.strip() == "[]"


def test_missing_models_extra_is_one_line_naming_the_extra(monkeypatch):
    from methods.backends import hf

    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ImportError
    with pytest.raises(InputError) as caught:
        hf.load_chat_model("/models/some-llm")
    assert caught.value.path == "/models/some-llm"
    assert "backend 'hf' needs torch and transformers" in caught.value.message
    assert "pip install 'llmrg-data[models]'" in caught.value.message
    with pytest.raises(InputError, match=r"needs torch and transformers"):
        hf.load_detector("/models/gdino")


def test_bad_options_are_refused_before_loading_anything():
    from methods.backends.hf import load_chat_model, load_detector

    with pytest.raises(InputError, match=r"kind must be one of llm, vlm, got 'vision'"):
        load_chat_model("/models/x", kind="vision")
    with pytest.raises(InputError, match=r"batch_size must be a positive integer, got 0"):
        load_chat_model("/models/x", batch_size=0)
    with pytest.raises(InputError, match=r"box_threshold must be a number in \[0, 1\], got 1.5"):
        load_detector("/models/x", box_threshold=1.5)
    with pytest.raises(InputError, match=r"text_threshold must be a number in \[0, 1\], got 'high'"):
        load_detector("/models/x", text_threshold="high")


def test_label_prompt_cleans_dedupes_and_spans():
    from methods.backends.hf import _label_prompt

    cleaned, originals, text, spans = _label_prompt(["Car", " traffic  light ", "car", "", "st. bus"])
    assert cleaned == ["car", "traffic light", "st bus"]
    assert originals == ["Car", "traffic  light", "st. bus"]
    assert text == "car. traffic light. st bus."
    assert [text[a:b] for a, b in spans] == cleaned
    assert _label_prompt([" ", ""]) == ([], [], "", [])


def test_chat_template_resolution(tmp_path):
    from methods.backends.hf import GEMMA_CHAT_TEMPLATE, resolve_chat_template

    where = tmp_path / "model"
    assert resolve_chat_template("gemma", "own", None, where) == GEMMA_CHAT_TEMPLATE
    assert resolve_chat_template("{{ messages }}", "own", None, where) == "{{ messages }}"
    file = tmp_path / "template.jinja"
    file.write_text("{% for m in messages %}{{ m.content }}{% endfor %}")
    assert resolve_chat_template(str(file), None, None, where) == file.read_text()
    assert resolve_chat_template(None, "own template", "gemma3", where) == "own template"
    assert resolve_chat_template(None, None, "gemma3_text", where) == GEMMA_CHAT_TEMPLATE
    with pytest.raises(InputError, match=r"has no chat template: pass chat_template"):
        resolve_chat_template(None, None, "llama", where)
    with pytest.raises(InputError, match=r"neither a Jinja template, a file, nor a built-in \(gemma\)"):
        resolve_chat_template("no-such-template", None, None, where)
