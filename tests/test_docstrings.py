"""Every public function and method documents its parameters (numpydoc), as
python-control's docstrings test checks its own.

Public: the names in ``__all__`` of ``lqrl`` and of its sub-packages' namespaces
(classes: their public methods and their constructor, documented in the class
docstring). A
function whose docstring has a ``Parameters`` section must list each parameter of
its signature there (``*args``/``**kwargs`` as ``*args``/``**kwargs`` or by their
bare name); one without the section must take no parameter beyond ``self``/``cls``
or be a one-line helper of at most one argument whose name its summary line uses.
"""

from __future__ import annotations

import importlib
import inspect

import pytest
from numpydoc.docscrape import NumpyDocString

#: The public namespaces: the scripting API and the sub-packages' (their ``__all__``).
NAMESPACES = ("lqrl", "lqrl.control", "lqrl.problems", "lqrl.plants", "lqrl.policies",
              "lqrl.evaluation", "lqrl.reproduction", "lqrl.export")


def _public():
    seen: set[int] = set()
    for space in NAMESPACES:
        module = importlib.import_module(space)
        for name in module.__all__:
            obj = getattr(module, name, None)
            if id(obj) in seen or not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            seen.add(id(obj))
            qual = f"{obj.__module__}.{obj.__qualname__}"
            yield qual, obj, obj.__doc__
            if not inspect.isclass(obj):
                continue
            for attr, member in vars(obj).items():
                if attr.startswith("_") or isinstance(member, (type, property)):
                    continue
                func = member.__func__ if isinstance(member, (classmethod, staticmethod)) \
                    else member
                if inspect.isfunction(func):        # an override inherits its doc
                    yield f"{qual}.{attr}", func, inspect.getdoc(getattr(obj, attr))


def _documented(doc: str) -> set[str]:
    parsed = NumpyDocString(inspect.cleandoc(doc))
    names: set[str] = set()
    for section in ("Parameters", "Other Parameters", "Attributes"):
        for entry in parsed[section]:
            for name in entry.name.split(","):
                name = name.strip()
                names |= {name, name.lstrip("*")}
    return names


def _parameters(obj) -> list[inspect.Parameter]:
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    return [p for n, p in sig.parameters.items() if n not in ("self", "cls")]


CASES = list(_public())


@pytest.mark.parametrize("qualname,obj,doc", CASES, ids=[c[0] for c in CASES])
def test_parameters_are_documented(qualname: str, obj, doc: str | None) -> None:
    params = _parameters(obj)
    if inspect.isclass(obj) and (("__init__" not in vars(obj) and not hasattr(
            obj, "__dataclass_fields__")) or not obj.__init__.__module__.startswith("lqrl")):
        return                          # inherits a documented constructor (or a Protocol's)
    if not params:
        return
    assert doc, f"{qualname} has parameters {[p.name for p in params]} but no docstring"
    documented = _documented(doc)
    if not documented:
        summary = inspect.cleandoc(doc).splitlines()[0]
        if len(params) == 1 and f"``{params[0].name}``" in summary:
            return                                 # a one-line helper naming its argument
        pytest.fail(f"{qualname}: no Parameters section for {[p.name for p in params]}")
    missing = [p.name for p in params if p.name not in documented]
    assert not missing, f"{qualname}: parameters not documented: {missing}"


def test_cli_help_text_is_the_attributes_section() -> None:
    import dataclasses

    from lqrl.cli.options import field_docs
    from lqrl.learning.config import LSPIConfig
    from lqrl.training import TrainConfig

    for cls in (LSPIConfig, TrainConfig):
        docs = field_docs(cls)
        assert set(docs) == {f.name for f in dataclasses.fields(cls)}, cls
        assert all(docs.values()), cls
    assert field_docs(LSPIConfig)["k_theta"] == (
        "Transitions between two policy improvements (K_θ = 100).")
    assert "``" not in field_docs(LSPIConfig)["regularization"]

    class Box:
        """A box.

        Attributes
        ----------
        low, high : float
            The bounds, in ``m``.
        """

    assert field_docs(Box) == {"low": "The bounds, in m.", "high": "The bounds, in m."}
