"""The QP backends of the monotone improvement (lqrl.learning.qp_backends): every one
solves the same QP to the accuracy lqrl accepts, is selected by name through
``LSPIConfig.qp_solver``, and an unknown or missing one is a named error."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.sparse as sp

import lqrl
from lqrl.errors import DependencyError, InvalidParameterError
from lqrl.learning import qp_backends
from lqrl.learning.monotone_fit import MonotonePolicyFit
from lqrl.learning.qp_backends import BACKENDS, MonotoneQP, QPSolution, make_backend

LIBRARIES = sorted(BACKENDS)


def _isotonic(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted isotonic regression (nondecreasing) by pool-adjacent-violators."""
    blocks: list[list[float]] = []             # [value, weight, length]
    for v, wt in zip(y.tolist(), w.tolist()):
        blocks.append([v, wt, 1])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            v2, w2, n2 = blocks.pop()
            v1, w1, n1 = blocks.pop()
            blocks.append([(v1 * w1 + v2 * w2) / (w1 + w2), w1 + w2, n1 + n2])
    return np.concatenate([np.full(n, v) for v, _, n in blocks])


def _chain(n: int, seed: int) -> tuple[MonotoneQP, np.ndarray, np.ndarray]:
    """``min ½ xᵀDx + gᵀx s.t. x_0 <= x_1 <= ... <= x_{n-1}`` (D diagonal): weighted
    isotonic regression of ``-g/D``, whose exact solution PAVA gives."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.5, 2.0, n)
    g = -d * (np.sin(np.linspace(0, 6, n)) * 5 + rng.normal(size=n))
    rows = sp.diags([np.ones(n - 1), -np.ones(n - 1)], [0, 1], shape=(n - 1, n), format="csr")
    return MonotoneQP(np.diag(d), rows), g, _isotonic(-g / d, d)


@pytest.mark.parametrize("name", LIBRARIES)
def test_every_backend_solves_a_qp_with_a_known_solution(name: str) -> None:
    """Isotonic regression (many active rows, plateaus): each backend's solution is the
    PAVA solution to 1e-7, feasible to the 1e-9 lqrl accepts, and its multipliers (when
    it gives them) are nonnegative and make the point stationary."""
    pytest.importorskip(BACKENDS[name].module)     # osqp, proxsuite: the "qp" extra
    qp, g, exact = _chain(40, 0)
    backend = make_backend(name, qp)
    x0 = np.zeros(qp.n)
    for k in range(3):                     # repeated solves reuse the backend's state
        sol = backend.solve(g * (1.0 + 0.1 * k), x0)
        assert sol.ok, sol.message
        want = _isotonic(-(g * (1.0 + 0.1 * k)) / np.diag(qp.hessian), np.diag(qp.hessian))
        np.testing.assert_allclose(sol.x, want, rtol=0, atol=1e-7)
        assert qp.feasible(sol.x)
        if sol.multipliers is not None:
            lam = sol.multipliers
            assert lam.min() >= 0.0
            r = qp.hessian @ sol.x + g * (1.0 + 0.1 * k) + qp.constraints.T @ lam
            assert np.abs(r).max() <= 1e-6 * np.abs(g).max()
        x0 = sol.x
    np.testing.assert_allclose(exact, _isotonic(-g / np.diag(qp.hessian),
                                                np.diag(qp.hessian)))
    backend.reset()                        # a cold start gives the same optimum
    np.testing.assert_allclose(backend.solve(g, np.zeros(qp.n)).x, exact, rtol=0, atol=1e-7)


def test_a_casadi_plugin_is_selected_by_prefix() -> None:
    qp, g, exact = _chain(12, 1)
    backend = make_backend("casadi:qrqp", qp)
    assert backend.name == "casadi:qrqp"
    sol = backend.solve(g, np.zeros(qp.n))
    assert sol.ok
    np.testing.assert_allclose(sol.x, exact, rtol=0, atol=1e-6)


def test_the_default_is_qpoases_and_daqp_is_selectable() -> None:
    assert lqrl.LSPIConfig().qp_solver == qp_backends.DEFAULT_BACKEND == "qpoases"
    assert lqrl.LSPIConfig(qp_solver="daqp").qp_solver == "daqp"


def test_qpoases_and_daqp_give_the_same_learning_run() -> None:
    """The paper's solver and the default one learn the same policy (the QPs' solutions
    agree to rounding, so every greedy target and so every improvement is the same)."""
    problem = lqrl.dc_motor_problem()
    runs = {solver: lqrl.MonotoneOnlineLSPI(problem, lqrl.LSPIConfig(qp_solver=solver))
            .learn(10.0, seed=3) for solver in ("daqp", "qpoases")}
    a, b = runs["daqp"], runs["qpoases"]
    assert a.qp["count"] == b.qp["count"] > 0 and a.qp["failures"] == b.qp["failures"] == 0
    np.testing.assert_allclose(a.params, b.params, rtol=0,
                               atol=1e-8 * np.abs(b.params).max())


@pytest.mark.parametrize("name", ["nope", "", "casadi:", 3, None])
def test_an_unknown_backend_is_a_named_error(name: object) -> None:
    with pytest.raises(InvalidParameterError, match=r"qp_solver: expected a QP backend"):
        lqrl.LSPIConfig(qp_solver=name)


def test_a_casadi_plugin_casadi_lacks_is_refused_when_the_learner_is_made() -> None:
    cfg = lqrl.LSPIConfig(qp_solver="casadi:no_such_plugin")    # the name is well formed
    with pytest.raises(InvalidParameterError, match=r"config\.qp_solver.*no_such_plugin"):
        lqrl.MonotoneOnlineLSPI(lqrl.dc_motor_problem(), cfg)


@pytest.mark.parametrize("name", ["osqp", "proxsuite", "daqp"])
def test_an_uninstalled_backend_names_its_install_command(
        monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    monkeypatch.setitem(sys.modules, BACKENDS[name].module, None)   # import fails
    qp, _g, _x = _chain(5, 2)
    with pytest.raises(DependencyError, match=rf"solver: the QP backend '{name}' needs .*"
                       rf"install it with `pip install"):
        make_backend(name, qp)
    with pytest.raises(DependencyError, match=r"config\.qp_solver"):
        lqrl.MonotoneOnlineLSPI(lqrl.dc_motor_problem(), lqrl.LSPIConfig(qp_solver=name))


@pytest.mark.parametrize("name", ["daqp", "osqp", "proxsuite"])
def test_bad_library_settings_are_refused_when_the_backend_is_made(name: str) -> None:
    pytest.importorskip(BACKENDS[name].module)
    qp, _g, _x = _chain(5, 3)
    with pytest.raises(InvalidParameterError, match=r"solver_options.*no_such_setting"):
        make_backend(name, qp, {"no_such_setting": 1})


class _Flaky:
    """A backend that fails its first ``fails`` solves, then defers to ``real``."""

    name = "flaky"

    def __init__(self, real: qp_backends.QPBackend, fails: int) -> None:
        self.real, self.fails, self.resets, self.calls = real, fails, 0, 0

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        self.calls += 1
        if self.calls <= self.fails:
            return QPSolution(None, None, "forced failure")
        return self.real.solve(g, warm_start)

    def reset(self) -> None:
        self.resets += 1
        self.real.reset()


def _fit_problem() -> tuple[MonotonePolicyFit, np.ndarray]:
    rng = np.random.default_rng(5)
    grid = lqrl.learning.basis.RBFGrid([-1.0, -1.0], [1.0, 1.0], (4, 3))
    samples = rng.uniform(-1, 1, (60, 2))
    targets = np.where(samples @ [-2.0, -1.0] > 0, 10.0, -10.0)[:, None]
    return MonotonePolicyFit(grid, [[-1, -1]], samples, solver="daqp"), targets


def test_a_failure_is_retried_cold_once_and_only_a_failed_retry_counts() -> None:
    fit, targets = _fit_problem()
    want, ok = fit.fit(targets, np.zeros((1, 12)))
    assert ok
    flaky = _Flaky(fit.backend, fails=1)
    fit.backend = flaky
    got, ok = fit.fit(targets, np.zeros((1, 12)))
    assert ok and flaky.calls == 2 and flaky.resets == 1
    assert fit.stats.failures == 0 and fit.stats.cold_restarts == 1
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_a_failed_qp_keeps_the_previous_parameters_and_the_next_one_starts_cold() -> None:
    fit, targets = _fit_problem()
    want, _ = fit.fit(targets, np.zeros((1, 12)))
    flaky = _Flaky(fit.backend, fails=2)
    fit.backend = flaky
    previous = np.linspace(1.0, -1.0, 12).reshape(1, -1)
    params, ok = fit.fit(targets, previous)             # never raises
    assert not ok and fit.stats.failures == 1 and fit.stats.messages == ["forced failure"]
    np.testing.assert_array_equal(params, previous)
    assert params is not previous
    resets = flaky.resets
    got, ok = fit.fit(targets, np.zeros((1, 12)))
    assert ok and flaky.resets == resets + 1             # reset before the next solve
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
