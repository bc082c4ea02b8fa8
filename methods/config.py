"""The run config: one TOML file plus command-line overrides, resolved and checked.

    [run]-level keys (top level of the file):
    fallback = "highest_score"        # none | highest_score | largest (for failed answers)
    batch_size = 64                   # rows per method call (and per fsync of the output)
    images = "/data/talk2car"         # the folder image_path is relative to
    cache_dir = "auto"                # captions and detections; auto: OUT's folder/.llmrg-cache; "": off
    limit = 100                       # only the first N rows of the data

    [options]                         # the method's own options (llmrg-data methods --verbose)
    use_3d = true

    [prompts]                         # optional: your own template files, by template name
    llm_rg_select = "my_select.txt"

    [llm] / [vlm] / [captioner] / [detector]   # backends, see methods.backends.factory

    config = load_config("run.toml")                       # dict, InputError on bad TOML
    config = load_config("paper/llm-rg")                   # a shipped config (methods/configs/), by name
    config = merge(config, parse_overrides(["options.use_3d=true", "llm.concurrency=4"]))
    resolved = resolve_config(method_cls, config, source="run.toml")

Relative paths in a config file (``images``, ``cache_dir``, ``[prompts]``, a local model's
``path``) are relative to the file's folder; on the command line, to the working directory.
The resolved config (every default filled in) is written into the run metadata.

Shipped configs (``methods/configs/paper/*.toml``, one per row of the paper's tables, see
docs/methods.md) name their models with values that start with ``FILL IN``: a run whose config
still holds one stops with one line naming the key (``--set llm.path=/models/...`` fills it).
"""

from __future__ import annotations

import copy
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from methods.backends.factory import OPERATIONAL_KEYS, resolve_section
from methods.base import Method
from methods.records import FALLBACKS, ROLES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

RUN_DEFAULTS: dict[str, Any] = {
    "method": None,
    "fallback": "highest_score",
    "batch_size": 64,
    "images": None,
    "cache_dir": "auto",
    "limit": None,
}
SECTIONS = ("options", "prompts", "llm", "vlm", "captioner", "detector")
CONFIGS_DIR = Path(__file__).resolve().parent / "configs"
PLACEHOLDER = "FILL IN"  # how a shipped config marks a value the user must give
RUN_OPERATIONAL = frozenset({"batch_size", "images", "cache_dir", "limit"})
OPERATIONAL_OPTIONS = frozenset({"stage_batch"})  # method options that change speed, not answers


def shipped_configs() -> dict[str, Path]:
    """The configs shipped with the package by name (``paper/llm-rg`` -> its file)."""
    return {p.relative_to(CONFIGS_DIR).with_suffix("").as_posix(): p for p in sorted(CONFIGS_DIR.rglob("*.toml"))}


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML run config: a file, else a shipped config by name (``paper/llm-rg``)."""
    path = Path(path)
    if not path.is_file():
        shipped = shipped_configs()
        name = path.with_suffix("").as_posix() if path.suffix == ".toml" else path.as_posix()
        if name not in shipped:
            names = ", ".join(shipped) or "none"
            raise InputError(path, f"config file not found (nor a shipped config; shipped: {names})")
        path = shipped[name]
    try:
        with open(path, "rb") as handle:
            config = tomllib.load(handle)
    except tomllib.TOMLDecodeError as error:
        raise InputError(path, f"not valid TOML ({error})") from None
    return _relative_to(config, path.resolve().parent)


def _relative_to(config: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Relative paths in a config file (images, cache_dir, prompts, local model folders) mean its folder."""

    def fix(value: Any) -> Any:
        if isinstance(value, str) and value.startswith(PLACEHOLDER):
            return value
        if isinstance(value, str) and value and value != "auto" and not Path(value).expanduser().is_absolute():
            return str(folder / value)
        return value

    for key in ("images", "cache_dir"):
        if key in config:
            config[key] = fix(config[key])
    if isinstance(config.get("prompts"), dict):
        config["prompts"] = {name: fix(value) for name, value in config["prompts"].items()}
    for role in ROLES:
        section = config.get(role)
        if isinstance(section, dict) and "path" in section and section.get("backend", "hf") == "hf":
            section["path"] = fix(section["path"])
    return config


def _value(text: str) -> Any:
    """A command-line value: a TOML literal (number, bool, string, array), else the raw string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["options.use_3d=true", "batch_size=8"]`` -> a nested dict (values parsed as TOML literals)."""
    result: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(None, f"--set {item!r}: expected KEY=VALUE (e.g. options.use_3d=true)")
        parts = key.split(".")
        node = result
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(None, f"--set {item!r}: {part} is not a table")
        node[parts[-1]] = _value(value.strip())
    return result


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``override`` laid over ``base``, tables merged key by key."""
    result = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(result.get(key), Mapping):
            result[key] = merge(result[key], value)
        else:
            result[key] = copy.deepcopy(value)
    return result


def resolve_config(method: type[Method], config: Mapping[str, Any] | None, source: str = "config") -> dict[str, Any]:
    """Every key checked and defaulted: run keys, ``options``, ``prompts`` and the backends the method needs."""
    config = dict(config or {})
    unknown = sorted(set(config) - set(RUN_DEFAULTS) - set(SECTIONS))
    if unknown:
        known = sorted([*RUN_DEFAULTS, *SECTIONS])
        raise InputError(source, f"unknown keys {unknown} (known: {known})")
    for table_name in SECTIONS:
        if table_name in config and not isinstance(config[table_name], Mapping):
            raise InputError(source, f"{table_name} must be a table, got {config[table_name]!r}")
    if config.get("method") not in (None, method.name):
        raise InputError(source, f"config is for method {config['method']!r}, not {method.name!r}")
    resolved: dict[str, Any] = {key: config.get(key, default) for key, default in RUN_DEFAULTS.items()}
    resolved["method"] = method.name
    if resolved["fallback"] not in FALLBACKS:
        raise InputError(source, f"fallback must be one of {', '.join(FALLBACKS)}, got {resolved['fallback']!r}")
    batch_size = resolved["batch_size"]
    if not isinstance(batch_size, int) or isinstance(batch_size, bool) or batch_size < 1:
        raise InputError(source, f"batch_size must be a positive integer, got {batch_size!r}")
    limit = resolved["limit"]
    if limit is not None and (not isinstance(limit, int) or isinstance(limit, bool) or limit < 1):
        raise InputError(source, f"limit must be a positive integer, got {limit!r}")
    if resolved["cache_dir"] == "":
        resolved["cache_dir"] = None

    given = dict(config.get("options") or {})
    unknown = sorted(set(given) - set(method.options))
    if unknown:
        its_options = sorted(method.options) or "none"
        raise InputError(source, f"unknown options {unknown} for method {method.name!r} (its options: {its_options})")
    options = {name: given.get(name, option.default) for name, option in method.options.items()}
    for name, option in method.options.items():
        if option.required and options[name] is None:
            choices = f" (one of {', '.join(map(str, option.choices))})" if option.choices else ""
            raise InputError(source, f"method {method.name!r} needs options.{name}{choices}: {option.help}")
        problem = option.check(f"options.{name}", options[name])
        if problem:
            raise InputError(source, problem)
    resolved["options"] = options
    prompts = dict(config.get("prompts") or {})
    for name, value in prompts.items():
        if not isinstance(value, (str, Path)):
            raise InputError(source, f"prompts.{name} must be a file path, got {value!r}")
    resolved["prompts"] = {name: str(value) for name, value in prompts.items()}

    roles = method.roles(options)
    for role in ROLES:
        section = config.get(role)
        if role in roles:
            if not section:
                raise InputError(
                    source,
                    f"method {method.name!r} needs a {role} backend: give a [{role}] table or backends={{{role!r}: ...}}",
                )
            _check_filled(role, section, source)
            if role == "captioner" and section.get("backend", "openai" if "base_url" in section else "hf") == "hf":
                section = {"kind": "vlm", **section}  # a local captioner is a VLM
            resolved[role] = resolve_section(role, section, source)
    return resolved


def _check_filled(role: str, section: Mapping[str, Any], source: str) -> None:
    """One line naming the first ``FILL IN`` value of a backend table (a shipped config not yet completed)."""
    for key, value in section.items():
        if isinstance(value, str) and value.startswith(PLACEHOLDER):
            raise InputError(
                source,
                f"[{role}] {key} is not filled in ({value}): set it in a copy of the config, or set {role}.{key} in config=",
            )


def comparable(config: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a resolved config that decides the answers (operational keys dropped)."""
    result = {k: v for k, v in config.items() if k not in RUN_OPERATIONAL}
    if isinstance(result.get("options"), Mapping):
        result["options"] = {k: v for k, v in result["options"].items() if k not in OPERATIONAL_OPTIONS}
    for role in ROLES:
        if isinstance(result.get(role), Mapping):
            result[role] = {k: v for k, v in result[role].items() if k not in OPERATIONAL_KEYS}
    return result
