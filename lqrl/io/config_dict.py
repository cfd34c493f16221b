"""One ``to_dict`` / ``from_dict`` for every frozen configuration dataclass.

:class:`ConfigDict` gives a dataclass a plain-JSON form: tuples become lists,
nested configuration dataclasses nested dicts; :meth:`ConfigDict.from_dict`
inverts it, validating through the constructor and refusing unknown keys by
name.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, TypeVar

from lqrl._validation import fail

__all__ = ["ConfigDict"]

T = TypeVar("T", bound="ConfigDict")


class ConfigDict:
    """Mixin for frozen dataclasses: :meth:`to_dict` and :meth:`from_dict`."""

    #: Keys :meth:`from_dict` ignores (bookkeeping written beside the fields).
    _ignored_keys: typing.ClassVar[frozenset[str]] = frozenset()

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, ConfigDict):
                v = v.to_dict()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls: type[T], data: dict[str, Any]) -> T:
        """Inverse of :meth:`to_dict`, validated like the constructor."""
        if not isinstance(data, dict):
            raise fail(cls.__name__, "a dict of its fields", type(data).__name__)
        hints = typing.get_type_hints(cls)
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - names - cls._ignored_keys)
        if unknown:
            raise fail(cls.__name__, f"only the keys {sorted(names)}", unknown)
        kwargs: dict[str, Any] = {}
        for name in names & set(data):
            v, hint = data[name], hints.get(name)
            if isinstance(hint, type) and issubclass(hint, ConfigDict):
                v = hint.from_dict(v)
            elif isinstance(v, list):
                v = tuple(v)
            kwargs[name] = v
        return cls(**kwargs)
