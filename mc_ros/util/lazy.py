"""Lazy package namespaces (PEP 562): a package re-exports names of its modules, imported on
first use, so that ``import mc_ros.X`` costs only what is used (numba, scipy, mcap, yaml load
with the modules that need them).

In a package's ``__init__``::

    _EXPORTS = {"read_bag": "reader", ...}   # name -> the submodule that defines it
    __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)

with the same names imported under ``if TYPE_CHECKING:`` for type checkers. ``from PACKAGE
import NAME`` and ``PACKAGE.NAME`` work as with eager imports; any submodule is an attribute
too (``PACKAGE.SUBMODULE`` imports it).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str], names: Iterable[str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: ``exports`` maps each re-exported name to
    its submodule (relative to ``package``); ``names`` is the package's ``__all__``. A name is
    imported on first use and then kept in the package's namespace."""
    listed = tuple(names)

    def __getattr__(name: str) -> object:
        namespace = vars(sys.modules[package])
        if name in exports:
            value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        else:
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(listed))

    return __getattr__, __dir__
