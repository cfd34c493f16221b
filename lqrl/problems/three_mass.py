"""A three-mass oscillator: three carts in a chain of springs and dampers, pushed at the first.

The six-state benchmark plant of lqrl (six states, one input), for scaling
studies. Cart 1 is tied to a wall by a spring ``k`` and damper ``c``, and
each cart to the next by the same spring and damper; the force ``F`` acts on
cart 1. With positions ``p_i`` and speeds ``v_i``,

.. math::

    m \\dot v_1 &= F - k p_1 - k (p_1 - p_2) - c v_1 - c (v_1 - v_2) \\\\
    m \\dot v_2 &= -k (p_2 - p_1) - k (p_2 - p_3) - c (v_2 - v_1) - c (v_2 - v_3) \\\\
    m \\dot v_3 &= -k (p_3 - p_2) - c (v_3 - v_2)

The continuous model is discretised with a zero-order hold by python-control.
The control task is to bring all three carts to rest at their spring
equilibria. The physics, the box, the reward and the reference scores are in
``docs/problems.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from lqrl._validation import check_positive
from lqrl.problems.problem import Problem, grid_states

__all__ = [
    "THREE_MASS_X0",
    "ThreeMassParameters",
    "three_mass_continuous",
    "three_mass_problem",
    "three_mass_system",
]

#: Half-widths of the state box: three positions (m), three speeds (m/s).
STATE_HIGH: tuple[float, ...] = (0.5, 0.5, 0.5, 4.0, 4.0, 4.0)

#: The score's initial states: {-0.25, 0, 0.25} m for each position, at rest (27 states).
THREE_MASS_X0: np.ndarray = grid_states(
    [[-0.25, 0.0, 0.25]] * 3 + [[0.0]] * 3)
THREE_MASS_X0.setflags(write=False)


@dataclass(frozen=True)
class ThreeMassParameters:
    """Physical parameters of the three-mass oscillator (SI units).

    Attributes
    ----------
    m : float
        Mass of each cart (kg).
    k : float
        Stiffness of each spring (N/m).
    c : float
        Viscous damping of each damper (N s/m).
    """

    m: float = 1.0
    k: float = 50.0
    c: float = 0.2

    def __post_init__(self) -> None:
        for name in ("m", "k"):
            check_positive(name, getattr(self, name))
        check_positive("c", self.c, allow_zero=True)

    def stiffness_matrix(self) -> np.ndarray:
        """``K`` with ``m dv/dt = -K p - (c/k) K v + e_1 F`` (N/m)."""
        return self.k * np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])


def three_mass_continuous(params: ThreeMassParameters | None = None) -> control.StateSpace:
    """Continuous-time three-mass model ``dx/dt = A x + B u``, outputs = states.

    Parameters
    ----------
    params : ThreeMassParameters, optional

    Returns
    -------
    control.StateSpace
        States ``[p1, p2, p3 (m), v1, v2, v3 (m/s)]``, input ``force (N)``.
    """
    p = params or ThreeMassParameters()
    stiff = p.stiffness_matrix()
    damp = stiff * (p.c / p.k)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-stiff / p.m, -damp / p.m]])
    B = np.array([[0.0], [0.0], [0.0], [1.0 / p.m], [0.0], [0.0]])
    names = ["p1", "p2", "p3", "v1", "v2", "v3"]
    return control.ss(A, B, np.eye(6), np.zeros((6, 1)), states=names, inputs=["force"],
                      outputs=names, name="three_mass")


def three_mass_system(params: ThreeMassParameters | None = None,
                      dt: float = 0.01) -> control.StateSpace:
    """Discrete three-mass model (zero-order hold at ``dt``), outputs = states.

    Parameters
    ----------
    params : ThreeMassParameters, optional
    dt : float
        Sampling period (s); 10 ms gives about 50 samples per period of the
        fastest mode (12.5 rad/s with the defaults).

    Returns
    -------
    control.StateSpace
    """
    dt = check_positive("dt", dt)
    return control.c2d(three_mass_continuous(params), dt, method="zoh")


def three_mass_problem(
    params: ThreeMassParameters | None = None,
    *,
    dt: float = 0.01,
    gamma: float = 0.98,
    actions: tuple[float, ...] = (-10.0, 0.0, 10.0),
) -> Problem:
    """The three-mass benchmark problem: bring the chain to rest.

    State box ``[-0.5, 0.5]³ m × [-4, 4]³ m/s`` (from the score grid the saturated
    LQR stays inside it), input ``[-10, 10]`` N,
    reward ``-x^T diag(10, 10, 10, 1, 1, 1) x - 0.001 u²``, ``γ = 0.98``,
    discrete actions ``{-10, 0, 10}`` and the score grid :data:`THREE_MASS_X0`.

    Parameters
    ----------
    params : ThreeMassParameters, optional
    dt : float
    gamma : float
    actions : tuple of float

    Returns
    -------
    Problem
    """
    high = np.array(STATE_HIGH)
    return Problem(
        system=three_mass_system(params, dt),
        Q=np.diag([10.0, 10.0, 10.0, 1.0, 1.0, 1.0]),
        R=np.array([[0.001]]),
        gamma=gamma,
        state_low=-high,
        state_high=high,
        input_low=np.array([-10.0]),
        input_high=np.array([10.0]),
        actions=np.asarray(actions, dtype=float)[:, None],
        eval_states=THREE_MASS_X0,
        name="three_mass",
        state_units=("m", "m", "m", "m/s", "m/s", "m/s"),
        input_units=("N",),
        rbf_sizes=(4, 4, 4, 4, 4, 4),
    )
