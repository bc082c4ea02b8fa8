"""The method registry: every plugin under the entry-point group ``llmrg_data.methods``.

Another package adds a method by declaring, in its own ``pyproject.toml``::

    [project.entry-points."llmrg_data.methods"]
    my-method = "my_package.module:MyMethod"      # a subclass of methods.base.Method

The built-ins are registered the same way in this project's ``pyproject.toml`` (the only list of
them: after adding one there, reinstall the project so its metadata carries the new entry point).

    names = available()                   # {"center": "methods.baselines:Center", ...}
    cls = load_method("llm-rg")           # the Method subclass
    infos = method_infos()                # MethodInfo per method, sorted by name
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from llmrg_data.errors import InputError
from methods.base import Method, MethodInfo

ENTRY_POINT_GROUP = "llmrg_data.methods"


def available() -> dict[str, str]:
    """Registered method name -> ``module:attribute`` (the installed entry points)."""
    return dict(sorted((ep.name, ep.value) for ep in entry_points(group=ENTRY_POINT_GROUP)))


def _import(target: str) -> object:
    module_name, _, attribute = target.partition(":")
    obj: object = importlib.import_module(module_name)
    for part in attribute.split(".") if attribute else []:
        obj = getattr(obj, part)
    return obj


def load_method(name: str) -> type[Method]:
    """The Method subclass registered as ``name``; InputError for an unknown or broken plugin."""
    names = available()
    if name not in names:
        raise InputError(None, f"unknown method {name!r} (registered: {', '.join(names)})")
    target = names[name]
    try:
        cls = _import(target)
    except Exception as error:  # noqa: BLE001 - a broken third-party plugin is reported, not raised
        raise InputError(None, f"method {name!r} ({target}) failed to load: {type(error).__name__}: {error}") from None
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise InputError(None, f"method {name!r} ({target}) is not a subclass of methods.base.Method")
    if cls.name != name:
        raise InputError(None, f"method {name!r} ({target}) declares name {cls.name!r}")
    return cls


def method_infos() -> list[MethodInfo]:
    """One :class:`MethodInfo` per registered method (roles as needed with default options)."""
    infos = []
    for name, target in available().items():
        cls = load_method(name)
        defaults = {key: option.default for key, option in cls.options.items()}
        infos.append(
            MethodInfo(
                name=name,
                version=cls.version,
                description=cls.description,
                roles=tuple(cls.roles(defaults)),
                entry_point=target,
                options=dict(cls.options),
            )
        )
    return infos
