"""Chat templates: the model's own, a given one, or the family's built-in for files that carry none.

    text = resolve_chat_template(None, tokenizer.chat_template, "gemma3_text", where)   # Jinja text
    label = chat_template_source(None, tokenizer.chat_template, "gemma3_text")          # "builtin:gemma (...)"

Order: the run config's ``chat_template`` (a Jinja string, a file, or a built-in name such as
``"gemma"``), else the model's own (its tokenizer or processor config; a GGUF file's
``tokenizer.chat_template`` when transformers reads one), else the built-in template of the
model's family by ``model_type`` (Gemma's turn markers for ``gemma*``), else an error. The label
says which one was used; the run metadata records it with the template's sha256.
"""

from __future__ import annotations

from pathlib import Path

from llmrg_data.errors import InputError

# Gemma's chat template (as shipped with the Gemma 3 instruction-tuned tokenizers): the system
# message is folded into the first user turn, the assistant role is called "model".
GEMMA_CHAT_TEMPLATE = """{{ bos_token }}
{%- if messages[0]['role'] == 'system' -%}
    {%- if messages[0]['content'] is string -%}
        {%- set first_user_prefix = messages[0]['content'] + '\n\n' -%}
    {%- else -%}
        {%- set first_user_prefix = messages[0]['content'][0]['text'] + '\n\n' -%}
    {%- endif -%}
    {%- set loop_messages = messages[1:] -%}
{%- else -%}
    {%- set first_user_prefix = "" -%}
    {%- set loop_messages = messages -%}
{%- endif -%}
{%- for message in loop_messages -%}
    {%- if (message['role'] == 'user') != (loop.index0 % 2 == 0) -%}
        {{ raise_exception("Conversation roles must alternate user/assistant/user/assistant/...") }}
    {%- endif -%}
    {%- if (message['role'] == 'assistant') -%}
        {%- set role = "model" -%}
    {%- else -%}
        {%- set role = message['role'] -%}
    {%- endif -%}
    {{ '<start_of_turn>' + role + '\n' + (first_user_prefix if loop.first else "") }}
    {%- if message['content'] is string -%}
        {{ message['content'] | trim }}
    {%- elif message['content'] is iterable -%}
        {%- for item in message['content'] -%}
            {%- if item['type'] == 'image' -%}
                {{ '<start_of_image>' }}
            {%- elif item['type'] == 'text' -%}
                {{ item['text'] | trim }}
            {%- endif -%}
        {%- endfor -%}
    {%- else -%}
        {{ raise_exception("Invalid content type") }}
    {%- endif -%}
    {{ '<end_of_turn>\n' }}
{%- endfor -%}
{%- if add_generation_prompt -%}
    {{'<start_of_turn>model\n'}}
{%- endif -%}
"""
BUILTIN_TEMPLATES = {"gemma": GEMMA_CHAT_TEMPLATE}
# model_type -> built-in template, used when a model (a GGUF conversion) has none of its own.
FAMILY_TEMPLATES = {"gemma": "gemma", "gemma2": "gemma", "gemma3": "gemma", "gemma3_text": "gemma"}


def resolve_chat_template(chat_template: str | None, own: str | None, model_type: str | None, where: Path) -> str:
    """The template to render prompts with: the given one, else the model's own, else its family's built-in."""
    if chat_template is not None:
        text = str(chat_template)
        if text in BUILTIN_TEMPLATES:
            return BUILTIN_TEMPLATES[text]
        if "{{" in text or "{%" in text:
            return text
        file = Path(text).expanduser()
        if file.is_file():
            return file.read_text(encoding="utf-8")
        raise InputError(
            file, f"chat_template is neither a Jinja template, a file, nor a built-in ({', '.join(BUILTIN_TEMPLATES)})"
        )
    if own:
        return own
    family = FAMILY_TEMPLATES.get(str(model_type))
    if family:
        return BUILTIN_TEMPLATES[family]
    raise InputError(where, "the model has no chat template: pass chat_template (a Jinja string or file)")


def chat_template_source(chat_template: str | None, own: str | None, model_type: str | None) -> str:
    """Which template :func:`resolve_chat_template` uses, as the run metadata records it."""
    if chat_template is not None:
        text = str(chat_template)
        if text in BUILTIN_TEMPLATES:
            return f"builtin:{text} (given)"
        return "given (inline Jinja)" if "{{" in text or "{%" in text else f"given file {text}"
    if own:
        return "model's own"
    return f"builtin:{FAMILY_TEMPLATES.get(str(model_type))} (family {model_type}; the model carries none)"
