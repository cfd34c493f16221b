"""The monotone policy improvement of eq. (12): a CasADi QP (qpOASES by default)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

import lqrl
from lqrl.learning.basis import RBFGrid
from lqrl.learning.monotone_fit import MonotonePolicyFit
from lqrl.policies import monotonicity_constraints


def _small_problem(seed: int, sizes: tuple[int, ...] = (3, 4), n_samples: int = 60,
                   ninputs: int = 1) -> tuple[RBFGrid, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    grid = RBFGrid([-1.0, -2.0], [1.0, 2.0], sizes)
    samples = rng.uniform(grid.low, grid.high, (n_samples, 2))
    targets = rng.uniform(-10, 10, (n_samples, ninputs))  # far from monotone
    return grid, samples, targets


def scipy_reference(phi: np.ndarray, targets: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Eq. (12) solved by SLSQP, independently of CasADi (objective scaled by 1/N_s).

    The objective and the constraints separate over the inputs, so each input's
    parameter vector is solved for on its own.
    """
    m, N = targets.shape[1], phi.shape[1]
    scale = 1.0 / phi.shape[0]
    out = np.zeros((m, N))
    for j in range(m):
        block = C[:, j * N:(j + 1) * N]
        rows = np.flatnonzero(np.any(block != 0, axis=1))
        assert np.all(np.delete(C, np.s_[j * N:(j + 1) * N], axis=1)[rows] == 0)
        u = targets[:, j]

        def obj(v: np.ndarray, u: np.ndarray = u) -> float:
            return scale * float(np.sum((phi @ v - u) ** 2))

        def grad(v: np.ndarray, u: np.ndarray = u) -> np.ndarray:
            return scale * 2.0 * phi.T @ (phi @ v - u)

        cons = [LinearConstraint(block[rows], -np.inf, 0.0)] if rows.size else []
        res = minimize(obj, np.zeros(N), jac=grad, method="SLSQP", constraints=cons,
                       options={"ftol": 1e-12, "maxiter": 1000})
        assert res.success, res.message
        out[j] = res.x
    return out


@pytest.mark.parametrize(("seed", "delta"), [(0, [[-1, -1]]), (1, [[1, -1]]),
                                             (2, [[-1, 0]]), (3, [[-1, -1], [1, 0]])])
def test_solution_is_feasible_and_matches_scipy(seed: int, delta: list) -> None:
    delta_arr = np.array(delta)
    grid, samples, targets = _small_problem(seed, ninputs=delta_arr.shape[0])
    fit = MonotonePolicyFit(grid, delta_arr, samples)
    params, ok = fit.fit(targets, np.zeros((delta_arr.shape[0], grid.size)))
    assert ok
    assert params.shape == (delta_arr.shape[0], grid.size)
    C = monotonicity_constraints(grid.sizes, delta_arr).toarray()
    assert np.max(C @ params.ravel()) <= 1e-8
    ref = scipy_reference(grid(samples), targets, C)

    def objective(p: np.ndarray) -> float:
        return float(np.sum((grid(samples) @ p.T - targets) ** 2))

    assert objective(params) <= objective(ref) * (1 + 1e-9) + 1e-9
    np.testing.assert_allclose(params, ref, atol=1e-4)
    # The constraints are active: the unconstrained fit is infeasible here.
    ls = np.linalg.lstsq(grid(samples), targets, rcond=None)[0].T
    assert np.max(C @ ls.ravel()) > 1e-3
    assert objective(params) > objective(ls)


def test_reproduces_least_squares_when_targets_are_monotone() -> None:
    rng = np.random.default_rng(4)
    grid = RBFGrid([-1.0, -1.0], [1.0, 1.0], (4, 4))
    i, j = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
    true = (-3.0 * i - 2.0 * j).reshape(1, -1)            # strictly decreasing, gaps >= 2
    samples = rng.uniform(-1, 1, (200, 2))
    targets = grid(samples) @ true.T + rng.normal(0, 0.01, (200, 1))
    ls = np.linalg.lstsq(grid(samples), targets, rcond=None)[0].T
    C = monotonicity_constraints(grid.sizes, [[-1, -1]])
    assert np.max(C @ ls.ravel()) < -0.5                   # LS is strictly feasible
    params, ok = MonotonePolicyFit(grid, [[-1, -1]], samples).fit(targets, np.zeros((1, 16)))
    assert ok
    np.testing.assert_allclose(params, ls, atol=1e-7)


def test_fitted_policy_is_monotone_on_dense_grid() -> None:
    """Project random targets with the QP: the resulting RBF policy is monotone."""
    grid, samples, targets = _small_problem(5, sizes=(6, 5), n_samples=300)
    params, ok = MonotonePolicyFit(grid, [[-1, 1]], samples).fit(targets, np.zeros((1, 30)))
    assert ok
    a = np.linspace(-1, 1, 51)
    b = np.linspace(-2, 2, 41)
    xx = np.stack(np.meshgrid(a, b, indexing="ij"), axis=-1).reshape(-1, 2)
    h = (grid(xx) @ params.T).reshape(51, 41)
    tol = 1e-8 * max(1.0, float(np.abs(params).max()))
    assert np.all(np.diff(h, axis=0) <= tol)              # decreasing in x1
    assert np.all(np.diff(h, axis=1) >= -tol)             # increasing in x2


def test_repeated_calls_reuse_the_solver() -> None:
    grid, samples, targets = _small_problem(6)
    fit = MonotonePolicyFit(grid, [[-1, -1]], samples)
    first, _ = fit.fit(targets, np.zeros((1, grid.size)))
    other, _ = fit.fit(-targets, first)
    again, _ = fit.fit(targets, other)
    np.testing.assert_allclose(again, first, atol=1e-9)
    assert len(fit.stats.solve_ms) == 3
    s = fit.stats.summary()
    assert set(s) >= {"median_ms", "p99_ms", "max_ms", "failures"}
    assert s["failures"] == 0 and s["count"] == 3
    assert s["median_ms"] <= s["p99_ms"] <= s["max_ms"]


@pytest.mark.parametrize("options", [{"nWSR": 1}, {"nWSR": 1, "error_on_fail": True}])
def test_failing_qp_keeps_previous_parameters(options: dict) -> None:
    grid, samples, targets = _small_problem(7)
    fit = MonotonePolicyFit(grid, [[-1, -1]], samples, solver="qpoases", solver_options=options)
    previous = np.linspace(1.0, -1.0, grid.size).reshape(1, -1)
    before = previous.copy()
    params, ok = fit.fit(targets, previous)               # must not raise
    assert not ok
    np.testing.assert_array_equal(params, before)
    np.testing.assert_array_equal(previous, before)
    assert params is not previous
    assert fit.stats.failures == 1
    assert fit.stats.summary()["failures"] == 1
    assert len(fit.stats.solve_ms) == 1
    assert fit.stats.messages


@pytest.mark.parametrize("solver", ["daqp", "osqp", "proxsuite", "casadi:qrqp"])
def test_other_backends_agree_with_qpoases(solver: str) -> None:
    grid, samples, targets = _small_problem(8)
    base, ok0 = MonotonePolicyFit(grid, [[-1, -1]], samples, solver="qpoases").fit(
        targets, np.zeros((1, 12)))
    fit = MonotonePolicyFit(grid, [[-1, -1]], samples, solver=solver)
    assert fit.solver == solver
    params, ok = fit.fit(targets, np.zeros((1, 12)))
    assert ok0 and ok
    np.testing.assert_allclose(params, base, atol=1e-4)


def test_unknown_plugin_is_refused() -> None:
    grid, samples, _ = _small_problem(9)
    with pytest.raises(lqrl.InvalidParameterError, match=r"solver.*no_such_qp"):
        MonotonePolicyFit(grid, [[-1, -1]], samples, solver="no_such_qp")


def test_needs_at_least_one_sample_per_rbf() -> None:
    grid, samples, _ = _small_problem(10)
    with pytest.raises(lqrl.InvalidParameterError, match="samples"):
        MonotonePolicyFit(grid, [[-1, -1]], samples[: grid.size - 1])
