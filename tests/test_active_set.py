"""The active-set shortcut of the monotone improvement (lqrl.learning.active_set).

A QP re-solved on the previous active set must be the QP's optimum or be
refused; the fit with the shortcut must equal the fit that calls the solver
every time.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from lqrl import LSPIConfig
from lqrl.errors import InvalidParameterError
from lqrl.learning import active_set
from lqrl.learning.active_set import ActiveSetShortcut
from lqrl.learning.basis import RBFGrid
from lqrl.learning.monotone_fit import MonotonePolicyFit


def _tiny() -> ActiveSetShortcut:
    """min ½|x|² + gᵀx s.t. x0 - x1 <= 0."""
    return ActiveSetShortcut(np.eye(2), sp.csr_matrix([[1.0, -1.0]]))


def test_candidate_on_the_active_set_is_the_projection() -> None:
    short = _tiny()
    assert short.solve(np.array([-1.0, 1.0])) is None      # nothing remembered yet
    short.remember(np.array([1.0]))
    # unconstrained optimum -g = (3, 1) violates x0 <= x1: the optimum is (2, 2)
    x = short.solve(np.array([-3.0, -1.0]))
    np.testing.assert_allclose(x, [2.0, 2.0], atol=1e-12)


def test_candidate_with_a_negative_multiplier_is_refused() -> None:
    short = _tiny()
    short.remember(np.array([1.0]))
    # unconstrained optimum (1, 3) is feasible: the constraint left the active set
    assert short.solve(np.array([-1.0, -3.0])) is None


def test_candidate_violating_an_inactive_row_is_refused() -> None:
    short = _tiny()
    short.remember(np.array([0.0]))                       # empty active set
    assert short.solve(np.array([-1.0, -3.0])) is not None
    assert short.solve(np.array([-3.0, -1.0])) is None    # now x0 > x1


def test_dependent_active_rows_are_not_remembered() -> None:
    short = ActiveSetShortcut(np.eye(2), sp.csr_matrix([[1.0, -1.0], [2.0, -2.0]]))
    short.remember(np.array([1.0, 1.0]))                  # singular C_W H⁻¹ C_Wᵀ
    assert short.solve(np.array([-3.0, -1.0])) is None
    short.remember(np.array([1.0, 0.0]))
    np.testing.assert_allclose(short.solve(np.array([-3.0, -1.0])), [2.0, 2.0], atol=1e-12)


def _sequence(seed: int, n: int) -> tuple[RBFGrid, np.ndarray, list[np.ndarray]]:
    """Targets like a run's: one action map, flipped in a few samples at a time."""
    rng = np.random.default_rng(seed)
    grid = RBFGrid([-np.pi, -16 * np.pi], [np.pi, 16 * np.pi], (5, 5))
    samples = rng.uniform(grid.low, grid.high, (200, 2))
    levels = np.array([-10.0, 0.0, 10.0])
    base = np.where(samples @ [-10.0, -0.6] > 0, 2, 0)
    targets = []
    for _ in range(n):
        base = base.copy()
        flip = rng.choice(len(base), 3, replace=False)
        base[flip] = rng.integers(3, size=3)
        targets.append(levels[base][:, None])
    return grid, samples, targets


@pytest.mark.parametrize("seed", [0, 1])
def test_fit_with_shortcut_equals_fit_with_solver(seed: int) -> None:
    grid, samples, targets = _sequence(seed, 60)
    delta = np.array([[-1, -1]])
    fast = MonotonePolicyFit(grid, delta, samples)
    plain = MonotonePolicyFit(grid, delta, samples, reuse_active_set=False)
    prev_f = prev_p = np.zeros((1, grid.size))
    worst = 0.0
    for t in targets:
        prev_f, ok_f = fast.fit(t, prev_f)
        prev_p, ok_p = plain.fit(t, prev_p)
        assert ok_f and ok_p
        assert np.max(fast.constraints @ prev_f.ravel()) <= 1e-8
        worst = max(worst, float(np.abs(prev_f - prev_p).max()))
    assert worst <= 1e-7
    # both paths were exercised: some QPs reused the active set, some needed the solver
    assert 0 < fast.stats.reused < len(targets)
    assert plain.stats.reused == 0
    assert fast.stats.summary()["reused"] == fast.stats.reused


def test_reuse_flag_is_validated() -> None:
    grid, samples, _ = _sequence(0, 1)
    with pytest.raises(InvalidParameterError, match="reuse_active_set"):
        MonotonePolicyFit(grid, np.array([[-1, -1]]), samples, reuse_active_set="yes")
    with pytest.raises(InvalidParameterError, match="qp_reuse_active_set"):
        LSPIConfig(qp_reuse_active_set=1)


def test_large_constraint_matrices_stay_sparse_and_give_the_same_fit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    grid, samples, targets = _sequence(2, 30)
    delta = np.array([[-1, -1]])
    dense = MonotonePolicyFit(grid, delta, samples)
    monkeypatch.setattr(active_set, "_DENSE_MAX", 0)       # as for a large grid
    sparse = MonotonePolicyFit(grid, delta, samples)
    assert sp.issparse(sparse._shortcut._c) and not sp.issparse(dense._shortcut._c)
    prev_d = prev_s = np.zeros((1, grid.size))
    for t in targets:
        prev_d, _ = dense.fit(t, prev_d)
        prev_s, _ = sparse.fit(t, prev_s)
        np.testing.assert_allclose(prev_s, prev_d, rtol=0, atol=1e-9)
    assert sparse.stats.reused == dense.stats.reused > 0
