"""The registry of benchmark problems, by name.

``lqrl train --problem NAME`` and ``lqrl lqr --problem NAME`` look problems up
here. Each :class:`ProblemEntry` builds its :class:`~lqrl.problems.problem.Problem` and
carries the learner settings recommended for it (:meth:`ProblemEntry.recommended_config`):
the RBF grid sizes above all, chosen so that a run fits a 2-core machine.

================  ======  ======  ==========  =======================================
name              states  inputs  RBF grid    model
================  ======  ======  ==========  =======================================
dc_motor          2       1       9 × 9       the paper's DC motor
two_inertia       3       1       5 × 5 × 5   motor, flexible shaft, load
pendulum_swingup  2       1       11 × 11     pendulum swing-up (nonlinear plant)
cart_pole         4       1       5⁴          linearised cart-pole, upright
three_mass        6       1       4⁶          three carts on springs (scaling study)
================  ======  ======  ==========  =======================================
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from lqrl._validation import fail
from lqrl.learning.config import LSPIConfig

if TYPE_CHECKING:
    from lqrl.problems.problem import Problem

__all__ = [
    "DEFAULT_PROBLEM",
    "PROBLEMS",
    "ProblemEntry",
    "axis_labels",
    "get_entry",
    "get_problem",
    "problem_names",
]

#: The problem used when none is named: the paper's.
DEFAULT_PROBLEM: str = "dc_motor"


@dataclass(frozen=True)
class ProblemEntry:
    """A named benchmark problem and the settings recommended for learning on it.

    Attributes
    ----------
    name : str
        Registry key (also ``Problem.name``).
    title : str
        A short human-readable label for reports.
    build : callable or str
        ``build()`` returns a new :class:`~lqrl.problems.problem.Problem`; or the
        ``"module:function"`` of such a function, imported at the first
        :meth:`problem` (so listing the registry imports no model).
    sizes : tuple of int
        Recommended RBF grid sizes, one per state.
    """

    name: str
    title: str
    build: Callable[[], Problem] | str
    sizes: tuple[int, ...]

    def problem(self) -> Problem:
        """A new instance of the problem (with ``rbf_sizes`` = :attr:`sizes` if its
        builder set none)."""
        build = self.build
        if isinstance(build, str):
            module, _, name = build.partition(":")
            build = getattr(importlib.import_module(module), name)
        problem = build()
        if problem.rbf_sizes is None:
            problem = dataclasses.replace(problem, rbf_sizes=self.sizes)
        return problem

    def recommended_config(self, **overrides: Any) -> LSPIConfig:
        """The paper's :class:`~lqrl.learning.config.LSPIConfig` with this problem's grid
        sizes (and twice as many improvement samples as RBFs where the paper's 1,000
        would be fewer).

        Parameters
        ----------
        **overrides
            Any other :class:`~lqrl.learning.config.LSPIConfig` field, e.g. ``n_samples=500``.

        Returns
        -------
        LSPIConfig
        """
        known = {f.name for f in dataclasses.fields(LSPIConfig)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise fail("overrides", f"LSPIConfig fields ({sorted(known)})", unknown)
        n_rbf = math.prod(self.sizes)      # eq. (12) needs more samples than RBFs
        samples = LSPIConfig().n_samples if n_rbf < LSPIConfig().n_samples else 2 * n_rbf
        return LSPIConfig(**{"sizes": self.sizes, "n_samples": samples, **overrides})


def axis_labels(problem: Problem) -> tuple[list[str], list[str]]:
    """``"NAME xI [UNIT]"`` per state and ``"NAME u [UNIT]"`` per input of ``problem``,
    from its system's labels and its ``state_units`` / ``input_units`` (no brackets
    for an empty unit)."""
    units = (problem.state_units, problem.input_units)
    sys = problem.system

    def label(names: list[str], unit: tuple[str, ...], symbol: str, count: int) -> list[str]:
        out = []
        for i, name in enumerate(names):
            sym = symbol if count == 1 and symbol == "u" else f"{symbol}{i + 1}"
            text = f"{name} {sym}" if not name.startswith(f"{symbol}[") else sym
            out.append(f"{text} [{unit[i]}]" if i < len(unit) and unit[i] else text)
        return out

    return (label(list(sys.state_labels), units[0], "x", problem.nstates),
            label(list(sys.input_labels), units[1], "u", problem.ninputs))


PROBLEMS: Mapping[str, ProblemEntry] = MappingProxyType({
    "dc_motor": ProblemEntry("dc_motor", "DC motor",
                             "lqrl.problems.dc_motor:dc_motor_problem", (9, 9)),
    "two_inertia": ProblemEntry("two_inertia", "Two-inertia drive",
                                "lqrl.problems.two_inertia:two_inertia_problem", (5, 5, 5)),
    # 11 x 11: the swing-up policy is bang-bang with switching curves across the
    # whole box; an odd count puts a centre on zero speed (the periodic angle's 11
    # centres are spread round the circle from -pi, none on the upright)
    "pendulum_swingup": ProblemEntry("pendulum_swingup", "Inverted pendulum swing-up",
                                     "lqrl.problems.pendulum:pendulum_swingup_problem",
                                     (11, 11)),
    # 5^4 = 625 RBFs, 1,875 Q-function basis functions: a 600-s run fits 1 GiB
    "cart_pole": ProblemEntry("cart_pole", "Cart-pole (linearised)",
                              "lqrl.problems.cart_pole:cart_pole_problem", (5, 5, 5, 5)),
    # 4^6 = 4,096 RBFs, 12,288 Q-function basis functions (about 3 GiB): scaling study
    "three_mass": ProblemEntry("three_mass", "Three-mass oscillator",
                               "lqrl.problems.three_mass:three_mass_problem",
                               (4, 4, 4, 4, 4, 4)),
})


def problem_names() -> tuple[str, ...]:
    """The registered problem names, in registry order."""
    return tuple(PROBLEMS)


def get_entry(name: str) -> ProblemEntry:
    """The registry entry called ``name``.

    Raises
    ------
    InvalidParameterError
        If no problem has that name; the message lists the registered names.
    """
    if not isinstance(name, str) or name not in PROBLEMS:
        raise fail("problem", f"one of {list(PROBLEMS)}", name)
    return PROBLEMS[name]


def get_problem(name: str = DEFAULT_PROBLEM) -> Problem:
    """A new instance of the problem called ``name`` (see :data:`PROBLEMS`)."""
    return get_entry(name).problem()


def __getattr__(name: str) -> Any:
    """``UNITS`` (deprecated: use ``Problem.state_units`` and ``input_units``): the units
    of every registry problem, built on use."""
    if name == "UNITS":
        built = {key: entry.problem() for key, entry in PROBLEMS.items()}
        return MappingProxyType({key: (p.state_units, p.input_units) for key, p in built.items()})
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
