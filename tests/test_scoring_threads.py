"""The compiled scorer's snapshots on numba's threads: the same returns on any count."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import lqrl
from lqrl.evaluation.batch import compiled_returns
from lqrl.learning.basis import RBFGrid
from lqrl.plants.capabilities import LinearDynamics
from lqrl.policies.monotone import MonotoneRBFPolicy


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread")
def test_returns_do_not_depend_on_the_thread_count() -> None:
    problem = lqrl.dc_motor_problem()
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    rng = np.random.default_rng(5)
    params = rng.uniform(-15, 15, (13, 1, grid.size))       # 13: uneven over the threads
    proto = MonotoneRBFPolicy(grid, params[0], problem.input_low, problem.input_high,
                              problem.actions)
    dynamics = LinearDynamics(problem.A, problem.B, problem.state_low, problem.state_high)
    before = numba.get_num_threads()
    try:
        out = []
        for threads in (1, 2):
            numba.set_num_threads(threads)
            out.append(compiled_returns(problem, proto, params, problem.actions,
                                        problem.eval_states, 150, dynamics))
    finally:
        numba.set_num_threads(before)
    assert out[0] is not None
    np.testing.assert_array_equal(out[0], out[1])
    # and the numpy path's returns (the scorer's reference) to rounding
    x = np.broadcast_to(problem.eval_states, (13, *problem.eval_states.shape))
    ref = lqrl.evaluation.scoring.discounted_returns(
        problem, x, lambda s: problem.saturate_input(proto.stacked_inputs(params, s)), 150)
    np.testing.assert_allclose(out[1], ref, rtol=1e-12, atol=1e-9)
