"""The compiled scorer gives the same bits on any number of threads (snapshots, or one
snapshot's states, in blocks), its exponential is the C library's where a probe says so,
and rollouts that stand still (clipped in a corner of the box) end early with the returns
of stepping on."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import lqrl.evaluation.batch as batch
from lqrl.evaluation.batch import compiled_returns, split
from lqrl.evaluation.scoring import discounted_returns
from lqrl.evaluation.tiles import LANES, table_exp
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


@pytest.mark.parametrize("count", [9, 1])
@pytest.mark.parametrize("kind", ["greedy", "monotone"])
def test_any_number_of_threads_gives_the_bits_of_one(monkeypatch: pytest.MonkeyPatch,
                                                     kind: str, count: int) -> None:
    """Nine snapshots (blocks of snapshots) and one (its states in blocks: one policy's
    score uses every thread) on 1, 2 and 3 threads."""
    cp = get_problem("cart_pole")
    proto, params = _snapshots(cp, kind, count=9, seed=3)
    params = params[-count:]
    x0 = np.random.default_rng(4).uniform(cp.state_low, cp.state_high, (3 * LANES + 7,
                                                                         cp.nstates))
    got = {}
    for threads in (1, 2, 3):
        monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", threads)
        got[threads] = _scores(cp, proto, params, x0, 80)
    if count == 1:                          # the premise: the states were cut into blocks
        assert len(split(1, len(x0), 3)) > 1
    np.testing.assert_array_equal(got[2], got[1])
    np.testing.assert_array_equal(got[3], got[1])
    assert len(np.unique(got[1])) > got[1].size // 2     # the rollouts differ


@pytest.mark.parametrize(("snapshots", "states", "threads"),
                         [(120, 625, 2), (1, 625, 2), (3, 1000, 3), (2, 5, 4), (1, 64, 1)])
def test_blocks_cover_every_rollout_once_in_whole_tiles(snapshots: int, states: int,
                                                        threads: int) -> None:
    blocks = split(snapshots, states, threads)
    seen = np.zeros((snapshots, states), dtype=int)
    for s, a, b in blocks:
        assert a % LANES == 0 and a < b
        seen[s, a:b] += 1
    np.testing.assert_array_equal(seen, 1)
    if snapshots < batch.BLOCKS_PER_THREAD * threads and states > LANES:
        assert len(blocks) > snapshots         # too few snapshots: their states are cut


def test_the_table_exponential_is_within_one_unit_of_numpys() -> None:
    """Wherever it runs, the kernels' table ``exp`` is as accurate as the library's."""
    x = np.concatenate([-np.random.default_rng(7).uniform(0.0, 510.0, 1000),
                        -np.random.default_rng(8).uniform(0.0, 1.0, 1000), [0.0, -0.0]])
    got = np.array([table_exp(v) for v in x])
    want = np.exp(x)
    assert np.all(np.abs(got - want) <= np.spacing(want))
    assert got[-1] == got[-2] == 1.0


def test_factors_far_below_the_table_take_the_library_exponential() -> None:
    """Forty centres on one axis: exponents down to -39², past the table's range."""
    dc = get_problem("dc_motor")
    grid = RBFGrid(dc.state_low, dc.state_high, (40, 3))
    rng = np.random.default_rng(11)
    proto = MonotoneRBFPolicy(grid, np.zeros((1, grid.size)), dc.input_low, dc.input_high,
                              dc.actions)
    params = rng.uniform(-20.0, 20.0, (3, 1, grid.size))
    x0 = rng.uniform(dc.state_low, dc.state_high, (30, dc.nstates))
    got = _scores(dc, proto, params, x0, 60)

    def act(x: np.ndarray) -> np.ndarray:
        return dc.saturate_input(proto.stacked_inputs(params, x))

    want = discounted_returns(dc, np.broadcast_to(x0, (3, *x0.shape)), act, 60)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=0)
    if batch.exp_is_numpys():
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("kind", ["greedy", "monotone"])
def test_the_table_and_the_library_exponential_give_the_same_scores(
        monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    """Where the probe says the table ``exp`` is the library's, scoring with either gives
    the same bits; elsewhere the same to rounding."""
    cp = get_problem("cart_pole")
    proto, params = _snapshots(cp, kind, count=3, seed=9)
    x0 = np.random.default_rng(10).uniform(cp.state_low, cp.state_high, (50, cp.nstates))
    table = batch._table_exp()
    with_table = _scores(cp, proto, params, x0, 60)
    monkeypatch.setattr(batch, "_table_exp", lambda: False)
    library = _scores(cp, proto, params, x0, 60)
    if table:
        np.testing.assert_array_equal(with_table, library)
    else:
        np.testing.assert_allclose(with_table, library, rtol=RTOL, atol=0)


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
