"""Normalized RBF grids and the state-action basis (paper Sec. III-B and IV-B)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import lqrl
from lqrl.learning.basis import RBFGrid, StateActionBasis


def direct_rbf(x: np.ndarray, low: np.ndarray, high: np.ndarray,
               sizes: tuple[int, ...]) -> np.ndarray:
    """Normalized RBFs of one state from the definition, without the Kronecker identity.

    ``φ_i(x) = exp(−Σ_d ((x_d − c_{i,d}) / b_d)²) / Σ_j exp(...)`` with the grid
    indices enumerated in C order (first index slowest) and ``b_d`` the step.
    """
    axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(low, high, sizes)]
    widths = [(hi - lo) / (n - 1) for lo, hi, n in zip(low, high, sizes)]
    raw = []
    for idx in itertools.product(*[range(n) for n in sizes]):
        e = sum(((x[d] - axes[d][i]) / widths[d]) ** 2 for d, i in enumerate(idx))
        raw.append(np.exp(-e))
    raw = np.array(raw)
    return raw / raw.sum()


grid_args = st.integers(1, 3).flatmap(
    lambda D: st.tuples(
        st.lists(st.integers(2, 6), min_size=D, max_size=D),
        st.lists(st.floats(-5, 5), min_size=D, max_size=D),
        st.lists(st.floats(0.1, 10), min_size=D, max_size=D),
        st.integers(0, 2**32 - 1),
    )
)


@given(grid_args)
def test_matches_direct_formula_and_sums_to_one(args: tuple) -> None:
    sizes, low, span, seed = args
    low = np.array(low)
    high = low + np.array(span)
    grid = RBFGrid(low, high, sizes)
    rng = np.random.default_rng(seed)
    x = rng.uniform(low, high, (7, len(sizes)))
    phi = grid(x)
    assert phi.shape == (7, int(np.prod(sizes)))
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(phi >= 0)
    direct = np.array([direct_rbf(xi, low, high, tuple(sizes)) for xi in x])
    np.testing.assert_allclose(phi, direct, rtol=1e-9, atol=1e-15)
    # Vectorised evaluation equals evaluation one state at a time.
    for xi, row in zip(x, phi):
        single = grid(xi)
        assert single.shape == (grid.size,)
        np.testing.assert_allclose(single, row, rtol=1e-12, atol=1e-15)


def test_centres_at_bounds_and_width_is_step() -> None:
    grid = RBFGrid([-np.pi, -16 * np.pi], [np.pi, 16 * np.pi], (9, 5))
    assert grid.ndim == 2 and grid.size == 45
    c = grid.centers()
    assert c.shape == (45, 2)
    np.testing.assert_allclose(c.min(axis=0), [-np.pi, -16 * np.pi])
    np.testing.assert_allclose(c.max(axis=0), [np.pi, 16 * np.pi])
    np.testing.assert_allclose(np.diff(grid.centers_1d[0]), 2 * np.pi / 8)
    np.testing.assert_allclose(np.diff(grid.centers_1d[1]), 32 * np.pi / 4)
    np.testing.assert_allclose(grid.widths, [2 * np.pi / 8, 32 * np.pi / 4])
    # C order: the first grid index varies slowest.
    np.testing.assert_allclose(c[1], [-np.pi, -8 * np.pi])
    np.testing.assert_allclose(c[5], [-np.pi + 2 * np.pi / 8, -16 * np.pi])


def test_peak_at_own_centre() -> None:
    grid = RBFGrid([0.0, 0.0], [1.0, 2.0], (4, 3))
    phi = grid(grid.centers())
    np.testing.assert_array_equal(np.argmax(phi, axis=1), np.arange(grid.size))


def test_custom_widths() -> None:
    grid = RBFGrid([0.0], [1.0], [3], widths=[0.25])
    x = np.array([0.3])
    raw = np.exp(-(((x - np.array([0.0, 0.5, 1.0])) / 0.25) ** 2))
    np.testing.assert_allclose(grid(x), raw / raw.sum())


def test_far_outside_no_underflow() -> None:
    grid = RBFGrid([0.0], [1.0], [5])
    phi = grid(np.array([[100.0], [-100.0]]))
    assert np.all(np.isfinite(phi))
    np.testing.assert_allclose(phi.sum(axis=1), 1.0)
    assert phi[0, -1] == pytest.approx(1.0) and phi[1, 0] == pytest.approx(1.0)


def test_paper_state_action_basis_has_243_functions(problem: lqrl.Problem) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    basis = StateActionBasis(grid, problem.actions)
    assert grid.size == 81
    assert basis.n_actions == 3
    assert basis.size == 243


def test_state_action_block_structure(problem: lqrl.Problem) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    basis = StateActionBasis(grid, problem.actions)
    rng = np.random.default_rng(3)
    x = rng.uniform(problem.state_low, problem.state_high, (6, 2))
    a = np.array([0, 1, 2, 2, 1, 0])
    phi = grid(x)
    phi_xa = basis(x, a)
    assert phi_xa.shape == (6, 243)
    for k in range(6):
        blocks = phi_xa[k].reshape(3, 81)
        np.testing.assert_array_equal(blocks[a[k]], phi[k])
        np.testing.assert_array_equal(np.delete(blocks, a[k], axis=0), 0.0)
        np.testing.assert_array_equal(basis(x[k], int(a[k])), phi_xa[k])
    # Q-values from state RBFs equal φ(x, a)ᵀθ for every action.
    theta = rng.normal(size=243)
    q = basis.q_values(phi, theta)
    for j in range(3):
        np.testing.assert_allclose(q[:, j], basis(x, j) @ theta, rtol=1e-12)


def test_action_index_out_of_range(problem: lqrl.Problem) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (3, 3)),
                             problem.actions)
    with pytest.raises(lqrl.InvalidParameterError, match="action_index"):
        basis(np.zeros(2), 3)


def test_periodic_dimension_wraps_round_the_circle() -> None:
    from lqrl.learning import kernels

    grid = RBFGrid([-np.pi, -5.0], [np.pi, 5.0], (8, 5), periodic=(True, False))
    np.testing.assert_allclose(grid.centers_1d[0], -np.pi + 2 * np.pi * np.arange(8) / 8)
    assert grid.widths[0] == pytest.approx(2 * np.pi / 8)     # the step round the circle
    x = np.random.default_rng(0).uniform([-np.pi, -5], [np.pi, 5], (200, 2))
    shifted = x + np.array([2 * np.pi, 0.0])
    np.testing.assert_allclose(grid(shifted), grid(x), atol=1e-12)
    # continuous across the seam: just below +pi equals just above -pi
    a, b = grid(np.array([np.pi - 1e-9, 1.0])), grid(np.array([-np.pi + 1e-9, 1.0]))
    np.testing.assert_allclose(a, b, atol=1e-7)
    tensor = grid.augment(np.eye(grid.size)[:3])
    out = np.empty(grid.size)
    for row in x[:20]:
        np.testing.assert_allclose(grid.contract(row, tensor), grid(row)[:3], atol=1e-12)
        kernels.rbf_vector(row, *grid.kernel_arrays(), out)
        np.testing.assert_allclose(out, grid(row), atol=1e-12)
    with pytest.raises(lqrl.InvalidParameterError, match="periodic"):
        RBFGrid([0, 0], [1, 1], (3, 3), periodic=(True,))
