"""Small input checks shared by the public constructors.

Each check raises :class:`~lqrl.errors.InvalidParameterError` with a message of
the form ``"<name>: expected <what>, got <value>"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from lqrl.errors import InvalidParameterError


def _short(value: Any) -> str:
    """A one-line, bounded rendering of ``value`` for error messages."""
    if isinstance(value, (np.ndarray, list, tuple)):
        try:
            text = np.array2string(np.asarray(value), threshold=12, precision=6,
                                   max_line_width=10_000, separator=", ")
        except (TypeError, ValueError):
            text = repr(value)
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= 200 else text[:197] + "..."


def fail(name: str, expected: str, got: Any) -> InvalidParameterError:
    """Build the standard error for parameter ``name``."""
    return InvalidParameterError(f"{name}: expected {expected}, got {_short(got)}")


def as_matrix(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape.

    ``None`` entries of ``shape`` accept any length along that axis.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise fail(name, "a numeric array", value) from exc
    want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + (
        ",)" if len(shape) == 1 else ")")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise InvalidParameterError(f"{name}: expected shape {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise fail(name, "finite values", arr)
    return arr


def as_bounds(
    name: str, low: Any, high: Any, size: int | None = None,
    names: tuple[str, str] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate a box ``[low, high]``: finite vectors of equal size with ``low < high``.

    ``name`` is the box's label (e.g. ``"state bounds"``); the two vectors are
    reported as ``names`` (default ``"state_low"``/``"state_high"`` from it).
    """
    if names is None:
        base = name.removesuffix(" bounds").replace(" ", "_")
        names = (f"{base}_low", f"{base}_high")
    lo = as_matrix(names[0], np.atleast_1d(np.asarray(low, dtype=float)), (size,))
    hi = as_matrix(names[1], np.atleast_1d(np.asarray(high, dtype=float)), (lo.size,))
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        i = int(bad[0])
        raise InvalidParameterError(
            f"{name}: expected {names[0]} < {names[1]} in every dimension, got "
            f"{names[0]}[{i}]={lo[i]:g} >= {names[1]}[{i}]={hi[i]:g}"
        )
    return lo, hi


def check_gamma(gamma: Any) -> float:
    """Validate a discount factor in ``[0, 1)``."""
    try:
        g = float(gamma)
    except (TypeError, ValueError) as exc:
        raise fail("gamma", "a number in [0, 1)", gamma) from exc
    if not (0.0 <= g < 1.0):
        raise fail("gamma", "a number in [0, 1)", gamma)
    return g


def check_int(name: str, value: Any, minimum: int) -> int:
    """Validate an integer ``>= minimum`` (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise fail(name, f"an integer >= {minimum}", value)
    if value < minimum:
        raise fail(name, f"an integer >= {minimum}", value)
    return int(value)


def check_seed(name: str, seed: Any) -> np.random.Generator:
    """A Generator from ``seed``: None, an int >= 0, a SeedSequence or a Generator."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, np.random.SeedSequence) or (
        isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0
    ):
        return np.random.default_rng(seed)
    raise fail(name, "None, an integer >= 0, a SeedSequence or a numpy Generator", seed)


def check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """Validate a finite positive (or non-negative) real number."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise fail(name, "a positive number", value) from exc
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise fail(name, "a non-negative number" if allow_zero else "a positive number", value)
    return v


def check_sizes(name: str, sizes: Sequence[int] | int, ndim: int | None = None) -> tuple[int, ...]:
    """Validate grid sizes: integers >= 2, one per dimension."""
    seq = (sizes,) if isinstance(sizes, (int, np.integer)) else tuple(sizes)
    if ndim is not None and len(seq) != ndim:
        raise fail(name, f"{ndim} grid sizes (one per state dimension)", list(seq))
    if not seq:
        raise fail(name, "at least one grid size", list(seq))
    for s in seq:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 2:
            raise fail(name, "integer grid sizes >= 2", list(seq))
    return tuple(int(s) for s in seq)


def check_periodic(name: str, periodic: Sequence[bool] | None, ndim: int,
                   per: str = "dimension") -> tuple[bool, ...]:
    """Validate periodic flags: ``ndim`` booleans (None: no periodic dimension)."""
    if periodic is None:
        return (False,) * ndim
    if len(periodic) != ndim or not all(isinstance(v, (bool, np.bool_)) for v in periodic):
        raise fail(name, f"{ndim} booleans (one per {per})", periodic)
    return tuple(bool(v) for v in periodic)
