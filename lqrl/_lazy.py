"""PEP 562 lazy attributes: a package's public names imported at first use.

A package lists its names in a table ``name -> module`` and gets its
``__getattr__`` and ``__dir__`` from :func:`lazy_attributes`; ``import
package`` then imports none of the modules (nor their heavy dependencies:
python-control, SciPy's signal processing, CasADi, matplotlib, numba) until a
name is used. Adding a public name is one table entry.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_attributes"]


def lazy_attributes(package: str, table: Mapping[str, str],
                    fallback: Callable[[str], Any] | None = None,
                    extra: Iterable[str] = ()) -> tuple[Callable[[str], Any],
                                                          Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` resolving the names of ``table``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    table : mapping of str to str
        Public name -> the module defining it (an absolute module name).
    fallback : callable, optional
        ``fallback(name)`` for a name neither in ``table`` nor a sub-module (e.g. a
        moved name resolved with a DeprecationWarning); it raises AttributeError
        for an unknown one. Without it such a name raises AttributeError.
    extra : iterable of str
        More names :func:`dir` lists.

    Returns
    -------
    tuple of callables
        The module-level ``__getattr__`` and ``__dir__``. A resolved name is
        stored in the package's namespace, so it is looked up once.
    """
    def __getattr__(name: str) -> Any:
        home = table.get(name)
        module = sys.modules[package]
        if home is not None:
            value = getattr(importlib.import_module(home), name)
            setattr(module, name, value)
            return value
        if not name.startswith("__") and importlib.util.find_spec(
                f"{package}.{name}") is not None:
            return importlib.import_module(f"{package}.{name}")   # a sub-module
        if fallback is not None:
            return fallback(name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *table, *extra})

    return __getattr__, __dir__
