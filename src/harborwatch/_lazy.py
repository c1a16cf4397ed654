"""Lazy attributes for package ``__init__`` modules, so ``import harborwatch`` stays light.

A package lists ``name -> (module, attribute)`` (attribute ``None`` for the module itself) and sets
``__getattr__ = lazy_getattr(__name__, table, globals())``; the first access imports and caches the value.
"""

from __future__ import annotations

import importlib
from typing import Callable, Mapping, MutableMapping, Optional


def lazy_getattr(package: str, table: Mapping[str, tuple[str, Optional[str]]],
                 namespace: MutableMapping[str, object]) -> Callable[[str], object]:
    """A module-level ``__getattr__`` for ``package`` that resolves the names in ``table`` on first use.

    Module names starting with ``.`` are relative to ``package``.
    """

    def __getattr__(name: str) -> object:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module_name, attr = table[name]
        module = importlib.import_module(module_name, package if module_name.startswith(".") else None)
        value = module if attr is None else getattr(module, attr)
        namespace[name] = value
        return value

    return __getattr__
