"""Odometry methods by name: what `ionet evaluate --method` chooses from.

A method is registered in one line, either as the function itself or, to keep heavy imports
(onnxruntime, model files) out of evaluations that do not use it, as "module:function",
imported on first use:

    register("ionet", "ionet.core.baselines.ionet_method:ionet")
"""

from __future__ import annotations

import importlib

from ionet.core.baselines.base import Method


class Methods:
    """Names to methods; entries given as "module:function" are imported when first asked for."""

    def __init__(self) -> None:
        self._methods: dict[str, Method | str] = {}

    def register(self, name: str, method: Method | str) -> None:
        """Make `method` available as `name`; a name can be registered once."""
        if not name.strip() or "," in name:
            raise ValueError(f"method name {name!r} must be non-empty and hold no comma")
        if name in self._methods:
            raise ValueError(f"method {name!r} is already registered")
        if isinstance(method, str) and not all(method.partition(":")[::2]):
            raise ValueError(f"{method!r} is not of the form 'module:function'")
        self._methods[name] = method

    def names(self) -> list[str]:
        return sorted(self._methods)

    def get(self, name: str) -> Method:
        """The method registered as `name`, imported first if it was registered by path."""
        try:
            entry = self._methods[name]
        except KeyError:
            raise KeyError(f"unknown method {name!r}; one of {', '.join(self.names())}") from None
        if isinstance(entry, str):
            module, _, attr = entry.partition(":")
            entry = getattr(importlib.import_module(module), attr)
            self._methods[name] = entry
        return entry


METHODS = Methods()
register = METHODS.register
method_names = METHODS.names
get_method = METHODS.get
