"""LSTD-Q (eq. 5-6) and offline LSPI on logged transitions."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import lqrl
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.lstdq import LSTDQ, offline_lspi


def _transitions(problem: lqrl.Problem, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Uniform random states and actions of the problem, one model step each."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(problem.state_low, problem.state_high, (n, problem.nstates))
    a = rng.integers(problem.n_actions, size=n)
    u = problem.actions[a]
    x_next = np.clip(x @ problem.A.T + u @ problem.B.T, problem.state_low, problem.state_high)
    return x, a, u, problem.reward(x, u), x_next


@pytest.mark.parametrize("blockwise", [False, True])
@pytest.mark.parametrize("sizes", [(4, 3), (9, 9)])
def test_batched_add_equals_eq6_per_transition(problem: lqrl.Problem,
                                               sizes: tuple[int, int], blockwise: bool,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Γ and z of a batch equal eq. (6) summed one transition at a time, with one product
    per action and (the large-problem path, forced) one per touched action block."""
    if blockwise:
        from lqrl.learning import lstdq

        monkeypatch.setattr(lstdq, "ITERATIVE_SIZE", 0)
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, sizes),
                             problem.actions)
    x, a, _, r, x_next = _transitions(problem, 400, seed=11)
    a_next = np.random.default_rng(12).integers(problem.n_actions, size=400)
    gamma, reg = problem.gamma, 1e-3
    acc = LSTDQ(basis, gamma, regularization=reg)
    acc.add(basis.grid(x), a, r, basis.grid(x_next), a_next)
    # Eq. (6), one transition at a time, with dense φ(x, u).
    G = reg * np.eye(basis.size)
    z = np.zeros(basis.size)
    for k in range(400):
        f = basis(x[k], int(a[k]))
        f_next = basis(x_next[k], int(a_next[k]))
        G += np.outer(f, f - gamma * f_next)
        z += f * r[k]
    np.testing.assert_allclose(acc.Gamma, G, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(acc.z, z, rtol=1e-10, atol=1e-9)
    assert acc.n_transitions == 400
    np.testing.assert_allclose(G @ acc.solve(), z, rtol=1e-6, atol=1e-6 * np.abs(z).max())


def test_batches_accumulate(problem: lqrl.Problem) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (5, 5)),
                             problem.actions)
    x, a, _, r, x_next = _transitions(problem, 300, seed=13)
    a_next = (a + 1) % 3
    phi, phi_next = basis.grid(x), basis.grid(x_next)
    whole = LSTDQ(basis, 0.9)
    whole.add(phi, a, r, phi_next, a_next)
    parts = LSTDQ(basis, 0.9)
    for sl in (slice(0, 1), slice(1, 120), slice(120, 300)):
        parts.add(phi[sl], a[sl], r[sl], phi_next[sl], a_next[sl])
    np.testing.assert_allclose(parts.Gamma, whole.Gamma, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(parts.z, whole.z, rtol=1e-12, atol=1e-9)
    assert parts.n_transitions == 300


def test_initial_gamma_is_regularised_identity(problem: lqrl.Problem) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (9, 9)),
                             problem.actions)
    acc = LSTDQ(basis, problem.gamma, 1e-3)
    np.testing.assert_array_equal(acc.Gamma, 1e-3 * np.eye(243))
    np.testing.assert_array_equal(acc.z, np.zeros(243))
    # Singular Γ (no data, δ = 0) is solved in the least-squares sense, without error.
    np.testing.assert_array_equal(LSTDQ(basis, problem.gamma).solve(), np.zeros(243))


def test_offline_lspi_beats_zero_policy(problem: lqrl.Problem, zero_score: float,
                                        lqr_score: float) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (9, 9)),
                             problem.actions)
    x, _, u, r, x_next = _transitions(problem, 4000, seed=14)
    calls: list[int] = []
    res = offline_lspi(basis, problem.gamma, x, u[:, 0], r, x_next,
                       callback=lambda i, th: calls.append(i))
    assert res.converged and 1 <= res.iterations <= 30
    assert calls == list(range(1, res.iterations + 1))
    assert res.theta.shape == (243,)
    s = lqrl.score(problem, res.policy)
    # More than half-way from the zero policy to the saturated LQR policy.
    assert s > zero_score + 0.5 * (lqr_score - zero_score)
    # And never better than optimal by more than the truncation tolerance (sanity).
    assert s < lqr_score + 5.0


def test_offline_lspi_refuses_inputs_outside_action_set(problem: lqrl.Problem) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (3, 3)),
                             problem.actions)
    x, _, u, r, x_next = _transitions(problem, 20, seed=15)
    u = u.copy()
    u[7] = 5.0
    with pytest.raises(lqrl.InvalidParameterError, match=r"^u: expected .*got .*5\.0.* at row 7"):
        offline_lspi(basis, problem.gamma, x, u, r, x_next)
    u[7] = 10.0 + 1e-9  # close is not equal: nothing is quantized
    with pytest.raises(lqrl.InvalidParameterError, match="u"):
        offline_lspi(basis, problem.gamma, x, u, r, x_next)


def test_actions_never_taken_get_exactly_zero_parameters() -> None:
    """Rows δ·e_i of an action without transitions: θ_i = 0 exactly, so greedy ties among
    untried actions still go to the first one (not to rounding noise)."""
    problem = lqrl.dc_motor_problem()
    grid = lqrl.learning.basis.RBFGrid(problem.state_low, problem.state_high, (9, 9))
    basis = lqrl.learning.basis.StateActionBasis(grid, problem.actions)
    acc = LSTDQ(basis, problem.gamma, 1e-3)
    rng = np.random.default_rng(0)
    x = rng.uniform(problem.state_low, problem.state_high, (50, 2))
    xn = rng.uniform(problem.state_low, problem.state_high, (50, 2))
    a = rng.integers(2, size=50)                      # actions 0 and 1 only
    a_next = rng.integers(3, size=50)                 # the policy may pick action 2
    acc.add(grid(x), a, rng.uniform(-5, 0, 50), grid(xn), a_next)
    theta = acc.solve().reshape(3, grid.size)
    assert np.all(theta[2] == 0.0)
    assert np.all(theta[:2] != 0.0)
    np.testing.assert_allclose(acc.Gamma @ theta.ravel(), acc.z, atol=1e-9)


def _setup() -> tuple[lqrl.Problem, RBFGrid, StateActionBasis]:
    problem = lqrl.dc_motor_problem()
    grid = lqrl.learning.basis.RBFGrid(problem.state_low, problem.state_high, (9, 9))
    return problem, grid, lqrl.learning.basis.StateActionBasis(grid, problem.actions)


def test_an_empty_batch_adds_nothing() -> None:
    """An empty batch is a no-op (the learner never sends one; offline data may)."""
    problem, grid, basis = _setup()
    acc = LSTDQ(basis, problem.gamma, 1e-3)
    empty = np.empty(0, dtype=np.int64)
    acc.add(np.empty((0, grid.size)), empty, np.empty(0), np.empty((0, grid.size)), empty)
    assert acc.n_transitions == 0
    np.testing.assert_array_equal(acc.Gamma, 1e-3 * np.eye(basis.size))


def test_an_untried_first_action_gets_exactly_zero_parameters() -> None:
    """Action 0 untried: the greedy choice at θ = 0, so the usual a_next. A plain LU
    of Γ gives it rounding noise (3.9e-11 here, from row pivoting); solve() must not."""
    problem, grid, basis = _setup()
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(20):
        acc = LSTDQ(basis, problem.gamma, 1e-3)
        x = rng.uniform(problem.state_low, problem.state_high, (60, 2))
        xn = rng.uniform(problem.state_low, problem.state_high, (60, 2))
        a = rng.integers(1, 3, size=60)              # actions 1 and 2 only
        a_next = rng.integers(3, size=60)            # the policy may pick action 0
        acc.add(grid(x), a, rng.uniform(-5, 0, 60), grid(xn), a_next)
        theta = acc.solve().reshape(3, grid.size)
        worst = max(worst, float(np.abs(theta[0]).max()))
    assert worst == 0.0


def test_add_does_not_hold_every_row_in_every_action_block_at_once() -> None:
    """offline_lspi passes its whole data set to add(): the work array must not hold
    every row in every action block at once (that was 1145 MiB for M = 20000 transitions
    on a 4-D grid of 5^4 RBFs with 9 actions)."""
    problem, grid, basis = _setup()
    rng = np.random.default_rng(1)
    m = 30000
    phi = grid(rng.uniform(problem.state_low, problem.state_high, (m, 2)))
    phin = grid(rng.uniform(problem.state_low, problem.state_high, (m, 2)))
    a, a_next = rng.integers(3, size=m), rng.integers(3, size=m)
    acc = LSTDQ(basis, problem.gamma, 1e-3)
    tracemalloc.start()
    try:
        acc.add(phi, a, rng.uniform(-5, 0, m), phin, a_next)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    full_w = m * basis.size * 8
    assert peak < 0.9 * full_w, f"peak {peak / 2**20:.0f} MiB, w alone {full_w / 2**20:.0f} MiB"


def test_iterative_solve_equals_a_fresh_lu_solve(problem: lqrl.Problem,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The large-problem path (forced on 3 x 49 unknowns) over blocks of 20 transitions:
    each θ has relative residual ‖Γθ - z‖/‖z‖ <= ITERATIVE_RTOL on the current Γ and
    equals numpy's LU solve to 1e-8 (relative to max|θ|); the Woodbury update is
    accepted for most blocks, so the check is not only of the fresh inverses."""
    from lqrl.learning import lstdq

    monkeypatch.setattr(lstdq, "ITERATIVE_SIZE", 0)
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (7, 7)),
                             problem.actions)
    acc = LSTDQ(basis, problem.gamma, regularization=1e-3)
    x, a, _, r, x_next = _transitions(problem, 1000, seed=21)
    a_next = np.random.default_rng(22).integers(problem.n_actions, size=1000)
    phi, phi_next = basis.grid(x), basis.grid(x_next)
    for start in range(0, 1000, 20):         # 20 < 147 / 4: updated, not re-inverted
        part = slice(start, start + 20)
        acc.add(phi[part], a[part], r[part], phi_next[part], a_next[part])
        theta = acc.solve()
        z = acc.z
        assert np.linalg.norm(acc.Gamma @ theta - z) <= lstdq.ITERATIVE_RTOL * np.linalg.norm(z)
        exact = np.linalg.solve(acc.Gamma, z)
        np.testing.assert_allclose(theta, exact, rtol=0, atol=1e-8 * np.abs(exact).max())
    counts = acc.solve_counts
    assert counts["updated"] + counts["factored"] == 50
    assert counts["updated"] > counts["factored"]


def test_small_problems_keep_the_direct_solve(problem: lqrl.Problem) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (9, 9)),
                             problem.actions)
    x, a, _, r, x_next = _transitions(problem, 500, seed=23)
    acc = LSTDQ(basis, problem.gamma, regularization=1e-3)
    acc.add(basis.grid(x), a, r, basis.grid(x_next), (a + 1) % 3)
    acc.solve()
    assert basis.size <= 1000
    assert acc.solve_counts == {"updated": 0, "factored": 0}


@pytest.mark.parametrize("regularization,count", [(1e-3, 30), (0.0, 300)])
def test_large_path_starts_from_the_diagonal_inverse(problem: lqrl.Problem,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     regularization: float,
                                                     count: int) -> None:
    """With a regularization the first solve of a large problem is a Woodbury update of
    the exact inverse of the diagonal Γ (nothing factored), without one (Γ = 0 has no
    inverse; enough transitions to make Γ regular) it factors; both equal numpy's solve."""
    from lqrl.learning import lstdq

    monkeypatch.setattr(lstdq, "ITERATIVE_SIZE", 0)
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (7, 7)),
                             problem.actions)
    acc = LSTDQ(basis, problem.gamma, regularization=regularization)
    x, a, _, r, x_next = _transitions(problem, count, seed=24)
    a_next = np.random.default_rng(25).integers(problem.n_actions, size=count)
    acc.add(basis.grid(x), a, r, basis.grid(x_next), a_next)
    theta = acc.solve()
    exact = np.linalg.solve(acc.Gamma, acc.z)
    np.testing.assert_allclose(theta, exact, rtol=0, atol=1e-8 * np.abs(exact).max())
    expected = {"updated": 1, "factored": 0} if regularization else {"updated": 0,
                                                                     "factored": 1}
    assert acc.solve_counts == expected


def test_large_path_sequence_with_a_diagonal_prior(problem: lqrl.Problem,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The LQR seed's diagonal prior (Γ += w I, z += w θ₀ before any transition), then
    blocks of updates, one of them with an action left untried and one larger than n / 4
    (so the inverse is recomputed): every solve equals numpy's solve of the current Γ."""
    from lqrl.learning import lstdq

    monkeypatch.setattr(lstdq, "ITERATIVE_SIZE", 0)
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (7, 7)),
                             problem.actions)
    acc = LSTDQ(basis, problem.gamma, regularization=1e-3)
    rng = np.random.default_rng(26)
    acc.Gamma += 0.5 * np.eye(basis.size)
    acc.z += 0.5 * rng.normal(size=basis.size)
    x, a, _, r, x_next = _transitions(problem, 400, seed=27)
    a = np.where(np.arange(400) < 20, 0, a)           # the first block tries action 0 only
    a_next = rng.integers(problem.n_actions, size=400)
    phi, phi_next = basis.grid(x), basis.grid(x_next)
    blocks = [(0, 20), (20, 30), (30, 45), (45, 60), (60, 300), (300, 320)]
    for part in (slice(*b) for b in blocks):
        acc.add(phi[part], a[part], r[part], phi_next[part], a_next[part])
        theta = acc.solve()
        exact = np.linalg.solve(acc.Gamma, acc.z)
        np.testing.assert_allclose(theta, exact, rtol=0, atol=1e-9 * np.abs(exact).max())
    # the untried first block is solved without the inverse, the next three update the
    # prior's diagonal inverse, the 240-transition block (> 147 / 4) recomputes it
    assert acc.solve_counts == {"updated": 4, "factored": 1}


@pytest.mark.parametrize("large", [False, True])
def test_add_to_a_fortran_ordered_gamma(problem: lqrl.Problem, monkeypatch: pytest.MonkeyPatch,
                                        large: bool) -> None:
    """Γ set from outside in Fortran order (e.g. read from a file) still accumulates: the
    in-place products of the large path must not write into a copy."""
    from lqrl.learning import lstdq

    if large:
        monkeypatch.setattr(lstdq, "ITERATIVE_SIZE", 0)
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (5, 5)),
                             problem.actions)
    x, a, _, r, x_next = _transitions(problem, 200, seed=28)
    phi, phi_next = basis.grid(x), basis.grid(x_next)
    reference = LSTDQ(basis, 0.9, 1e-3)
    reference.add(phi, a, r, phi_next, (a + 1) % 3)
    acc = LSTDQ(basis, 0.9, 1e-3)
    acc.Gamma = np.asfortranarray(acc.Gamma)
    acc.add(phi, a, r, phi_next, (a + 1) % 3)
    np.testing.assert_allclose(acc.Gamma, reference.Gamma, rtol=1e-12, atol=1e-12)


def test_singular_capacitance_falls_back_to_a_fresh_inverse(problem: lqrl.Problem,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """If the Woodbury capacitance matrix cannot be inverted, the solve factors Γ afresh
    instead of failing, and still equals numpy's solve."""
    from lqrl.learning import lstdq

    monkeypatch.setattr(lstdq, "ITERATIVE_SIZE", 0)

    def singular(matrix: np.ndarray) -> np.ndarray:
        raise np.linalg.LinAlgError("Singular matrix")

    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (7, 7)),
                             problem.actions)
    acc = LSTDQ(basis, problem.gamma, regularization=1e-3)
    x, a, _, r, x_next = _transitions(problem, 30, seed=29)
    acc.add(basis.grid(x), a, r, basis.grid(x_next), (a + 1) % 3)
    monkeypatch.setattr(lstdq.np.linalg, "inv", singular)
    theta = acc.solve()
    exact = np.linalg.solve(acc.Gamma, acc.z)
    np.testing.assert_allclose(theta, exact, rtol=0, atol=1e-8 * np.abs(exact).max())
    assert acc.solve_counts == {"updated": 0, "factored": 1}
