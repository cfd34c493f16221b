"""Inverted-pendulum swing-up: a weight on a disc driven by the paper's kind of DC motor.

The benchmark of Buşoniu et al. A mass ``m`` at distance ``l`` from the axis
of a DC motor; the angle ``α`` is 0 with the mass pointing up. With the
armature inductance neglected,

.. math::

    J \\ddot α = m g l \\sin α - b \\dot α - \\frac{K^2}{R} \\dot α + \\frac{K}{R} u

The state is ``(α, α̇)``; ``α`` is periodic in ``[-π, π)``, ``α̇`` is
saturated to ``[-15π, 15π]`` rad/s, the voltage ``u`` lies in ``[-3, 3]`` V.
With that voltage the motor cannot lift the mass in one go: it must swing
back and forth to gain energy, which the saturated LQR of the upright
linearisation does not do. The model is a python-control
:class:`~control.NonlinearIOSystem`; the problem is built by
:meth:`~lqrl.problems.problem.Problem.from_nonlinear` (the LQR design uses the
zero-order-hold discretisation of the upright linearisation, the plant
integrates the nonlinear equation with RK4).
:func:`energy_swingup_policy` is a hand-written swing-up (energy pumping,
LQR catch) to compare learned policies with. See ``docs/nonlinear.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np

from lqrl._validation import check_positive, fail
from lqrl.problems.problem import Problem, grid_states

__all__ = ["PENDULUM_X0", "PendulumParameters", "energy_swingup_policy", "pendulum_swingup_problem",
           "pendulum_system"]

#: Maximal angular speed (rad/s): the speed state is saturated to ±15π.
MAX_SPEED: float = 15 * math.pi

#: The score's initial states: {-π, -π/2, 0, π/2} × {-10π, -3π, -π, 0, π, 3π, 10π} (28).
PENDULUM_X0: np.ndarray = grid_states(
    [
        [-math.pi, -math.pi / 2, 0.0, math.pi / 2],
        math.pi * np.array([-10, -3, -1, 0, 1, 3, 10], dtype=float),
    ]
)
PENDULUM_X0.setflags(write=False)


@dataclass(frozen=True)
class PendulumParameters:
    """Physical parameters of the pendulum (SI units).

    Attributes
    ----------
    J : float
        Inertia of rotor, disc and mass about the axis (kg m²).
    m : float
        Mass of the weight (kg).
    g : float
        Gravitational acceleration (m/s²).
    l : float
        Distance of the weight from the axis (m).
    b : float
        Viscous friction (N m s/rad).
    K : float
        Torque and back-EMF constant (N m/A).
    R : float
        Armature resistance (Ω).
    """

    J: float = 1.91e-4
    m: float = 0.055
    g: float = 9.81
    l: float = 0.042  # noqa: E741 -- the physics' name
    b: float = 3e-6
    K: float = 53.6e-3
    R: float = 9.50

    def __post_init__(self) -> None:
        for name in ("J", "m", "g", "l", "K", "R"):
            check_positive(name, getattr(self, name))
        check_positive("b", self.b, allow_zero=True)

    @property
    def gravity_torque(self) -> float:
        """Largest torque of gravity ``m g l`` (N m)."""
        return self.m * self.g * self.l

    @property
    def stall_torque(self) -> float:
        """Motor torque ``K u_max / R`` at standstill with ``u_max = 3`` V (N m)."""
        return self.K * 3.0 / self.R


def pendulum_system(params: PendulumParameters | None = None) -> control.NonlinearIOSystem:
    """The continuous-time pendulum as a :class:`control.NonlinearIOSystem`.

    Parameters
    ----------
    params : PendulumParameters, optional
        Physical parameters; the benchmark's by default.

    Returns
    -------
    control.NonlinearIOSystem
        States ``[angle (rad, 0 = up), speed (rad/s)]``, input ``voltage (V)``,
        outputs = states.
    """
    p = params or PendulumParameters()
    mgl_j = p.m * p.g * p.l / p.J
    damp_j = (p.b + p.K**2 / p.R) / p.J
    gain_j = p.K / (p.R * p.J)

    def rhs(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return np.array([x[1], mgl_j * np.sin(x[0]) - damp_j * x[1] + gain_j * u[0]])

    return control.nlsys(rhs, None, states=["angle", "speed"], inputs=["voltage"],
                         outputs=["angle", "speed"], name="pendulum")


def pendulum_swingup_problem(
    params: PendulumParameters | None = None,
    *,
    dt: float = 0.005,
    gamma: float = 0.98,
    actions: tuple[float, ...] = (-3.0, 0.0, 3.0),
) -> Problem:
    """The pendulum swing-up problem.

    State box ``[-π, π) × [-15π, 15π]`` (angle periodic, speed saturated),
    input ``[-3, 3]`` V, reward ``-5 α² - 0.1 α̇² - u²``, ``γ = 0.98``, discrete
    actions ``{-3, 0, 3}``, the score grid :data:`PENDULUM_X0`, and as plant
    the nonlinear model integrated by RK4 with one step per 5-ms sample.

    Parameters
    ----------
    params : PendulumParameters, optional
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
        ``plant_is_model`` is False: the plant is the nonlinear pendulum.
    """
    return Problem.from_nonlinear(
        pendulum_system(params), [0.0, 0.0], [0.0], dt,
        Q=np.diag([5.0, 0.1]), R=np.array([[1.0]]), gamma=gamma,
        state_low=[-math.pi, -MAX_SPEED], state_high=[math.pi, MAX_SPEED],
        input_low=[-3.0], input_high=[3.0],
        actions=np.asarray(actions, dtype=float)[:, None],
        periodic=(True, False), method="rk4", substeps=1,
        name="pendulum_swingup", eval_states=PENDULUM_X0,
        state_units=("rad", "rad/s"), input_units=("V",), rbf_sizes=(11, 11),
    )


def energy_swingup_policy(
    problem: Problem | None = None,
    params: PendulumParameters | None = None,
    *,
    gain: float = 1000.0,
    catch_angle: float = 0.5,
) -> Callable[[np.ndarray], np.ndarray]:
    """A hand-written reference swing-up: energy pumping, then the saturated LQR.

    With the energy ``E = J α̇²/2 + m g l (cos α - 1)`` (0 upright at rest,
    ``-2 m g l`` hanging at rest), away from the upright the voltage is

    .. math::

        u = \\operatorname{sat}\\bigl(k\\,(E_{ref} - E)\\,\\operatorname{sign}(\\dot α)\\bigr),
        \\quad E_{ref} = 0,

    which pushes with the motion while the energy is short of the upright's
    and against it once above (``sign(0)`` is taken as +1, so the pendulum at
    rest hanging down is kicked off). Inside ``|α| < catch_angle`` it is the
    saturated discounted LQR of the upright linearisation, ``sat(L x)``.
    Nothing is learned; it is the baseline a learned swing-up is compared to.

    Parameters
    ----------
    problem : Problem, optional
        The swing-up problem whose LQR gain and input box are used; default
        :func:`pendulum_swingup_problem` with ``params``.
    params : PendulumParameters, optional
        Physical parameters for the energy; the benchmark's by default.
    gain : float
        Energy gain ``k`` (V/J); large values make the pump bang-bang.
    catch_angle : float
        Half-width (rad) of the angle band around the upright where the LQR acts.

    Returns
    -------
    callable
        ``policy(x)`` for states of shape (M, 2) (or (2,)), returning inputs of
        shape (M, 1).
    """
    from lqrl.control.lqr import discounted_lqr

    p = params or PendulumParameters()
    k = check_positive("gain", gain)
    catch = check_positive("catch_angle", catch_angle)
    if catch > math.pi:
        raise fail("catch_angle", "an angle in (0, π]", catch_angle)
    prob = problem if problem is not None else pendulum_swingup_problem(p)
    if prob.nstates != 2 or prob.ninputs != 1:
        raise fail("problem", "a pendulum problem with 2 states and 1 input",
                   f"{prob.nstates} states, {prob.ninputs} inputs")
    L = discounted_lqr(prob).L
    lo, hi = float(prob.input_low[0]), float(prob.input_high[0])

    def policy(x: np.ndarray) -> np.ndarray:
        xs = np.atleast_2d(np.asarray(x, dtype=float))
        angle, speed = xs[:, 0], xs[:, 1]
        energy = 0.5 * p.J * speed**2 + p.gravity_torque * (np.cos(angle) - 1.0)
        direction = np.where(speed >= 0.0, 1.0, -1.0)
        pump = np.clip(k * (0.0 - energy) * direction, lo, hi)
        catch_u = np.clip(xs @ L.T, lo, hi)[:, 0]
        return np.where(np.abs(angle) < catch, catch_u, pump)[:, None]

    return policy
