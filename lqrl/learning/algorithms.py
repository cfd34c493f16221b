"""The paper's two learners: online LSPI (Algorithm 1) and online LSPI with
monotone policies (Algorithm 2), on the loop of :mod:`lqrl.learning.loop`."""

from __future__ import annotations

from typing import Any

import numpy as np

from lqrl._validation import fail
from lqrl.control.lqr import LQRDesign, discounted_lqr
from lqrl.errors import SolverError
from lqrl.learning.config import LSPIConfig
from lqrl.learning.loop import OnlineLearner
from lqrl.learning.monotone_fit import MonotonePolicyFit
from lqrl.learning.qp_backends import check_backend_available
from lqrl.plants.base import Plant
from lqrl.policies import GreedyQPolicy, LQRPlusRBFPolicy, MonotoneRBFPolicy, Policy
from lqrl.policies.constraints import check_delta, check_periodic_monotonicity, region_mask
from lqrl.problems.problem import Problem

__all__ = ["MonotoneOnlineLSPI", "OnlineLSPI"]


class OnlineLSPI(OnlineLearner):
    """Online LSPI with ε-greedy exploration (the paper's Algorithm 1).

    The policy is greedy in ``Q̂(x, a) = φ^T(x, a) θ`` with ties going to the
    first action, so with ``θ = 0`` it applies the first action everywhere.

    Parameters
    ----------
    problem : Problem
    config : LSPIConfig, optional
    plant : Plant, optional
        The system to learn on; default a :class:`~lqrl.plants.LinearPlant`
        of ``problem``.
    """

    algorithm = "online"

    def __init__(self, problem: Problem, config: LSPIConfig | None = None,
                 plant: Plant | None = None) -> None:
        super().__init__(problem, config, plant)
        if self.config.policy != "rbf":
            raise fail("config.policy", "'rbf' for online LSPI (a greedy-Q policy; "
                       "'lqr+rbf' is a policy of MonotoneOnlineLSPI)", self.config.policy)
        if self.config.region is not None:
            raise fail("config.region", "None for online LSPI (regional monotonicity is "
                       "Algorithm 2's)", self.config.region)

    @property
    def param_shape(self) -> tuple[int, int]:
        """``(n_actions, N)``: θ, one row per discrete action."""
        return (self.basis.n_actions, self.grid.size)

    def make_policy(self, params: np.ndarray) -> GreedyQPolicy:
        prob = self.problem
        return GreedyQPolicy(self.basis, params, prob.input_low, prob.input_high)

    def _init_policy(self, rng: np.random.Generator) -> None:
        self.publish(np.zeros((self.basis.n_actions, self.grid.size)))

    def improve(self, theta: np.ndarray, policy: Policy) -> np.ndarray:
        return theta.reshape(self.basis.n_actions, self.grid.size)

    def _seed_policy(self, theta0: np.ndarray, samples: np.ndarray, design: LQRDesign) -> None:
        self.publish(np.array(theta0, dtype=float))


class MonotoneOnlineLSPI(OnlineLearner):
    """Online LSPI with monotone RBF policies (the paper's Algorithm 2).

    Parameters
    ----------
    problem : Problem
    config : LSPIConfig, optional
    delta_mon : array_like, shape (ninputs, nstates), optional
        Monotonicity directions per input, entries in {-1, 0, +1}. Default:
        the signs of the problem's discounted LQR gain
        (:func:`lqrl.control.lqr.discounted_lqr`).
    plant : Plant, optional
    solver_options : dict, optional
        Settings of the QP backend (see :class:`~lqrl.learning.monotone_fit.MonotonePolicyFit`).
    region : (array_like, array_like), optional
        ``(low, high)`` of a sub-box of the state space: monotonicity is then
        imposed only between RBF neighbours whose centres both lie inside it,
        widened by ``region_margin`` grid steps (regional monotonicity, the
        paper's conclusion). Default: ``config.region`` (everywhere if None).
        Along a periodic state with a non-zero ``delta_mon`` it must exclude the
        wrap; otherwise the learner refuses to start
        (:func:`lqrl.policies.check_periodic_monotonicity`).
    region_margin : float
        Grid steps by which the constrained set extends past ``region`` so that
        the policy is monotone inside the region itself (see
        :func:`lqrl.policies.region_mask`); 3 by default, 0 constrains only the
        centres inside the region.

    Notes
    -----
    While learning, the saturated policy action is quantized to the nearest
    discrete action (Algorithm 2, lines 5 and 7); exploratory actions are
    drawn uniformly from the discrete actions, since the Q-function only
    knows those. Evaluation uses the continuous saturated action.
    """

    algorithm = "monotone"

    def __init__(self, problem: Problem, config: LSPIConfig | None = None,
                 delta_mon: np.ndarray | None = None, plant: Plant | None = None,
                 solver_options: dict[str, Any] | None = None,
                 region: tuple[np.ndarray, np.ndarray] | None = None,
                 region_margin: float = 3.0) -> None:
        super().__init__(problem, config, plant)
        if delta_mon is None:
            delta_mon = discounted_lqr(problem).delta_mon
        self.delta_mon = check_delta(delta_mon, problem.nstates, "delta_mon")
        if self.delta_mon.shape[0] != problem.ninputs:
            raise fail("delta_mon", f"{problem.ninputs} rows (one per input)", self.delta_mon)
        if self.config.n_samples < self.grid.size:
            raise fail("config.n_samples", f"at least {self.grid.size} (the number of RBFs)",
                       self.config.n_samples)
        check_backend_available(self.config.qp_solver, "config.qp_solver")
        self.solver_options = solver_options
        #: The LQR gain of an ``lqr+rbf`` policy (None for the paper's RBF policy).
        self.gain = discounted_lqr(problem).L if self.config.policy == "lqr+rbf" else None
        if region is None and self.config.region is not None:
            region, region_margin = self.config.region, self.config.region_margin
        self.inside = None if region is None else region_mask(self.grid, *region,
                                                              margin=region_margin)
        check_periodic_monotonicity(self.grid, self.delta_mon, self.inside, "delta_mon",
                                    list(problem.system.state_labels))

    @property
    def param_shape(self) -> tuple[int, int]:
        """``(ninputs, N)``: ϑ, one row per input."""
        return (self.problem.ninputs, self.grid.size)

    def make_policy(self, params: np.ndarray) -> MonotoneRBFPolicy:
        prob = self.problem
        if self.gain is not None:
            return LQRPlusRBFPolicy(self.grid, params, self.gain, prob.input_low,
                                    prob.input_high, prob.actions)
        return MonotoneRBFPolicy(self.grid, params, prob.input_low, prob.input_high,
                                 prob.actions)

    def _fit_targets(self, targets: np.ndarray) -> np.ndarray:
        """What the QP of eq. (12) fits: the targets, less the LQR part if any."""
        if self.gain is None:
            return targets
        return targets - self._fit.samples @ self.gain.T

    def _init_policy(self, rng: np.random.Generator) -> None:
        prob = self.problem
        samples = rng.uniform(prob.state_low, prob.state_high,
                              size=(self.config.n_samples, prob.nstates))
        self._fit = self._make_fit(samples)
        self.publish(np.zeros((prob.ninputs, self.grid.size)))

    def _make_fit(self, samples: np.ndarray) -> MonotonePolicyFit:
        cfg = self.config
        return MonotonePolicyFit(self.grid, self.delta_mon, samples, cfg.qp_solver,
                                 self.solver_options, self.inside, cfg.qp_reuse_active_set)

    def _lqr_samples(self, rng: np.random.Generator) -> np.ndarray:
        return self._fit.samples            # the improvement samples of eq. (12)

    def _seed_policy(self, theta0: np.ndarray, samples: np.ndarray, design: LQRDesign) -> None:
        if self.gain is not None:     # ϑ = 0: sat(L x + 0) is the saturated LQR exactly
            self.publish(np.zeros(self.param_shape))
            return
        params, ok = self._fit.fit(self._fit_targets(design.policy(samples, self.problem)),
                                   self.policy.parameters)
        if not ok:
            why = self._fit.stats.messages[-1] if self._fit.stats.messages else "unknown"
            raise SolverError(f"init: the monotone fit of the LQR policy failed ({why})")
        self.publish(params)

    def improve(self, theta: np.ndarray, policy: Policy) -> np.ndarray:
        params = policy.parameters
        q = self.basis.q_values(self._fit.phi, theta)
        targets = self._fit_targets(self.problem.actions[np.argmax(q, axis=1)])  # eq. (12)
        self._last_fit = (targets, params)
        timed = len(self._fit.stats.solve_ms)
        new = self._fit.fit(targets, params)[0]
        times = self._fit.stats.solve_ms
        self._last_qp_ms = float(times[-1]) if len(times) > timed else None
        return new

    def improvement_qp_ms(self) -> float | None:
        """The QP solve time (ms) of the last improvement (None if it timed none)."""
        return getattr(self, "_last_qp_ms", None)

    def _capture_extras(self) -> dict[str, Any]:
        st = self._fit.stats
        out: dict[str, Any] = {
            "samples": self._fit.samples, "qp_solve_ms": np.asarray(st.solve_ms),
            "qp_failures": st.failures, "qp_cold_restarts": st.cold_restarts,
            "qp_reused": st.reused, "qp_messages": list(st.messages)}
        last = getattr(self, "_last_fit", None)
        if last is not None:
            out["last_targets"], out["last_previous"] = last
        return out

    def _restore_extras(self, extras: dict[str, Any]) -> None:
        want = (self.config.n_samples, self.problem.nstates)
        if np.shape(extras.get("samples")) != want:
            raise fail("resume", f"a checkpoint with improvement samples of shape {want}",
                       f"shape {np.shape(extras.get('samples'))}")
        self._fit = self._make_fit(extras["samples"])
        if "last_targets" in extras:     # the same active set as before the interruption
            self._fit.fit(extras["last_targets"], extras["last_previous"])
            self._last_fit = (extras["last_targets"], extras["last_previous"])
        st = self._fit.stats
        st.solve_ms = [float(t) for t in extras["qp_solve_ms"]]
        st.failures = int(extras["qp_failures"])
        st.cold_restarts = int(extras["qp_cold_restarts"])
        st.reused = int(extras.get("qp_reused", 0))
        st.messages = list(extras["qp_messages"])

    def _extras(self) -> dict[str, Any]:
        return {"qp": self._fit.stats.summary(), "delta_mon": self.delta_mon,
                "qp_solve_ms": np.asarray(self._fit.stats.solve_ms)}
