"""Sphinx configuration for lqrl's API reference.

The reference is generated from the numpydoc docstrings: ``docs/api/index.rst``
runs ``autosummary`` recursively over the package, so a new module appears in
the reference without an edit here. The hand-written guides stay Markdown
files next to this one (``docs/*.md``); Sphinx reads only ``.rst`` sources.

Build (warnings are errors)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

import lqrl

project = "lqrl"
author = "lqrl developers"
copyright = "lqrl developers, MIT licence"
release = lqrl.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
]

root_doc = "api/index"
source_suffix = {".rst": "restructuredtext"}
templates_path = ["api/_templates"]
exclude_patterns = ["_build", "figures", "**/.ipynb_checkpoints"]

# One stub page per module, written at build time into docs/api/generated/.
autosummary_generate = True
autosummary_imported_members = False
# A package's page documents only what its own modules define (not what
# ``__all__`` re-exports), so each object is described once, at its home.
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
autodoc_member_order = "bysource"

numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_title = f"lqrl {release} API reference"


def _exports(package: ModuleType) -> list[str]:
    """``~home.name`` of every object a package re-exports in ``__all__``.

    ``home`` is the module that defines the object (where its description
    is), written relative to ``package`` when it lies inside it, as
    autosummary asks of items on a module's own page. Data such as
    ``__version__`` is left out.
    """
    items = []
    for name in getattr(package, "__all__", ()):
        obj = getattr(package, name)
        home = getattr(obj, "__module__", None)
        if not isinstance(home, str) or not hasattr(obj, "__qualname__"):
            continue
        if home == package.__name__ or not home.startswith("lqrl"):
            continue  # described on this page already, or not lqrl's
        home = home.removeprefix(package.__name__ + ".")
        items.append(f"~{home}.{obj.__qualname__}")
    return items


def _package_exports() -> dict[str, list[str]]:
    """:func:`_exports` of lqrl and of each of its sub-packages."""
    packages = [lqrl]
    for info in pkgutil.walk_packages(lqrl.__path__, "lqrl."):
        if info.ispkg:
            packages.append(importlib.import_module(info.name))
    return {p.__name__: _exports(p) for p in packages}


autosummary_context = {"exports": _package_exports()}
