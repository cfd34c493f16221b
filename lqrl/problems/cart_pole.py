"""A cart-pole (inverted pendulum on a cart), linearised about the upright equilibrium.

The four-state benchmark plant of lqrl (four states, one input). A cart of
mass ``M`` runs on a horizontal rail with viscous friction ``b`` and is
pushed by a force ``F``; a pole (a point mass ``m`` on a massless rod of
length ``l``) is hinged on the cart. With the cart position ``p``, its speed
``v``, the pole angle ``φ`` from the upright (positive in the direction of
``p``) and the pole's angular speed ``ω``, Lagrange's equations linearised
about ``φ = 0`` (``sin φ ≈ φ``, ``cos φ ≈ 1``, ``ω² φ ≈ 0``) are

.. math::

    M \\dot v &= F - b v - m g φ \\\\
    M l \\dot ω &= (M + m) g φ - F + b v

The open loop is unstable (one real pole at about ``+sqrt((M + m) g / (M l))``).
The continuous model is discretised with a zero-order hold by python-control.
The control task is to bring cart and pole to rest at ``p = 0``, upright.
The physics, the box, the reward and the reference scores are in
``docs/problems.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from lqrl._validation import check_positive
from lqrl.problems.problem import Problem, grid_states

__all__ = [
    "CART_POLE_X0",
    "CartPoleParameters",
    "cart_pole_continuous",
    "cart_pole_problem",
    "cart_pole_system",
]

#: Half-widths of the state box: position (m), speed (m/s), angle (rad), angular speed (rad/s).
STATE_HIGH: tuple[float, float, float, float] = (1.0, 2.0, 0.3, 1.5)

#: The score's initial states: {-0.5, 0, 0.5} m × {0} m/s × {-0.1, 0, 0.1} rad ×
#: {-0.5, 0, 0.5} rad/s (27 states), well inside the region the saturated LQR
#: stabilises.
CART_POLE_X0: np.ndarray = grid_states(
    [[-0.5, 0.0, 0.5], [0.0], [-0.1, 0.0, 0.1], [-0.5, 0.0, 0.5]])
CART_POLE_X0.setflags(write=False)


@dataclass(frozen=True)
class CartPoleParameters:
    """Physical parameters of the cart-pole (SI units).

    The defaults are the classic benchmark's (Barto, Sutton and Anderson 1983:
    1 kg cart, 0.1 kg pole, 0.5 m to the pole's centre of mass, g = 9.8)
    with a little rail friction.

    Attributes
    ----------
    M : float
        Cart mass (kg).
    m : float
        Pole mass (kg), concentrated at the rod's end.
    length : float
        Rod length ``l`` (m).
    b : float
        Viscous friction of the cart on the rail (N s/m).
    g : float
        Gravitational acceleration (m/s²).
    """

    M: float = 1.0
    m: float = 0.1
    length: float = 0.5
    b: float = 0.1
    g: float = 9.8

    def __post_init__(self) -> None:
        for name in ("M", "m", "length", "g"):
            check_positive(name, getattr(self, name))
        check_positive("b", self.b, allow_zero=True)

    @property
    def unstable_pole(self) -> float:
        """``sqrt((M + m) g / (M l))`` (1/s): the open-loop pole without friction."""
        return float(np.sqrt((self.M + self.m) * self.g / (self.M * self.length)))


def cart_pole_continuous(params: CartPoleParameters | None = None) -> control.StateSpace:
    """Continuous-time linearised cart-pole ``dx/dt = A x + B u``, outputs = states.

    Parameters
    ----------
    params : CartPoleParameters, optional
        Physical parameters; the defaults of :class:`CartPoleParameters`.

    Returns
    -------
    control.StateSpace
        States ``[position (m), speed (m/s), angle (rad), angular speed (rad/s)]``,
        input ``force (N)``.
    """
    p = params or CartPoleParameters()
    A = [
        [0.0, 1.0, 0.0, 0.0],
        [0.0, -p.b / p.M, -p.m * p.g / p.M, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, p.b / (p.M * p.length), (p.M + p.m) * p.g / (p.M * p.length), 0.0],
    ]
    B = [[0.0], [1.0 / p.M], [0.0], [-1.0 / (p.M * p.length)]]
    names = ["position", "speed", "angle", "angular_speed"]
    return control.ss(A, B, np.eye(4), np.zeros((4, 1)), states=names, inputs=["force"],
                      outputs=names, name="cart_pole")


def cart_pole_system(params: CartPoleParameters | None = None,
                     dt: float = 0.01) -> control.StateSpace:
    """Discrete cart-pole (zero-order hold at ``dt``), outputs = states.

    Parameters
    ----------
    params : CartPoleParameters, optional
    dt : float
        Sampling period (s); 10 ms is about 20 samples per time constant of the
        unstable pole (4.6/s).

    Returns
    -------
    control.StateSpace
    """
    dt = check_positive("dt", dt)
    return control.c2d(cart_pole_continuous(params), dt, method="zoh")


def cart_pole_problem(
    params: CartPoleParameters | None = None,
    *,
    dt: float = 0.01,
    gamma: float = 0.98,
    actions: tuple[float, ...] = (-10.0, 0.0, 10.0),
) -> Problem:
    """The cart-pole benchmark problem: balance the pole and centre the cart.

    State box ``[-1, 1] m × [-2, 2] m/s × [-0.3, 0.3] rad × [-1.5, 1.5] rad/s``,
    input ``[-10, 10]`` N, reward ``-x^T diag(1, 0.1, 10, 0.1) x - 0.001 u²``,
    ``γ = 0.98`` (a horizon of about 50 steps, 0.5 s: the pole must be caught
    before the cart can be brought back), discrete actions ``{-10, 0, 10}``
    and the score grid :data:`CART_POLE_X0`.

    Parameters
    ----------
    params : CartPoleParameters, optional
    dt : float
        Sampling period (s).
    gamma : float
        Discount factor.
    actions : tuple of float
        Discrete forces of the Q-function approximator (N).

    Returns
    -------
    Problem
    """
    high = np.array(STATE_HIGH)
    return Problem(
        system=cart_pole_system(params, dt),
        Q=np.diag([1.0, 0.1, 10.0, 0.1]),
        R=np.array([[0.001]]),
        gamma=gamma,
        state_low=-high,
        state_high=high,
        input_low=np.array([-10.0]),
        input_high=np.array([10.0]),
        actions=np.asarray(actions, dtype=float)[:, None],
        eval_states=CART_POLE_X0,
        name="cart_pole",
        state_units=("m", "m/s", "rad", "rad/s"),
        input_units=("N",),
        rbf_sizes=(5, 5, 5, 5),
    )
