"""The compiled per-step loop against the Python loop and the numpy basis."""

from __future__ import annotations

import numpy as np
import pytest

import lqrl
from lqrl.errors import InvalidParameterError
from lqrl.learning import kernels


@pytest.mark.parametrize("sizes", [(9, 9), (3, 4, 5)])
def test_rbf_vector_equals_the_basis(sizes: tuple[int, ...]) -> None:
    rng = np.random.default_rng(0)
    d = len(sizes)
    grid = lqrl.learning.basis.RBFGrid(-np.arange(1, d + 1.0), np.arange(1, d + 1.0), sizes)
    # inside the box and far outside it (where unshifted Gaussians underflow)
    states = np.vstack([rng.uniform(grid.low, grid.high, (50, d)),
                        rng.uniform(-1e3, 1e3, (10, d))])
    out = np.empty(grid.size)
    for x in states:
        kernels.rbf_vector(x, *grid.kernel_arrays(), out)
        np.testing.assert_allclose(out, grid(x), rtol=1e-10, atol=1e-14)
        assert abs(out.sum() - 1.0) < 1e-12


@pytest.mark.parametrize("algorithm", ["online", "monotone"])
def test_compiled_and_python_loops_give_the_same_run(problem: lqrl.Problem,
                                                     algorithm: str) -> None:
    cls = lqrl.OnlineLSPI if algorithm == "online" else lqrl.MonotoneOnlineLSPI
    runs = [cls(problem, lqrl.LSPIConfig(compiled=c)).learn(30.0, seed=5)
            for c in (True, False)]
    assert runs[0].n_improvements == runs[1].n_improvements == 59
    assert not np.allclose(runs[0].params[-1], 0.0)
    # φ from compiled and from numpy exp differ in the last bits; measured 1.2e-8 absolute
    # on online parameters of size ~1e3 in a 600-s run (and 0.0 for monotone ones)
    scale = float(np.abs(runs[1].params).max())
    np.testing.assert_allclose(runs[0].params, runs[1].params, rtol=1e-9, atol=1e-11 * scale)


def test_compiled_loop_leaves_the_plant_where_the_steps_took_it(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    res = lqrl.OnlineLSPI(problem, plant=plant).learn(1.5, seed=1)   # one trial, 300 steps
    assert res.n_steps == 300 and plant._k == 300
    # the plant's state is the last next state: one more step continues from there
    x_end = plant._x.copy()
    u = problem.actions[1]
    np.testing.assert_allclose(plant.step(u), np.clip(problem.A @ x_end + problem.B @ u,
                                                      problem.state_low, problem.state_high))


def test_plants_the_loop_cannot_repeat_run_in_python(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    assert plant.compiled_dynamics(problem.actions) is not None
    # an action outside the plant's input box: step() must raise, so no compiled loop
    assert plant.compiled_dynamics(problem.actions * 2) is None
    narrow = lqrl.plants.LinearPlant(problem.system, problem.state_low, problem.state_high,
                                     [-5.0], [5.0])
    with pytest.raises(InvalidParameterError, match="u: expected an input inside"):
        lqrl.OnlineLSPI(problem, plant=narrow).learn(1.5, seed=0)


def test_compiled_flag_is_validated() -> None:
    with pytest.raises(InvalidParameterError, match="compiled: expected True or False"):
        lqrl.LSPIConfig(compiled="yes")
