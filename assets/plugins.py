"""Named factories with plug-ins: the registry behind ``load_grounder`` and ``load_grasp_planner``.

A registry maps names to factories, each a callable or a ``"module:attribute"`` string imported on
first use (so an optional component's heavy dependencies cost nothing until it is loaded); a name
that is not registered may itself be a plug-in, ``"package.module:ClassName"``. Errors name the kind
of thing asked for ("grounder", "grasp planner") and what is wrong.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

PLUGIN_FORM = "'package.module:ClassName'"


class PluginRegistry:
    """Factories of one ``kind`` by name; see the module doc."""

    def __init__(self, kind: str, factories: Mapping[str, Callable[..., Any] | str]) -> None:
        self.kind = kind
        self._factories: dict[str, Callable[..., Any] | str] = {}
        for name, factory in factories.items():
            self.register(name, factory)

    def register(self, name: str, factory: Callable[..., Any] | str, *, overwrite: bool = False) -> None:
        """Register ``factory`` (a callable, or ``"module:attribute"``) under ``name``."""
        if not isinstance(name, str) or not name or ":" in name:
            raise ValueError(f"{self.kind} name must be a non-empty string without ':', got {name!r}")
        if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
            raise ValueError(f"factory for {name!r} must be callable or 'module:attribute', got {factory!r}")
        if name in self._factories and not overwrite:
            raise ValueError(f"{self.kind} {name!r} is already registered (pass overwrite=True to replace it)")
        self._factories[name] = factory

    def names(self) -> tuple[str, ...]:
        """The registered names, sorted."""
        return tuple(sorted(self._factories))

    def __contains__(self, name: object) -> bool:
        return name in self._factories

    def factory(self, name: str) -> Callable[..., Any]:
        """The factory registered as ``name``, or the plug-in ``name`` names, imported."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")
        if name in self._factories:
            factory = self._factories[name]
        elif ":" in name:
            factory = name
        else:
            raise ValueError(
                f"unknown {self.kind} {name!r}; known: {', '.join(self.names())} (or give a plug-in as {PLUGIN_FORM})"
            )
        return import_attribute(factory) if isinstance(factory, str) else factory


def import_attribute(spec: str) -> Callable[..., Any]:
    """The callable ``"module:attribute.path"`` names; ValueError saying which part is missing."""
    module_name, _, attribute_path = spec.partition(":")
    if not module_name or not attribute_path:
        raise ValueError(f"plug-in must look like {PLUGIN_FORM}, got {spec!r}")
    try:
        target: Any = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"cannot import module {module_name!r} of plug-in {spec!r}: {error}") from error
    for part in attribute_path.split("."):
        if not hasattr(target, part):
            raise ValueError(f"plug-in {spec!r}: {target!r} has no attribute {part!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ValueError(f"plug-in {spec!r} is not callable")
    return target
