"""The control problem: a discrete-time linear plant model, a quadratic reward,
a discount factor, bounds, and the discrete action set used by the Q-function.

A :class:`Problem` is what the learners, the LQR design and the evaluation share.
It is built from any discrete-time :class:`control.StateSpace`, with any number
of states and inputs; :func:`lqrl.problems.dc_motor.dc_motor_problem` builds the paper's.
"""

from __future__ import annotations

import functools
import itertools
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from lqrl._validation import as_bounds, as_matrix, check_gamma, check_sizes, fail
from lqrl.errors import InvalidParameterError, StateFeedbackWarning
from lqrl.problems.record import ProblemRecord, check_units

__all__ = ["Problem", "ProblemRecord", "check_units", "grid_states"]


def grid_states(axes: Sequence[Sequence[float]]) -> np.ndarray:
    """Cartesian product of 1-D point sets, as an array of shape (n_points, D).

    The first axis varies slowest (C order), like :func:`itertools.product`.

    Parameters
    ----------
    axes : sequence of sequences of float
        The 1-D point set of each dimension.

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
    periodic : sequence of bool, optional
        One flag per state: True for a periodic state (an angle), which the
        plant wraps to ``[low, high)`` instead of saturating. Default: all False.
    plant_factory : callable, optional
        ``plant_factory()`` returns a new plant to learn and score on (see
        :meth:`plant`). Default None: the problem's own linear model.
        :meth:`from_nonlinear` sets it to build a
        :class:`~lqrl.plants.nonlinear.NonlinearPlant`.
    state_units, input_units : sequence of str, optional
        The unit of each state and input (``"rad"``, ``"m/s"``, ``"V"``), for
        figures, exports and run records. Default: no unit (empty strings).
    rbf_sizes : tuple of int, optional
        The RBF grid recommended for learning on this problem (one size per
        state, e.g. a benchmark's, chosen to fit a 2-core machine);
        :func:`lqrl.learning.defaults.config_for_problem` starts from it. None:
        derived from the memory and time budgets.

    Notes
    -----
    lqrl learns a state feedback: the learner, the plant and the reward work
    on the full state. A ``system`` whose ``C`` is not the identity (a model
    with sensor outputs) is accepted with a
    :class:`~lqrl.errors.StateFeedbackWarning`: its ``A``, ``B`` and state
    names are kept, ``C`` and ``D`` are dropped, and :attr:`system` is the
    model with the states as outputs.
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
    periodic: tuple[bool, ...] = field(default=None)  # type: ignore[assignment]
    plant_factory: Callable[[], Any] | None = None
    state_units: tuple[str, ...] = field(default=None)  # type: ignore[assignment]
    input_units: tuple[str, ...] = field(default=None)  # type: ignore[assignment]
    rbf_sizes: tuple[int, ...] | None = None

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
        C = np.asarray(sys.C, dtype=float)
        if C.shape != (n, n) or not np.array_equal(C, np.eye(n)):
            warnings.warn(StateFeedbackWarning(
                f"system: its {sys.noutputs} output(s) (C of shape {C.shape}, not the "
                f"({n}, {n}) identity) are not used: lqrl learns a state feedback on the "
                f"{n} states, so the plant must give every state"), stacklevel=3)
            sys = control.ss(sys.A, sys.B, np.eye(n), np.zeros((n, m)), sys.dt,
                             states=sys.state_labels, inputs=sys.input_labels,
                             outputs=sys.state_labels, name=sys.name)
            setter(self, "system", sys)
        from lqrl.plants.nonlinear import check_periodic

        setter(self, "periodic", check_periodic(self.periodic, n))
        setter(self, "state_units", check_units("state_units", self.state_units, n))
        setter(self, "input_units", check_units("input_units", self.input_units, m))
        if self.rbf_sizes is not None:
            setter(self, "rbf_sizes", check_sizes("rbf_sizes", self.rbf_sizes, n))
        if self.plant_factory is not None and not callable(self.plant_factory):
            raise fail("plant_factory", "a callable returning a plant, or None",
                       type(self.plant_factory).__name__)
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
            if ev.shape[0] == 0:
                raise fail("eval_states", "at least one state (one per row)", ev)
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
        naming ``name``.

        Parameters
        ----------
        name : str
            The parameter named in the error.
        states : array_like, shape (M, nstates)
            The states to check.

        """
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
    def state_names(self) -> tuple[str, ...]:
        """The state labels of ``system`` (python-control's ``state_labels``)."""
        return tuple(str(s) for s in self.system.state_labels)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The input labels of ``system`` (python-control's ``input_labels``)."""
        return tuple(str(s) for s in self.system.input_labels)

    def record(self) -> ProblemRecord:
        """What a run's files record of this problem (:class:`ProblemRecord`)."""
        return ProblemRecord(
            name=self.name, dt=self.dt, state_low=tuple(map(float, self.state_low)),
            state_high=tuple(map(float, self.state_high)),
            input_low=tuple(map(float, self.input_low)),
            input_high=tuple(map(float, self.input_high)), state_names=self.state_names,
            input_names=self.input_names, state_units=self.state_units,
            input_units=self.input_units)

    @property
    def n_actions(self) -> int:
        """Number of discrete actions."""
        return int(self.actions.shape[0])

    # -- reward --------------------------------------------------------------------
    def reward(self, x: np.ndarray, u: np.ndarray) -> np.ndarray | float:
        """Reward ``-x^T Q x - u^T R u`` of states ``x`` (..., n) and inputs ``u`` (..., m).

        Parameters
        ----------
        x : array_like, shape (..., n)
            States.
        u : array_like, shape (..., m)
            Inputs.

        """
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
        """Clip states to the state box.

        Parameters
        ----------
        x : ndarray, shape (..., n)
            States.

        """
        return np.clip(x, self.state_low, self.state_high)

    def saturate_input(self, u: np.ndarray) -> np.ndarray:
        """Clip inputs to the input box (used by policies, as in the paper).

        Parameters
        ----------
        u : ndarray, shape (..., m)
            Inputs.

        """
        return np.clip(u, self.input_low, self.input_high)

    def constrain_state(self, x: np.ndarray) -> np.ndarray:
        """Wrap the periodic states to ``[low, high)`` and clip the others to the box
        (what the problem's plant does after every step).

        Parameters
        ----------
        x : ndarray, shape (..., n)
            States.

        """
        from lqrl.plants.nonlinear import constrain

        return constrain(np.asarray(x, dtype=float), self.state_low, self.state_high,
                         np.array(self.periodic, dtype=bool))

    @property
    def plant_is_model(self) -> bool:
        """True if :meth:`plant` simulates exactly the linear model ``system`` with
        saturation (no ``plant_factory``, no periodic state): a score on the model
        is then a score on the plant."""
        return self.plant_factory is None and not any(self.periodic)

    def plant(self) -> Any:
        """A new plant to learn and score on: the problem's own plant.

        ``plant_factory()`` if the problem has one (e.g. the
        :class:`~lqrl.plants.nonlinear.NonlinearPlant` of :meth:`from_nonlinear`),
        otherwise its linear model (:meth:`model_plant`).
        """
        if self.plant_factory is not None:
            return self.plant_factory()
        return self.model_plant()

    def model_plant(self) -> Any:
        """A new plant simulating the problem's linear model ``x' = A x + B u``.

        A :class:`~lqrl.plants.LinearPlant` (state saturated to the box), or, if
        some state is periodic, a :class:`~lqrl.plants.nonlinear.NonlinearPlant`
        stepping the same linear model that wraps those states. Whatever
        ``plant_factory`` is: this is the model the LQR design is made on.
        """
        if any(self.periodic):
            from lqrl.plants.nonlinear import NonlinearPlant

            A, B = self.A, self.B
            sys = control.nlsys(lambda t, x, u, params: A @ x + B @ u, None,
                                states=self.nstates, inputs=self.ninputs, dt=self.dt,
                                name=self.name)
            return NonlinearPlant(sys, self.state_low, self.state_high, self.input_low,
                                  self.input_high, periodic=self.periodic)
        from lqrl.plants.linear import LinearPlant

        return LinearPlant(self.system, self.state_low, self.state_high, self.input_low,
                           self.input_high)

    @classmethod
    def from_nonlinear(
        cls,
        sys: control.NonlinearIOSystem,
        xeq: Any,
        ueq: Any,
        dt: float,
        *,
        Q: Any,
        R: Any,
        gamma: float,
        state_low: Any,
        state_high: Any,
        input_low: Any,
        input_high: Any,
        actions: Any,
        periodic: Sequence[bool] | None = None,
        method: str = "rk4",
        substeps: int = 1,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        params: Mapping[str, Any] | None = None,
        name: str = "nonlinear",
        eval_states: Any = None,
        state_units: Sequence[str] | None = None,
        input_units: Sequence[str] | None = None,
        rbf_sizes: tuple[int, ...] | None = None,
    ) -> Problem:
        """A problem whose model is the linearisation of ``sys`` and whose plant is ``sys``.

        ``sys`` is linearised at ``(xeq, ueq)`` by :func:`control.linearize`; a
        continuous-time linearisation is discretised with a zero-order hold at
        ``dt`` (:func:`control.c2d`). The discrete linear model is the
        problem's ``system`` (so the LQR design and ``delta_mon`` come from it);
        :meth:`plant` returns a :class:`~lqrl.plants.nonlinear.NonlinearPlant`
        simulating ``sys`` itself.

        Parameters
        ----------
        sys : control.NonlinearIOSystem
            Continuous- or discrete-time model whose outputs are its states.
        xeq, ueq : array_like
            The equilibrium to linearise at. It must be the origin (the
            reward, the boxes and the policies are in the system's
            coordinates): shift the state of ``sys`` to put it there.
        dt : float
            Sampling period (s); for a discrete-time ``sys`` its own ``dt``.
        Q, R, gamma, state_low, state_high, input_low, input_high, actions, eval_states, name
            As for :class:`Problem`.
        state_units, input_units, rbf_sizes : optional
            As for :class:`Problem`.
        periodic : sequence of bool, optional
            Periodic states, wrapped by the plant (see :class:`Problem`).
        method, substeps, rtol, atol, params
            Passed to :class:`~lqrl.plants.nonlinear.NonlinearPlant`.

        Returns
        -------
        Problem
            With ``plant_is_model`` False.

        Raises
        ------
        InvalidParameterError
            If ``sys`` is not a NonlinearIOSystem, ``(xeq, ueq)`` is not an
            equilibrium at the origin, or the linearisation's ``C`` is not the
            identity.
        """
        from lqrl.plants.nonlinear import NonlinearPlant

        if not isinstance(sys, control.NonlinearIOSystem):
            raise fail("sys", "a control.NonlinearIOSystem", type(sys).__name__)
        n, m = sys.nstates, sys.ninputs
        x_eq = as_matrix("xeq", np.atleast_1d(np.asarray(xeq, dtype=float)), (n,))
        u_eq = as_matrix("ueq", np.atleast_1d(np.asarray(ueq, dtype=float)), (m,))
        if np.any(x_eq != 0) or np.any(u_eq != 0):
            raise fail("xeq, ueq", "the origin (shift the state and input of sys so that the "
                       "equilibrium is at 0)", np.concatenate([x_eq, u_eq]))
        merged = {**sys.params, **dict(params or {})}
        f0 = np.asarray(sys.updfcn(0.0, x_eq, u_eq, merged), dtype=float).reshape(-1)
        rest = x_eq if sys.isdtime(strict=True) else np.zeros(n)
        if not np.allclose(f0, rest, rtol=0.0, atol=1e-9):
            raise fail("xeq, ueq", "an equilibrium of sys (f(xeq, ueq) = "
                       f"{'xeq' if sys.isdtime(strict=True) else '0'})", f0)
        plant_factory = functools.partial(
            NonlinearPlant, sys, state_low, state_high, input_low, input_high, dt,
            method=method, substeps=substeps, rtol=rtol, atol=atol, periodic=periodic,
            params=params)
        plant_factory().close()  # refuse bad plant settings now, not at plant()
        lin = control.linearize(sys, x_eq, u_eq, params=merged)
        C = np.asarray(lin.C, dtype=float)
        if C.shape != (n, n) or not np.allclose(C, np.eye(n), rtol=0.0, atol=1e-12):
            raise fail("C", f"the ({n}, {n}) identity: the outputs of sys must be its states "
                       "(lqrl learns on the full state)", C)
        lin = control.ss(lin.A, lin.B, np.eye(n), np.zeros((n, m)), lin.dt,
                         states=list(sys.state_labels), inputs=list(sys.input_labels),
                         name=f"{sys.name}_linearised")
        discrete = lin if lin.isdtime(strict=True) else control.c2d(lin, dt, method="zoh")
        if discrete.dt is True:
            discrete = control.ss(discrete.A, discrete.B, discrete.C, discrete.D, dt)
        return cls(system=discrete, Q=Q, R=R, gamma=gamma, state_low=state_low,
                   state_high=state_high, input_low=input_low, input_high=input_high,
                   actions=actions, eval_states=eval_states, name=name, periodic=periodic,
                   plant_factory=plant_factory, state_units=state_units,
                   input_units=input_units, rbf_sizes=rbf_sizes)
