"""Lazy attributes for a package's ``__init__`` (PEP 562; the scientific-Python SPEC 1
pattern): the public names are listed, their modules imported on first use.

>>> __getattr__, __dir__, __all__ = attach("qarm_ctrl.linear", {"hover_trim": "trim"})
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def attach(package: str, names: Mapping[str, str]) -> tuple[Callable, Callable, list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package`` whose public ``names`` map to
    the submodule (relative to the package) that defines each."""

    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{names[name]}"), name)
        importlib.import_module(package).__dict__[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(names) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__, list(names)
