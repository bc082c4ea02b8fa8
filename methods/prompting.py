"""Prompt templates: versioned plain-text files in ``methods/prompts/``, hashed into the run metadata.

    store = PromptStore(overrides={"llm_rg_select": "my_select.txt"})   # optional user files
    prompt = store.get("llm_rg_select")          # Prompt(name, version, text, sha256, source)
    text = prompt.render(expression="...", objects="...")   # $name placeholders (string.Template)
    store.hashes()                               # {"llm_rg_select.v1": "<sha256>", ...} of those used

A built-in template is ``methods/prompts/NAME.vN.txt``; the highest N is used. Placeholders are
``$name`` / ``${name}`` (``$$`` for a literal dollar), so JSON braces need no escaping. A missing
value is an error, never an empty string.
"""

from __future__ import annotations

import hashlib
import re
import string
import threading
from dataclasses import dataclass
from pathlib import Path

from llmrg_data.errors import InputError

PROMPTS_DIR = Path(__file__).resolve().parent / "prompts"
_FILE = re.compile(r"^(?P<name>[a-z0-9_]+)\.v(?P<version>\d+)\.txt$")


@dataclass(frozen=True)
class Prompt:
    """One template: its name, version, text, the sha256 of its bytes and where it came from."""

    name: str
    version: str
    text: str
    sha256: str
    source: str

    @property
    def key(self) -> str:
        """``name.vN`` (or ``name.custom``), the key under ``prompt_hashes``."""
        return f"{self.name}.{self.version}"

    def render(self, **values: object) -> str:
        """The template with ``$name`` placeholders filled in; a missing value raises KeyError."""
        try:
            return string.Template(self.text).substitute({k: str(v) for k, v in values.items()})
        except KeyError as error:
            raise KeyError(f"prompt {self.key} needs a value for ${error.args[0]}") from None


def builtin_prompts() -> dict[str, Path]:
    """Built-in template name -> its newest file."""
    newest: dict[str, tuple[int, Path]] = {}
    for path in PROMPTS_DIR.glob("*.txt"):
        match = _FILE.match(path.name)
        if match:
            version = int(match["version"])
            if match["name"] not in newest or version > newest[match["name"]][0]:
                newest[match["name"]] = (version, path)
    return {name: path for name, (_, path) in sorted(newest.items())}


def _load(name: str, path: Path, version: str) -> Prompt:
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, f"prompt template {name!r} is not UTF-8 text") from None
    return Prompt(name=name, version=version, text=text, sha256=hashlib.sha256(data).hexdigest(), source=str(path))


class PromptStore:
    """Loads templates once, records which were used."""

    def __init__(self, overrides: dict[str, str | Path] | None = None) -> None:
        self._builtin = builtin_prompts()
        self._overrides = {name: Path(path) for name, path in (overrides or {}).items()}
        for name, path in self._overrides.items():
            if name not in self._builtin:
                known = ", ".join(self._builtin)
                raise InputError(path, f"prompt override for unknown template {name!r} (templates: {known})")
            if not path.is_file():
                raise InputError(path, f"prompt template file for {name!r} not found")
        self._loaded: dict[str, Prompt] = {}
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, object]:
        """Picklable (sent to Ray workers with the templates already loaded): the lock is left out."""
        return {key: value for key, value in self.__dict__.items() if key != "_lock"}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def get(self, name: str) -> Prompt:
        """The template ``name`` (a user override if one was given)."""
        with self._lock:
            if name not in self._loaded:
                if name in self._overrides:
                    self._loaded[name] = _load(name, self._overrides[name], "custom")
                elif name in self._builtin:
                    path = self._builtin[name]
                    version = "v" + _FILE.match(path.name)["version"]  # type: ignore[index]  # listed by _FILE
                    self._loaded[name] = _load(name, path, version)
                else:
                    raise KeyError(f"no prompt template {name!r}")
            return self._loaded[name]

    def hashes(self) -> dict[str, str]:
        """``{"name.vN": sha256}`` of every template loaded so far."""
        with self._lock:
            return {p.key: p.sha256 for p in sorted(self._loaded.values(), key=lambda p: p.name)}

    def sources(self) -> dict[str, str]:
        """``{"name.vN": path}`` of every template loaded so far."""
        with self._lock:
            return {p.key: p.source for p in self._loaded.values()}
