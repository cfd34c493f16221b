"""The compiled scorer gives the same bits on any number of threads, and rollouts that
stand still (clipped in a corner of the box) end early with the returns of stepping on."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from lqrl.evaluation.batch import compiled_returns
from lqrl.evaluation.scoring import discounted_returns
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.plants.capabilities import LinearDynamics
from lqrl.policies.base import Policy
from lqrl.policies.greedy import GreedyQPolicy
from lqrl.policies.monotone import MonotoneRBFPolicy
from lqrl.problems.problem import Problem
from lqrl.problems.registry import get_problem

RTOL = 1e-12


def _snapshots(problem: Problem, kind: str, count: int, seed: int,
               scale: float = 1.0) -> tuple[Policy, np.ndarray]:
    grid = RBFGrid(problem.state_low, problem.state_high, (4, 3, 4, 3))
    rng = np.random.default_rng(seed)
    if kind == "greedy":
        proto: Policy = GreedyQPolicy(StateActionBasis(grid, problem.actions),
                                      np.zeros((problem.n_actions, grid.size)))
        params = rng.standard_normal((count, problem.n_actions, grid.size))
    else:
        proto = MonotoneRBFPolicy(grid, np.zeros((problem.ninputs, grid.size)),
                                  problem.input_low, problem.input_high, problem.actions)
        span = scale * float(np.max(problem.input_high - problem.input_low))
        params = rng.uniform(-span, span, (count, problem.ninputs, grid.size))
    return proto, params


def _scores(problem: Problem, proto: Policy, params: np.ndarray, x0: np.ndarray,
            steps: int) -> np.ndarray:
    dynamics = LinearDynamics(problem.A, problem.B, problem.state_low, problem.state_high)
    out = compiled_returns(problem, proto, params, np.asarray(problem.actions), x0, steps,
                           dynamics)
    assert out is not None
    return out


@pytest.mark.parametrize("kind", ["greedy", "monotone"])
def test_two_threads_give_the_bits_of_one(monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    cp = get_problem("cart_pole")
    proto, params = _snapshots(cp, kind, count=9, seed=3)
    x0 = np.random.default_rng(4).uniform(cp.state_low, cp.state_high, (70, cp.nstates))
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 1)
    one = _scores(cp, proto, params, x0, 80)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)
    two = _scores(cp, proto, params, x0, 80)
    np.testing.assert_array_equal(one, two)
    assert len(np.unique(one)) > len(one.ravel()) // 2     # the rollouts differ


def test_rollouts_stuck_in_a_corner_end_with_the_returns_of_stepping_on() -> None:
    """Inputs ten times the input box saturate: most rollouts run into a corner of the
    state box and stay there, so the scorer ends them early."""
    cp = get_problem("cart_pole")
    proto, params = _snapshots(cp, "monotone", count=4, seed=5, scale=10.0)
    x0 = np.random.default_rng(6).uniform(cp.state_low, cp.state_high, (60, cp.nstates))
    steps = 150
    got = _scores(cp, proto, params, x0, steps)

    def act(x: np.ndarray) -> np.ndarray:
        return cp.saturate_input(proto.stacked_inputs(params, x))

    x_init = np.broadcast_to(x0, (len(params), *x0.shape))
    want = discounted_returns(cp, x_init, act, steps)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=0)
    # the premise: many rollouts end in a corner (the last step left the state unchanged)
    x = np.array(x_init)
    for _ in range(steps):
        x = cp.saturate_state(x @ cp.A.T + act(x) @ cp.B.T)
    stuck = np.all(cp.saturate_state(x @ cp.A.T + act(x) @ cp.B.T) == x, axis=-1)
    assert stuck.mean() > 0.3
