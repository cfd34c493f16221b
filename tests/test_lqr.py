"""Discounted LQR through python-control, the paper's convention and δ_mon."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import lqrl
from lqrl.control.lqr import DEFAULT_SIGN_RTOL, LQRDesign, monotonicity_from_gain


def riccati_value_iteration(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                            gamma: float, tol: float = 1e-12,
                            max_iter: int = 200_000) -> tuple[np.ndarray, np.ndarray]:
    """Discounted Riccati fixed point by value iteration (independent of python-control).

    ``P <- Q + γ AᵀPA − γ² AᵀPB (R + γ BᵀPB)⁻¹ BᵀPA`` from ``P = 0``; the
    maximising input is ``u = L x`` with ``L = −γ (R + γ BᵀPB)⁻¹ BᵀPA``.
    """
    P = np.zeros_like(Q)
    for _ in range(max_iter):
        S = R + gamma * B.T @ P @ B
        G = gamma * B.T @ P @ A
        new = Q + gamma * A.T @ P @ A - G.T @ np.linalg.solve(S, G)
        if np.max(np.abs(new - P)) <= tol * max(1.0, np.max(np.abs(new))):
            P = new
            break
        P = new
    else:  # pragma: no cover - a failure of the test's own iteration
        raise AssertionError("value iteration did not converge")
    L = -gamma * np.linalg.solve(R + gamma * B.T @ P @ B, B.T @ P @ A)
    return L, P


@pytest.mark.parametrize("gamma", [0.95, 0.98])
def test_gain_equals_independent_riccati_iteration(problem: lqrl.Problem, gamma: float) -> None:
    design = lqrl.discounted_lqr(problem, gamma)
    L, P = riccati_value_iteration(problem.A, problem.B, problem.Q, problem.R, gamma)
    np.testing.assert_allclose(design.L, L, rtol=1e-7)
    np.testing.assert_allclose(design.S, P, rtol=1e-7)
    np.testing.assert_allclose(design.K, -design.L)
    assert design.gamma == gamma


def test_default_gamma_is_the_problems(problem: lqrl.Problem, design: LQRDesign) -> None:
    np.testing.assert_array_equal(design.L, lqrl.discounted_lqr(problem, 0.95).L)
    # DESIGN.md: L ≈ [−11.16, −0.669] at γ = 0.95.
    np.testing.assert_allclose(design.L[0], [-11.16, -0.669], atol=5e-3)


def test_gamma_098_truncates_to_paper_gain(problem: lqrl.Problem) -> None:
    L = lqrl.discounted_lqr(problem, 0.98).L[0]
    np.testing.assert_allclose(np.trunc(L * 100) / 100, [-12.92, -0.68], atol=1e-12)
    # Truncated, not rounded: rounding to two decimals does not give the paper's figure.
    assert not np.allclose(np.round(L, 2), [-12.92, -0.68], atol=1e-12)


@pytest.mark.parametrize("gamma", [0.95, 0.98])
def test_delta_mon_is_decreasing_in_both_states(problem: lqrl.Problem, gamma: float) -> None:
    d = lqrl.discounted_lqr(problem, gamma).delta_mon
    assert d.shape == (1, 2)
    np.testing.assert_array_equal(d, [[-1, -1]])
    assert np.issubdtype(d.dtype, np.integer)


def test_closed_loop_eigenvalues_of_unscaled_system(problem: lqrl.Problem,
                                                    design: LQRDesign) -> None:
    expected = np.linalg.eigvals(problem.A + problem.B @ design.L)
    np.testing.assert_allclose(np.sort_complex(design.closed_loop_eigenvalues),
                               np.sort_complex(expected), rtol=1e-10)
    # ... and not those of the √γ-scaled system.
    s = np.sqrt(problem.gamma)
    scaled = np.linalg.eigvals(s * (problem.A + problem.B @ design.L))
    assert not np.allclose(np.sort_complex(design.closed_loop_eigenvalues),
                           np.sort_complex(scaled))
    assert np.all(np.abs(design.closed_loop_eigenvalues) < 1)


def test_S_satisfies_discounted_riccati_equation(problem: lqrl.Problem, design: LQRDesign) -> None:
    A, B, Q, R, g = problem.A, problem.B, problem.Q, problem.R, problem.gamma
    S = design.S
    rhs = Q + g * A.T @ S @ A - g**2 * A.T @ S @ B @ np.linalg.solve(
        R + g * B.T @ S @ B, B.T @ S @ A)
    np.testing.assert_allclose(S, rhs, rtol=1e-9)
    np.testing.assert_allclose(S, S.T, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(S) > 0)


def test_policy_convention_u_equals_L_x(problem: lqrl.Problem, design: LQRDesign) -> None:
    x = np.array([[0.3, -2.0], [-3.0, 40.0]])
    np.testing.assert_allclose(design.policy(x), x @ design.L.T)
    np.testing.assert_allclose(design.policy(x, problem), np.clip(x @ design.L.T, -10, 10))


def test_negligible_gain_entry_gives_no_constraint_and_warns() -> None:
    # State 2 is decoupled from the input: its gain entry is exactly zero.
    sys = control.ss(np.diag([0.9, 0.5]), [[1.0], [0.0]], np.eye(2), np.zeros((2, 1)), 0.1)
    p = lqrl.Problem(system=sys, Q=np.eye(2), R=np.eye(1), gamma=0.9, state_low=[-1, -1],
                     state_high=[1, 1], input_low=[-1], input_high=[1], actions=[-1, 0, 1])
    with pytest.warns(lqrl.MonotonicityWarning, match=r"L\[0, 1\]"):
        design = lqrl.discounted_lqr(p)
    np.testing.assert_array_equal(design.delta_mon, [[-1, 0]])


def test_sign_tolerance_is_relative_to_row_maximum() -> None:
    L = np.array([[10.0, 0.5 * DEFAULT_SIGN_RTOL * 10.0, -2.0], [1e-9, -1e-9, 3e-9]])
    with pytest.warns(lqrl.MonotonicityWarning) as rec:
        d = monotonicity_from_gain(L)
    assert len(rec) == 1
    np.testing.assert_array_equal(d, [[1, 0, -1], [1, -1, 1]])
    # With a zero tolerance, only exact zeros would drop out, and nothing warns.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(monotonicity_from_gain(L, rtol=0.0), np.sign(L))


def _rescaled(problem: lqrl.Problem, scale: np.ndarray) -> lqrl.Problem:
    """``problem`` with state ``d`` measured in units ``scale[d]`` times smaller
    (``x' = S x``): the same control problem in other units."""
    S, Si = np.diag(scale), np.diag(1.0 / scale)
    sys = control.ss(S @ problem.A @ Si, S @ problem.B, np.eye(problem.nstates),
                     np.zeros((problem.nstates, problem.ninputs)), problem.dt)
    return lqrl.Problem(system=sys, Q=Si @ problem.Q @ Si, R=problem.R, gamma=problem.gamma,
                        state_low=scale * problem.state_low,
                        state_high=scale * problem.state_high,
                        input_low=problem.input_low, input_high=problem.input_high,
                        actions=problem.actions, name="rescaled")


@pytest.mark.parametrize("scale", [[1e4, 1.0, 1.0], [1.0, 1e-4, 1.0], [1e-3, 1.0, 1e3]])
def test_negligible_gain_rule_does_not_depend_on_units(scale: list[float]) -> None:
    base = lqrl.get_problem("two_inertia")
    other = _rescaled(base, np.array(scale))
    with warnings.catch_warnings():
        warnings.simplefilter("error", lqrl.MonotonicityWarning)
        d0 = lqrl.discounted_lqr(base)
        d1 = lqrl.discounted_lqr(other)
    # the same gain in other units: L' = L S⁻¹ (to the Riccati solver's rounding)
    np.testing.assert_allclose(d1.L, d0.L / np.array(scale), rtol=1e-6)
    np.testing.assert_array_equal(d1.delta_mon, d0.delta_mon)


def test_negligible_gain_rule_weighs_entries_by_the_box() -> None:
    L = np.array([[-2.0, 1e-2, 0.5]])
    # raw: 1e-2 is 0.005 of 2, kept; over a box 1e-3 as wide it is negligible
    assert monotonicity_from_gain(L).tolist() == [[-1, 1, 1]]
    with pytest.warns(lqrl.MonotonicityWarning, match=r"L\[0, 1\].*box width"):
        delta = monotonicity_from_gain(L, span=[1.0, 1e-3, 1.0])
    assert delta.tolist() == [[-1, 0, 1]]
    with pytest.raises(lqrl.InvalidParameterError, match="span"):
        monotonicity_from_gain(L, span=[1.0, 0.0, 1.0])
