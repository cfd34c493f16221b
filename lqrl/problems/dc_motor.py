"""The DC motor of the paper (Section IV-A), built from its physical parameters.

The two-state model neglects the armature inductance:
``dα/dt = ω``, ``dω/dt = -(b/J + K²/(R J)) ω + K/(R J) u``. It is discretised
with a zero-order hold at ``dt = 0.005 s`` by python-control.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from lqrl._validation import check_positive
from lqrl.problems.problem import Problem, grid_states

__all__ = ["PAPER_X0", "DCMotorParameters", "dc_motor_problem", "dc_motor_system"]

#: The paper's grid of initial states for the score, X0 (45 states).
PAPER_X0: np.ndarray = grid_states(
    [
        [-np.pi, -np.pi / 2, 0.0, np.pi / 2, np.pi],
        np.pi * np.array([-10, -5, -2, -1, 0, 1, 2, 5, 10], dtype=float),
    ]
)
PAPER_X0.setflags(write=False)


@dataclass(frozen=True)
class DCMotorParameters:
    """Physical parameters of the DC motor (SI units).

    Attributes
    ----------
    J : float
        Rotor inertia (kg m²).
    b : float
        Viscous friction (N m s/rad).
    K : float
        Torque and back-EMF constant (N m/A).
    R : float
        Armature resistance (Ω).
    L : float
        Armature inductance (H); neglected by the two-state model.
    """

    J: float = 3.24e-5
    b: float = 3.0e-6
    K: float = 53.6e-3
    R: float = 9.50
    L: float = 0.84e-3

    def __post_init__(self) -> None:
        for name in ("J", "K", "R", "L"):
            check_positive(name, getattr(self, name))
        check_positive("b", self.b, allow_zero=True)


def dc_motor_system(
    params: DCMotorParameters | None = None, dt: float = 0.005
) -> control.StateSpace:
    """Discrete two-state DC motor model (zero-order hold), outputs = states.

    Parameters
    ----------
    params : DCMotorParameters, optional
        Physical parameters; the paper's motor by default.
    dt : float
        Sampling period in seconds.

    Returns
    -------
    control.StateSpace
        Discrete model with states ``[angle (rad), velocity (rad/s)]`` and
        input ``voltage (V)``.
    """
    p = params or DCMotorParameters()
    dt = check_positive("dt", dt)
    a22 = -(p.b / p.J + p.K**2 / (p.R * p.J))
    b2 = p.K / (p.R * p.J)
    cont = control.ss([[0.0, 1.0], [0.0, a22]], [[0.0], [b2]], np.eye(2), np.zeros((2, 1)),
                      states=["angle", "velocity"], inputs=["voltage"],
                      outputs=["angle", "velocity"], name="dc_motor")
    return control.c2d(cont, dt, method="zoh")


def dc_motor_problem(
    params: DCMotorParameters | None = None,
    *,
    dt: float = 0.005,
    gamma: float = 0.95,
    actions: tuple[float, ...] = (-10.0, 0.0, 10.0),
) -> Problem:
    """The paper's DC motor problem.

    State box ``[-π, π] × [-16π, 16π]``, input ``[-10, 10]`` V, reward
    ``-x^T diag(5, 0.01) x - 0.01 u²``, ``γ = 0.95``, discrete actions
    ``{-10, 0, 10}`` and the score grid :data:`PAPER_X0`.

    Parameters
    ----------
    params : DCMotorParameters, optional
        Physical parameters (the paper's by default).
    dt : float
        Sampling period (s).
    gamma : float
        Discount factor.
    actions : tuple of float
        Discrete voltages of the Q-function approximator.

    """
    return Problem(
        system=dc_motor_system(params, dt),
        Q=np.diag([5.0, 0.01]),
        R=np.array([[0.01]]),
        gamma=gamma,
        state_low=np.array([-np.pi, -16 * np.pi]),
        state_high=np.array([np.pi, 16 * np.pi]),
        input_low=np.array([-10.0]),
        input_high=np.array([10.0]),
        actions=np.asarray(actions, dtype=float)[:, None],
        eval_states=PAPER_X0,
        name="dc_motor",
        state_units=("rad", "rad/s"),
        input_units=("V",),
        rbf_sizes=(9, 9),
    )
