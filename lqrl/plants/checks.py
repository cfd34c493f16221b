"""The plant conformance checker: every rule of ``docs/plants.md``, each by name.

:func:`plant_violations` runs a battery of checks on a plant and returns every
broken rule as a :class:`Violation`; :func:`check_plant` raises one
:class:`~lqrl.errors.InvalidParameterError` listing them all. Each rule has a
short id (``step-returns-copy``) and the section of ``docs/plants.md`` that
states it (``docs/plants.md#step``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl._validation import check_int, check_seed
from lqrl.errors import InvalidParameterError, LqrlError, PlantError

__all__ = ["RULES", "Violation", "check_plant", "plant_violations"]

#: The documentation page that states the rules.
DOC = "docs/plants.md"

#: Rule id -> (section anchor of ``docs/plants.md``, what the rule requires).
RULES: dict[str, tuple[str, str]] = {
    "protocol": ("protocol", "a plant has dt, state_bounds, input_bounds, reset, step and close"),
    "dt": ("dt", "dt must be a finite float > 0"),
    "state-bounds": ("bounds", "state_bounds must be a (low, high) pair of finite 1-D float "
                               "arrays of equal shape with low < high"),
    "input-bounds": ("bounds", "input_bounds must be a (low, high) pair of finite 1-D float "
                               "arrays of equal shape with low < high"),
    "reset-returns-state": ("reset", "reset(x0) must return the state as a float array of "
                                     "shape (nstates,)"),
    "reset-uses-x0": ("reset", "reset(x0) must start from x0 and return it"),
    "reset-returns-copy": ("reset", "reset() must return a new array, not the plant's state "
                                    "buffer"),
    "reset-rejects-bad-x0": ("errors", "reset() must raise lqrl.InvalidParameterError for an "
                                       "x0 of the wrong shape, non-finite or outside the box"),
    "step-returns-state": ("step", "step(u) must return the next state as a float array of "
                                   "shape (nstates,)"),
    "step-returns-copy": ("step", "step() must return a new array, not the plant's state "
                                  "buffer"),
    "step-in-box": ("step", "step() must saturate (or wrap) the state to state_bounds"),
    "step-finite": ("errors", "a non-finite state must raise lqrl.PlantError, not be returned"),
    "step-rejects-bad-u": ("errors", "step() must raise lqrl.InvalidParameterError for a u of "
                                     "the wrong shape, non-finite or outside the box"),
    "accepts-valid": ("errors", "reset() and step() must accept every finite state and input "
                                "inside the boxes"),
    "error-types": ("errors", "bad states and inputs must raise lqrl.InvalidParameterError and "
                              "failures of the plant lqrl.PlantError, not other exceptions"),
    "deterministic": ("determinism", "reset to the same x0 and the same inputs must replay the "
                                     "same states"),
    "close-idempotent": ("close", "close() must be callable more than once"),
    "context-manager": ("close", "a plant's __enter__ must return the plant itself"),
}


@dataclass(frozen=True)
class Violation:
    """One broken rule of the plant protocol.

    Attributes
    ----------
    rule : str
        Short rule id, a key of :data:`RULES` (e.g. ``"step-returns-copy"``).
    message : str
        What the plant did.
    section : str
        Where the rule is stated, e.g. ``"docs/plants.md#step"``.
    """

    rule: str
    message: str
    section: str

    def __str__(self) -> str:
        return f"[{self.rule}] {self.message} ({self.section})"


class _Collector:
    """Records violations, at most one per rule (the first found)."""

    def __init__(self) -> None:
        self.found: dict[str, Violation] = {}

    def add(self, rule: str, detail: str) -> None:
        if rule not in self.found:
            anchor, summary = RULES[rule]
            self.found[rule] = Violation(rule, f"{summary}; {detail}", f"{DOC}#{anchor}")


def _desc(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _bounds(out: _Collector, plant: Any, attr: str, rule: str) -> tuple[np.ndarray, ...] | None:
    """The ``(low, high)`` pair of ``plant.<attr>`` as float arrays, or None (violation)."""
    try:
        pair = getattr(plant, attr)
    except Exception as exc:  # a user plant may raise anything
        out.add(rule, f"reading {attr} raised {_desc(exc)}")
        return None
    if not isinstance(pair, tuple) or len(pair) != 2:
        out.add(rule, f"got {type(pair).__name__} {pair!r}")
        return None
    try:
        lo, hi = (np.asarray(b, dtype=float) for b in pair)
    except (TypeError, ValueError):
        out.add(rule, f"got non-numeric bounds {pair!r}")
        return None
    if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
        out.add(rule, f"got shapes {lo.shape} and {hi.shape}")
        return None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        out.add(rule, f"got non-finite bounds low={lo.tolist()}, high={hi.tolist()}")
        return None
    if not np.all(lo < hi):
        out.add(rule, f"got low={lo.tolist()} not below high={hi.tolist()}")
        return None
    return lo, hi


def _state(out: _Collector, rule: str, what: str, x: Any, n: int) -> np.ndarray | None:
    """``x`` if it is a float array of shape (n,), else None after recording ``rule``."""
    if not isinstance(x, np.ndarray) or x.shape != (n,) or not np.issubdtype(x.dtype, np.floating):
        shape = getattr(x, "shape", None)
        out.add(rule, f"{what} returned {type(x).__name__} of shape {shape} and dtype "
                      f"{getattr(x, 'dtype', None)}, expected float ndarray of shape ({n},)")
        return None
    return x


class _Stop(Exception):
    """A check cannot go on (the plant refused a valid call)."""


def _call(out: _Collector, what: str, fn: Callable[[], Any]) -> Any:
    """``fn()``; any exception of a valid call is a violation that stops the run."""
    try:
        return fn()
    except Exception as exc:  # a user plant may raise anything
        out.add("accepts-valid", f"{what} raised {_desc(exc)}")
        raise _Stop from exc


def _run(out: _Collector, plant: Any, x0: np.ndarray, us: np.ndarray, box: tuple[np.ndarray, ...],
         mutate_at: int | None = None) -> np.ndarray:
    """States of ``reset(x0)`` then ``step(u)`` for ``us``; with ``mutate_at = k`` the
    array returned by call ``k`` (0 = reset) is overwritten by the caller."""
    slo, shi = box
    n = slo.size
    x = _call(out, f"reset({x0.tolist()})", lambda: plant.reset(x0.copy()))
    if _state(out, "reset-returns-state", "reset()", x, n) is None:
        raise _Stop
    traj = [x.copy()]
    if mutate_at == 0:
        x[...] = np.where(x == slo, shi, slo)
    for k, u in enumerate(us, start=1):
        x = _call(out, f"step({u.tolist()}) from a valid state", lambda u=u: plant.step(u.copy()))
        if _state(out, "step-returns-state", "step()", x, n) is None:
            raise _Stop
        if not np.all(np.isfinite(x)):
            out.add("step-finite", f"step {k} returned {x.tolist()} without raising PlantError")
            raise _Stop
        if np.any((x < slo) | (x > shi)):
            out.add("step-in-box", f"step {k} returned {x.tolist()} outside "
                                   f"[{slo.tolist()}, {shi.tolist()}]")
        traj.append(x.copy())
        if mutate_at == k:
            x[...] = np.where(x == slo, shi, slo)
    return np.array(traj)


def _expect_refusal(out: _Collector, rule: str, what: str, fn: Callable[[], Any]) -> None:
    """``fn()`` must raise InvalidParameterError (PlantError tolerated)."""
    try:
        fn()
    except (InvalidParameterError, PlantError):
        return
    except LqrlError as exc:
        out.add("error-types", f"{what} raised {_desc(exc)}; raise lqrl.InvalidParameterError")
        return
    except Exception as exc:  # a user plant may raise anything
        out.add("error-types", f"{what} raised {_desc(exc)}, not an lqrl error; raise "
                               "lqrl.InvalidParameterError for a bad state or input (or "
                               "lqrl.PlantError for a failure of the plant)")
        return
    out.add(rule, f"{what} was accepted")


def _dynamic(out: _Collector, plant: Any, rng: np.random.Generator, steps: int,
             sbox: tuple[np.ndarray, ...], ibox: tuple[np.ndarray, ...]) -> None:
    """The checks that call reset and step."""
    slo, shi = sbox
    ilo, ihi = ibox
    n, m = slo.size, ilo.size
    x0 = rng.uniform(slo, shi)
    us = rng.uniform(ilo, ihi, size=(steps, m))

    def attempt(*args: Any, **kw: Any) -> np.ndarray | None:
        # a run that cannot go on is recorded; the other checks still run
        try:
            return _run(out, plant, *args, **kw)
        except _Stop:
            return None

    first = attempt(x0, us, sbox)
    if first is not None and not np.allclose(first[0], x0, rtol=1e-12, atol=1e-12):
        out.add("reset-uses-x0", f"reset({x0.tolist()}) returned {first[0].tolist()}")
    again = attempt(x0, us, sbox)
    if first is not None and again is not None:
        if not np.array_equal(first, again):
            k = int(np.flatnonzero(np.any(first != again, axis=1))[0])
            out.add("deterministic", f"the replay differs first at call {k}: "
                                     f"{first[k].tolist()} then {again[k].tolist()}")
        elif steps >= 2:
            for k, rule in ((0, "reset-returns-copy"), (1, "step-returns-copy")):
                mutated = attempt(x0, us[:2], sbox, mutate_at=k)
                if mutated is not None and not np.array_equal(mutated[k + 1:], first[k + 1:3]):
                    what = "reset()" if k == 0 else "step()"
                    out.add(rule, f"overwriting the array {what} returned changed the next "
                                  f"state from {first[k + 1].tolist()} to "
                                  f"{mutated[k + 1].tolist()}")
    # the corners, with the extreme inputs: saturation must hold there too
    attempt(shi.copy(), np.tile(ihi, (steps, 1)), sbox)
    attempt(slo.copy(), np.tile(ilo, (steps, 1)), sbox)
    mid = (slo + shi) / 2
    for bad, why in ((np.zeros(n + 1), "of shape (n + 1,)"), (np.full(n, np.nan), "of NaNs"),
                     (shi + (shi - slo), "outside the box")):
        _expect_refusal(out, "reset-rejects-bad-x0", f"reset({bad.tolist()}) (an x0 {why})",
                        lambda bad=bad: plant.reset(bad))
    for bad, why in ((np.zeros(m + 1), "of shape (m + 1,)"), (np.full(m, np.nan), "of NaNs"),
                     (ihi + (ihi - ilo), "above input_high"),
                     (ilo - (ihi - ilo), "below input_low")):
        try:
            _call(out, f"reset({mid.tolist()})", lambda: plant.reset(mid.copy()))
        except _Stop:
            return
        _expect_refusal(out, "step-rejects-bad-u", f"step({bad.tolist()}) (a u {why})",
                        lambda bad=bad: plant.step(bad))


def _closing(out: _Collector, plant: Any) -> None:
    """``close()`` twice, and the context-manager protocol if the plant has it."""
    if hasattr(plant, "__enter__") and hasattr(plant, "__exit__"):
        try:
            with plant as entered:
                if entered is not plant:
                    out.add("context-manager", f"__enter__ returned {entered!r}")
        except Exception as exc:  # a user plant may raise anything
            out.add("context-manager", f"the with block raised {_desc(exc)}")
    for _ in range(2):
        try:
            plant.close()
        except Exception as exc:  # a user plant may raise anything
            out.add("close-idempotent", f"close() raised {_desc(exc)} when called again")
            return


def plant_violations(plant: Any, rng: np.random.Generator | int | None = 0, steps: int = 50,
                     *, close: bool = False) -> list[Violation]:
    """Every rule of the plant protocol that ``plant`` breaks, without raising.

    Parameters
    ----------
    plant : object
        The plant to check (see ``docs/plants.md``).
    rng : numpy.random.Generator or int or None
        Source of the random initial state and inputs.
    steps : int
        Steps per simulated run (at least 2 for the aliasing checks).
    close : bool
        Also check ``close()`` (twice) and the context-manager protocol; the plant
        is closed afterwards. By default the plant is left open and usable.

    Returns
    -------
    list of Violation
        Empty when the plant conforms; at most one violation per rule, in the
        order of :data:`RULES`.
    """
    gen = check_seed("rng", rng)
    steps = check_int("steps", steps, 1)
    out = _Collector()
    missing = [a for a in ("dt", "state_bounds", "input_bounds", "reset", "step", "close")
               if not hasattr(plant, a)]
    missing += [a for a in ("reset", "step", "close")
                if a not in missing and not callable(getattr(plant, a))]
    if missing:
        out.add("protocol", f"{type(plant).__name__} lacks {missing}")
        return list(out.found.values())
    try:
        dt = plant.dt
    except Exception as exc:  # a user plant may raise anything
        dt = exc
    if isinstance(dt, bool) or not isinstance(dt, float) or not (np.isfinite(dt) and dt > 0):
        out.add("dt", f"got {type(dt).__name__} {dt!r}")
    sbox = _bounds(out, plant, "state_bounds", "state-bounds")
    ibox = _bounds(out, plant, "input_bounds", "input-bounds")
    if sbox is not None and ibox is not None:
        _dynamic(out, plant, gen, steps, sbox, ibox)
    if close:
        _closing(out, plant)
    order = list(RULES)
    return sorted(out.found.values(), key=lambda v: order.index(v.rule))


def check_plant(plant: Any, rng: np.random.Generator | int | None = 0, steps: int = 50,
                *, close: bool = False) -> None:
    """Check that ``plant`` honours the plant protocol of ``docs/plants.md``.

    Parameters
    ----------
    plant : object
        The plant to check.
    rng : numpy.random.Generator or int or None
        Source of the random initial state and inputs.
    steps : int
        Steps per simulated run.
    close : bool
        Also check ``close()`` and the context-manager protocol (closes the plant).

    Raises
    ------
    InvalidParameterError
        Listing every broken rule, one per line, as ``[rule-id] what the rule
        requires; what the plant did (docs/plants.md#section)``; the list is
        also the exception's ``violations`` attribute.

    See Also
    --------
    plant_violations : the same checks, returning the list instead of raising.
    """
    found = plant_violations(plant, rng, steps, close=close)
    if found:
        lines = "\n".join(f"  {v}" for v in found)
        err = InvalidParameterError(
            f"plant: expected a plant that honours the plant protocol ({DOC}), got "
            f"{type(plant).__name__} breaking {len(found)} rule(s):\n{lines}")
        err.violations = tuple(found)  # type: ignore[attr-defined]
        raise err
