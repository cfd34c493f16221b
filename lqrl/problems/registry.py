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
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from lqrl._validation import fail
from lqrl.learning.config import LSPIConfig
from lqrl.problems.cart_pole import cart_pole_problem
from lqrl.problems.dc_motor import dc_motor_problem
from lqrl.problems.pendulum import pendulum_swingup_problem
from lqrl.problems.problem import Problem
from lqrl.problems.three_mass import three_mass_problem
from lqrl.problems.two_inertia import two_inertia_problem

__all__ = [
    "DEFAULT_PROBLEM",
    "PROBLEMS",
    "UNITS",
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
    build : callable
        ``build()`` returns a new :class:`~lqrl.problems.problem.Problem`.
    sizes : tuple of int
        Recommended RBF grid sizes, one per state.
    """

    name: str
    title: str
    build: Callable[[], Problem]
    sizes: tuple[int, ...]

    def problem(self) -> Problem:
        """A new instance of the problem."""
        return self.build()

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


#: SI units of the registry problems' states and inputs (for figures and exports).
UNITS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = MappingProxyType({
    "dc_motor": (("rad", "rad/s"), ("V",)),
    "two_inertia": (("rad", "rad/s", "rad/s"), ("V",)),
    "pendulum_swingup": (("rad", "rad/s"), ("V",)),
    "cart_pole": (("m", "m/s", "rad", "rad/s"), ("N",)),
    "three_mass": (("m", "m", "m", "m/s", "m/s", "m/s"), ("N",)),
})


def axis_labels(problem: Problem) -> tuple[list[str], list[str]]:
    """``"NAME xI [UNIT]"`` per state and ``"NAME u [UNIT]"`` per input of ``problem``,
    from its system's labels and :data:`UNITS` (no unit for problems not listed)."""
    units = UNITS.get(problem.name, ((), ()))
    sys = problem.system

    def label(names: list[str], unit: tuple[str, ...], symbol: str, count: int) -> list[str]:
        out = []
        for i, name in enumerate(names):
            sym = symbol if count == 1 and symbol == "u" else f"{symbol}{i + 1}"
            text = f"{name} {sym}" if not name.startswith(f"{symbol}[") else sym
            out.append(f"{text} [{unit[i]}]" if i < len(unit) else text)
        return out

    return (label(list(sys.state_labels), units[0], "x", problem.nstates),
            label(list(sys.input_labels), units[1], "u", problem.ninputs))


PROBLEMS: Mapping[str, ProblemEntry] = MappingProxyType({
    "dc_motor": ProblemEntry("dc_motor", "DC motor", dc_motor_problem, (9, 9)),
    "two_inertia": ProblemEntry("two_inertia", "Two-inertia drive", two_inertia_problem,
                                (5, 5, 5)),
    # 11 x 11: the swing-up policy is bang-bang with switching curves across the
    # whole box; an odd count puts a centre on zero speed (the periodic angle's 11
    # centres are spread round the circle from -pi, none on the upright)
    "pendulum_swingup": ProblemEntry("pendulum_swingup", "Inverted pendulum swing-up",
                                     pendulum_swingup_problem, (11, 11)),
    # 5^4 = 625 RBFs, 1,875 Q-function basis functions: a 600-s run fits 1 GiB
    "cart_pole": ProblemEntry("cart_pole", "Cart-pole (linearised)", cart_pole_problem,
                              (5, 5, 5, 5)),
    # 4^6 = 4,096 RBFs, 12,288 Q-function basis functions (about 3 GiB): scaling study
    "three_mass": ProblemEntry("three_mass", "Three-mass oscillator", three_mass_problem,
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
