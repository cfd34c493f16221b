"""Sphinx configuration of lqrl's documentation site.

One site: the Markdown guides (``docs/*.md``, read by MyST), the API reference
generated from the numpydoc docstrings (``docs/api/index.rst`` runs
``autosummary`` recursively over the package, so a new module appears without
an edit here), the command-line reference generated from the argparse parsers
(``sphinx-argparse``) and the examples gallery (``sphinx-gallery``), which
executes ``examples/*.py`` at build time and shows their output and figures.

Build (warnings are errors, cross-references checked)::

    python -m sphinx -W --keep-going -n -b html docs docs/_build/html
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path
from types import ModuleType

import lqrl

sys.path.insert(0, str(Path(__file__).parent / "_ext"))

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
    "myst_parser",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
    "lqrl_schemas",   # docs/_ext: the curve.csv and run.json tables, from the writer
]

root_doc = "index"
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
templates_path = ["api/_templates"]
exclude_patterns = ["_build", "figures", "**/.ipynb_checkpoints", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.json",
                    "auto_examples/*.md5", "sg_execution_times.rst"]

# -- MyST: the guides are Markdown; $...$ is math, headings get anchors -------------
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
# A link to a file outside the site (CHANGELOG.md, a README of models/) is a warning,
# and warnings are errors: the guides link pages of the site, name files as `code`.
# Markdown links resolve against the site's documents and the Python and standard
# domains only (not sphinx-argparse's command domain, which cannot resolve them).
myst_ref_domains = ["std", "py", "math"]

# -- the examples gallery: every examples/*.py runs at build time ------------------
sphinx_gallery_conf = {
    "examples_dirs": ["../examples"],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r".*\.py$",        # execute every example ...
    "ignore_pattern": r"compare_deep_rl\.py$",   # ... but the deep-RL one (SAC, ~1,500 CPU-s)
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": False,      # every failing example is reported, then the build fails
    "only_warn_on_example_error": False,
    "show_memory": False,
    "matplotlib_animations": False,
}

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
html_title = f"lqrl {release}"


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
