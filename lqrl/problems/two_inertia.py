"""A two-inertia drive: the paper's DC motor driving a load disc through a flexible shaft.

The second benchmark plant of lqrl (three states, one input). The motor is the
paper's (armature inductance neglected, as for :mod:`lqrl.problems.dc_motor`); its
shaft is coupled to a load inertia by a torsion rod of stiffness ``k`` and
internal damping ``d``. With the shaft twist ``Δθ = θ_m - θ_l`` and the two
speeds as the state,

.. math::

    \\dot{Δθ} &= ω_m - ω_l \\\\
    J_m \\dot ω_m &= \\frac{K}{R}(u - K ω_m) - b_m ω_m - k Δθ - d (ω_m - ω_l) \\\\
    J_l \\dot ω_l &= k Δθ + d (ω_m - ω_l) - b_l ω_l

The continuous model is discretised with a zero-order hold by python-control.
The control task is to bring the spinning, twisted drive to rest: all three
states to zero, without exciting the shaft resonance. The equations, the
parameter values and their sources are in ``models/two_inertia/README.md``
and ``docs/problems.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from lqrl._validation import check_positive
from lqrl.problems.problem import Problem, grid_states

__all__ = [
    "TWO_INERTIA_X0",
    "TwoInertiaParameters",
    "shaft_stiffness",
    "two_inertia_continuous",
    "two_inertia_problem",
    "two_inertia_system",
]

#: Half-widths of the state box: twist (rad), motor speed (rad/s), load speed (rad/s).
STATE_HIGH: tuple[float, float, float] = (1.0, 10 * math.pi, 10 * math.pi)

#: The score's initial states: {-0.5, 0, 0.5} rad × {-5π, 0, 5π}² rad/s (27 states),
#: half of the state box along every axis.
TWO_INERTIA_X0: np.ndarray = grid_states(
    [
        [-0.5, 0.0, 0.5],
        [-5 * math.pi, 0.0, 5 * math.pi],
        [-5 * math.pi, 0.0, 5 * math.pi],
    ]
)
TWO_INERTIA_X0.setflags(write=False)


def shaft_stiffness(shear_modulus: float, diameter: float, length: float) -> float:
    """Torsional stiffness ``G π d⁴ / (32 ℓ)`` (N m/rad) of a solid round rod.

    Parameters
    ----------
    shear_modulus : float
        Shear modulus ``G`` of the material (Pa); spring steel about 79 GPa.
    diameter : float
        Rod diameter ``d`` (m).
    length : float
        Free length ``ℓ`` of the rod between the two hubs (m).

    Returns
    -------
    float
        ``G J_p / ℓ`` with the polar second moment of area ``J_p = π d⁴ / 32``.
    """
    g = check_positive("shear_modulus", shear_modulus)
    dia = check_positive("diameter", diameter)
    ell = check_positive("length", length)
    return g * math.pi * dia**4 / (32.0 * ell)


@dataclass(frozen=True)
class TwoInertiaParameters:
    """Physical parameters of the two-inertia drive (SI units).

    The motor entries are the paper's DC motor; the defaults of the mechanics
    describe a spring-steel rod (1.0 mm diameter, 100 mm long, see
    :func:`shaft_stiffness`) driving a steel disc of 60 mm diameter and 5 mm
    thickness.

    Attributes
    ----------
    J_m : float
        Motor rotor inertia (kg m²).
    b_m : float
        Motor viscous friction (N m s/rad).
    K : float
        Motor torque and back-EMF constant (N m/A).
    R : float
        Armature resistance (Ω).
    J_l : float
        Load inertia (kg m²): ``m r² / 2`` of the disc, 0.111 kg and r = 30 mm.
    b_l : float
        Load bearing viscous friction (N m s/rad).
    k : float
        Torsional stiffness of the shaft (N m/rad): ``shaft_stiffness(79e9, 1e-3, 0.1)``.
    d : float
        Internal damping of the shaft (N m s/rad), about 2 % of critical damping
        ``2 sqrt(k J_m J_l / (J_m + J_l))`` of the shaft mode.
    """

    J_m: float = 3.24e-5
    b_m: float = 3.0e-6
    K: float = 53.6e-3
    R: float = 9.50
    J_l: float = 5.0e-5
    b_l: float = 5.0e-6
    k: float = 7.76e-2
    d: float = 5.0e-5

    def __post_init__(self) -> None:
        for name in ("J_m", "K", "R", "J_l", "k"):
            check_positive(name, getattr(self, name))
        for name in ("b_m", "b_l", "d"):
            check_positive(name, getattr(self, name), allow_zero=True)

    @property
    def resonance_frequency(self) -> float:
        """Undamped shaft-mode frequency ``sqrt(k (1/J_m + 1/J_l))`` (rad/s)."""
        return math.sqrt(self.k * (1.0 / self.J_m + 1.0 / self.J_l))


def two_inertia_continuous(params: TwoInertiaParameters | None = None) -> control.StateSpace:
    """Continuous-time two-inertia model ``dx/dt = A x + B u``, outputs = states.

    Parameters
    ----------
    params : TwoInertiaParameters, optional
        Physical parameters; the defaults of :class:`TwoInertiaParameters`.

    Returns
    -------
    control.StateSpace
        States ``[twist (rad), motor speed (rad/s), load speed (rad/s)]``,
        input ``voltage (V)``.
    """
    p = params or TwoInertiaParameters()
    c_m = p.b_m + p.d + p.K**2 / p.R           # everything that brakes the motor's speed
    A = [
        [0.0, 1.0, -1.0],
        [-p.k / p.J_m, -c_m / p.J_m, p.d / p.J_m],
        [p.k / p.J_l, p.d / p.J_l, -(p.b_l + p.d) / p.J_l],
    ]
    B = [[0.0], [p.K / (p.R * p.J_m)], [0.0]]
    names = ["twist", "motor_speed", "load_speed"]
    return control.ss(A, B, np.eye(3), np.zeros((3, 1)), states=names, inputs=["voltage"],
                      outputs=names, name="two_inertia")


def two_inertia_system(params: TwoInertiaParameters | None = None,
                       dt: float = 0.005) -> control.StateSpace:
    """Discrete two-inertia model (zero-order hold at ``dt``), outputs = states.

    Parameters
    ----------
    params : TwoInertiaParameters, optional
        Physical parameters.
    dt : float
        Sampling period (s). The default 5 ms resolves the shaft mode
        (about 10 Hz) with about 20 samples per period.

    Returns
    -------
    control.StateSpace
    """
    dt = check_positive("dt", dt)
    return control.c2d(two_inertia_continuous(params), dt, method="zoh")


def two_inertia_problem(
    params: TwoInertiaParameters | None = None,
    *,
    dt: float = 0.005,
    gamma: float = 0.95,
    actions: tuple[float, ...] = (-10.0, 0.0, 10.0),
) -> Problem:
    """The two-inertia benchmark problem: bring the drive to rest.

    State box ``[-1, 1] rad × [-10π, 10π]² rad/s``, input ``[-10, 10]`` V,
    reward ``-x^T diag(10, 0.01, 0.01) x - 0.01 u²`` (each state term is about
    10 at the edge of the box), ``γ = 0.95``, discrete actions ``{-10, 0, 10}``
    and the score grid :data:`TWO_INERTIA_X0`.

    Parameters
    ----------
    params : TwoInertiaParameters, optional
        Physical parameters.
    dt : float
        Sampling period (s).
    gamma : float
        Discount factor.
    actions : tuple of float
        Discrete voltages of the Q-function approximator.

    Returns
    -------
    Problem
    """
    high = np.array(STATE_HIGH)
    return Problem(
        system=two_inertia_system(params, dt),
        Q=np.diag([10.0, 0.01, 0.01]),
        R=np.array([[0.01]]),
        gamma=gamma,
        state_low=-high,
        state_high=high,
        input_low=np.array([-10.0]),
        input_high=np.array([10.0]),
        actions=np.asarray(actions, dtype=float)[:, None],
        eval_states=TWO_INERTIA_X0,
        name="two_inertia",
        state_units=("rad", "rad/s", "rad/s"),
        input_units=("V",),
        rbf_sizes=(5, 5, 5),
    )
