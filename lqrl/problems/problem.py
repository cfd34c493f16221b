"""The control problem: a discrete-time linear plant model, a quadratic reward,
a discount factor, bounds, and the discrete action set used by the Q-function.

A :class:`Problem` is what the learners, the LQR design and the evaluation share.
It is built from any discrete-time :class:`control.StateSpace`, with any number
of states and inputs; :func:`lqrl.problems.dc_motor.dc_motor_problem` builds the paper's.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from lqrl._validation import as_bounds, as_matrix, check_gamma, fail
from lqrl.errors import InvalidParameterError

__all__ = ["Problem", "grid_states"]


def grid_states(axes: Sequence[Sequence[float]]) -> np.ndarray:
    """Cartesian product of 1-D point sets, as an array of shape (n_points, D).

    The first axis varies slowest (C order), like :func:`itertools.product`.
    """
    return np.array(list(itertools.product(*[list(map(float, a)) for a in axes])), dtype=float)


@dataclass(frozen=True, eq=False)
class Problem:
    """A discounted, box-constrained linear-quadratic control problem.

    Parameters
    ----------
    system : control.StateSpace
        Discrete-time model ``x' = A x + B u`` (``dt`` must be a positive number).
    Q : array_like, shape (nstates, nstates)
        State weight of the reward ``rho(x, u) = -x^T Q x - u^T R u``.
    R : array_like, shape (ninputs, ninputs)
        Input weight of the reward.
    gamma : float
        Discount factor in ``[0, 1)``.
    state_low, state_high : array_like, shape (nstates,)
        State box; the plant saturates its state to it after every step.
    input_low, input_high : array_like, shape (ninputs,)
        Input box; policies saturate their actions to it.
    actions : array_like, shape (n_actions, ninputs) or sequence of per-input levels
        The discrete actions of the Q-function approximator. A 2-D array lists
        the joint actions; a sequence of 1-D sequences gives per-input levels
        whose Cartesian product is taken. Every action must lie inside the
        input box.
    eval_states : array_like, shape (n, nstates), optional
        Initial states of the score. Default: 5 equidistant points per
        dimension over the state box.
    name : str
        A label for reports.
    """

    system: control.StateSpace
    Q: np.ndarray
    R: np.ndarray
    gamma: float
    state_low: np.ndarray
    state_high: np.ndarray
    input_low: np.ndarray
    input_high: np.ndarray
    actions: np.ndarray
    eval_states: np.ndarray = field(default=None)  # type: ignore[assignment]
    name: str = "linear"

    def __post_init__(self) -> None:
        sys = self.system
        if not isinstance(sys, control.StateSpace):
            raise fail("system", "a control.StateSpace", type(sys).__name__)
        if not sys.isdtime(strict=True) or sys.dt is True:
            raise fail("system", "a discrete-time StateSpace with a numeric dt > 0", f"dt={sys.dt}")
        n, m = sys.nstates, sys.ninputs
        if not (np.all(np.isfinite(sys.A)) and np.all(np.isfinite(sys.B))):
            raise fail("system", "finite A and B matrices", "a model with inf or NaN entries")
        setter = object.__setattr__
        setter(self, "Q", as_matrix("Q", self.Q, (n, n)))
        setter(self, "R", as_matrix("R", np.atleast_2d(self.R), (m, m)))
        if not np.allclose(self.Q, self.Q.T) or np.linalg.eigvalsh(self.Q).min() < -1e-12:
            raise fail("Q", "a symmetric positive semidefinite matrix", self.Q)
        if not np.allclose(self.R, self.R.T) or np.linalg.eigvalsh(self.R).min() <= 0:
            raise fail("R", "a symmetric positive definite matrix", self.R)
        setter(self, "gamma", check_gamma(self.gamma))
        slo, shi = as_bounds("state bounds", self.state_low, self.state_high, n)
        ilo, ihi = as_bounds("input bounds", self.input_low, self.input_high, m)
        for name, arr in (("state_low", slo), ("state_high", shi), ("input_low", ilo),
                          ("input_high", ihi)):
            arr.setflags(write=False)
            setter(self, name, arr)
        acts = self._action_array(self.actions, m)
        outside = np.flatnonzero(np.any((acts < ilo) | (acts > ihi), axis=1))
        if outside.size:
            raise InvalidParameterError(
                f"actions: expected every action inside the input bounds "
                f"[{ilo.tolist()}, {ihi.tolist()}], "
                f"got action {acts[outside[0]]} at index {int(outside[0])}"
            )
        if len(np.unique(acts, axis=0)) != len(acts):
            raise fail("actions", "distinct actions", acts)
        acts.setflags(write=False)
        setter(self, "actions", acts)
        if self.eval_states is None:
            ev = grid_states([np.linspace(lo, hi, 5) for lo, hi in zip(slo, shi)])
        else:
            ev = self.check_states("eval_states", self.eval_states)
        ev.setflags(write=False)
        setter(self, "eval_states", ev)

    @staticmethod
    def _action_array(actions: Any, m: int) -> np.ndarray:
        try:
            arr = np.array(actions, dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is not None and arr.ndim == 2 and arr.shape[1] == m:
            pass
        elif arr is not None and arr.ndim == 1 and m == 1:
            arr = arr[:, None]
        else:
            try:
                levels = [np.asarray(a, dtype=float).ravel() for a in actions]
            except (TypeError, ValueError) as exc:
                raise fail("actions", f"an (n_actions, {m}) array or {m} level lists",
                           actions) from exc
            if len(levels) != m:
                raise fail("actions", f"an (n_actions, {m}) array or {m} level lists", actions)
            arr = grid_states(levels)
        if arr.shape[0] < 2 or not np.all(np.isfinite(arr)):
            raise fail("actions", "at least 2 finite discrete actions", arr)
        return arr

    def check_states(self, name: str, states: Any) -> np.ndarray:
        """``states`` as a finite (M, nstates) array inside the state box, or an error
        naming ``name``."""
        x = as_matrix(name, states, (None, self.nstates))
        if np.any((x < self.state_low) | (x > self.state_high)):
            raise fail(name, f"states inside the state box [{self.state_low.tolist()}, "
                       f"{self.state_high.tolist()}]", x)
        return x

    # -- derived sizes -------------------------------------------------------------
    @property
    def A(self) -> np.ndarray:
        """State matrix of the discrete model."""
        return np.asarray(self.system.A, dtype=float)

    @property
    def B(self) -> np.ndarray:
        """Input matrix of the discrete model."""
        return np.asarray(self.system.B, dtype=float)

    @property
    def dt(self) -> float:
        """Sampling period (s)."""
        return float(self.system.dt)

    @property
    def nstates(self) -> int:
        """Number of states."""
        return int(self.system.nstates)

    @property
    def ninputs(self) -> int:
        """Number of inputs."""
        return int(self.system.ninputs)

    @property
    def n_actions(self) -> int:
        """Number of discrete actions."""
        return int(self.actions.shape[0])

    # -- reward --------------------------------------------------------------------
    def reward(self, x: np.ndarray, u: np.ndarray) -> np.ndarray | float:
        """Reward ``-x^T Q x - u^T R u`` of states ``x`` (..., n) and inputs ``u`` (..., m)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        r = -np.einsum("...i,ij,...j->...", x, self.Q, x) - np.einsum(
            "...i,ij,...j->...", u, self.R, u
        )
        return float(r) if np.ndim(r) == 0 else r

    def reward_bound(self) -> float:
        """Largest ``|rho(x, u)|`` over the state and input boxes (corners suffice: convex)."""
        xs = grid_states(list(zip(self.state_low, self.state_high)))
        us = grid_states(list(zip(self.input_low, self.input_high)))
        return float(max(-self.reward(x, u) for x in xs for u in us))

    def saturate_state(self, x: np.ndarray) -> np.ndarray:
        """Clip states to the state box."""
        return np.clip(x, self.state_low, self.state_high)

    def saturate_input(self, u: np.ndarray) -> np.ndarray:
        """Clip inputs to the input box (used by policies, as in the paper)."""
        return np.clip(u, self.input_low, self.input_high)

    def plant(self) -> Any:
        """A new :class:`~lqrl.plants.LinearPlant` simulating this problem's model."""
        from lqrl.plants.linear import LinearPlant

        return LinearPlant(self.system, self.state_low, self.state_high, self.input_low,
                           self.input_high)
