"""Command-line options generated from the configuration dataclasses.

Every field of a configuration dataclass (:class:`~lqrl.learning.config.LSPIConfig`,
...) becomes an option ``--field-name`` with its type, its default and the
help text of its ``Attributes`` entry in the class docstring, so the CLI
cannot drift from the config: the dataclass is the one source of both.
Options the user did not give stay ``None`` and leave the base configuration
(e.g. a problem's recommended one) as it is.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
import typing
from typing import Any

__all__ = ["add_config_options", "config_from_args", "field_docs"]


def field_docs(cls: type) -> dict[str, str]:
    """The text of each entry of the numpydoc ``Attributes`` section of ``cls``'s docstring,
    without reST markup (parsed by :class:`numpydoc.docscrape.NumpyDocString`).

    An entry naming several fields (``low, high : float``) gives each of them its
    text.
    """
    from numpydoc.docscrape import NumpyDocString

    out: dict[str, str] = {}
    for entry in NumpyDocString(inspect.getdoc(cls) or "")["Attributes"]:
        text = re.sub(r"``|:\w+:`~?|`", "", " ".join(line.strip() for line in entry.desc))
        for name in entry.name.split(","):
            if name.strip():
                out[name.strip()] = text.strip()
    return out


def _parse_tuple(value: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in value.replace("x", ",").split(",") if v.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers such as 9,9, got {value!r}") from exc


def _parse_box(value: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    try:
        low, high = value.split(":")
        return (tuple(float(v) for v in low.split(",")),
                tuple(float(v) for v in high.split(",")))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected LOW1,LOW2,...:HIGH1,HIGH2,... such as -0.5,-3:0.5,3, got {value!r}"
        ) from exc


def _kind(hint: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        inner = typing.get_args(hint)
        if inner and typing.get_origin(inner[0]) is tuple:
            return _parse_box
        return _parse_tuple
    if hint is bool:
        return bool
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return _kind(args[0]) if len(args) == 1 else str
    return hint if hint in (int, float, str) else str


def add_config_options(parser: argparse.ArgumentParser, cls: type, *,
                       exclude: tuple[str, ...] = (), title: str | None = None,
                       defaults: Any = None) -> None:
    """Add one option per field of the dataclass ``cls`` (defaults shown from ``defaults``,
    an instance, else the class's own)."""
    group = parser.add_argument_group(title or f"{cls.__name__} settings")
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    base = defaults if defaults is not None else None
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        kind = _kind(hints[f.name])
        if base is not None:
            default = getattr(base, f.name)
        elif f.default is not dataclasses.MISSING:
            default = f.default
        else:
            default = f.default_factory()  # type: ignore[misc]
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        text = f"{docs.get(f.name, '')} (default {shown})".strip().replace("%", "%%")
        flag = "--" + f.name.replace("_", "-")
        if kind is bool:
            group.add_argument(flag, dest=f"cfg_{f.name}", action=argparse.BooleanOptionalAction,
                               default=None, help=text)
        else:
            group.add_argument(flag, dest=f"cfg_{f.name}", type=kind, default=None,
                               metavar=f.name.upper(), help=text)


def config_from_args(base: Any, args: argparse.Namespace) -> Any:
    """``base`` with the fields the user gave on the command line replaced."""
    given = {f.name: getattr(args, f"cfg_{f.name}") for f in dataclasses.fields(base)
             if getattr(args, f"cfg_{f.name}", None) is not None}
    return dataclasses.replace(base, **given) if given else base
