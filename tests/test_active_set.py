"""The hand-written active-set methods of the monotone improvement (lqrl.learning.active_set).

A QP re-solved on the previous active set (the shortcut of small fits), on the
previous working set or on the one the plateau method finds (large fits) must
be the QP's optimum or be refused; the fit with a method in front of the backend
must equal the fit that calls the backend every time.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from lqrl import LSPIConfig
from lqrl.errors import InvalidParameterError
from lqrl.learning import active_set, graphs, monotone_fit
from lqrl.learning.active_set import ActiveSetShortcut, ShortcutBackend, WorkingSetBackend
from lqrl.learning.basis import RBFGrid
from lqrl.learning.monotone_fit import MonotonePolicyFit
from lqrl.learning.plateau_search import PlateauActiveSet
from lqrl.learning.plateau_set import DifferenceActiveSet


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


@pytest.mark.parametrize(("solver", "wrapped"), [("qpoases", True), ("casadi:qrqp", True),
                                                ("daqp", False), ("osqp", False)])
def test_small_fits_put_the_shortcut_in_front_of_casadi_backends_only(
        solver: str, wrapped: bool) -> None:
    """Below LARGE_FIT_SIZE the shortcut stands in front of the CasADi backends (each call
    costs about 1 ms there); a native library solves every QP alone."""
    grid, samples, _ = _sequence(0, 1)
    fit = MonotonePolicyFit(grid, np.array([[-1, -1]]), samples, solver=solver)
    assert grid.size <= monotone_fit.LARGE_FIT_SIZE
    assert isinstance(fit.backend, ShortcutBackend) is wrapped
    assert not isinstance(fit.backend, WorkingSetBackend)
    plain = MonotonePolicyFit(grid, np.array([[-1, -1]]), samples, solver=solver,
                              reuse_active_set=False)
    assert not isinstance(plain.backend, ShortcutBackend)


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
    assert isinstance(sparse.backend, ShortcutBackend)
    assert sp.issparse(sparse.backend.shortcut._c) and not sp.issparse(dense.backend.shortcut._c)
    prev_d = prev_s = np.zeros((1, grid.size))
    for t in targets:
        prev_d, _ = dense.fit(t, prev_d)
        prev_s, _ = sparse.fit(t, prev_s)
        np.testing.assert_allclose(prev_s, prev_d, rtol=0, atol=1e-9)
    assert sparse.stats.reused == dense.stats.reused > 0


# -- the plateau-tolerant working set of large fits (DifferenceActiveSet) -------------

def test_difference_working_set_solves_a_plateau_with_dependent_rows() -> None:
    """x0 <= x1, x1 <= x2, x0 <= x2: a cycle of rows (dependent) on one plateau."""
    rows = sp.csr_matrix([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [1.0, 0.0, -1.0]])
    work = DifferenceActiveSet(np.eye(3), rows)
    g = np.array([-3.0, -2.0, -1.0])      # unconstrained optimum (3, 2, 1): all violated
    # the optimum: all equal to the mean 2 (projection onto the diagonal)
    work.remember(np.array([2.0, 2.0, 2.0]), np.array([1.0, 0.0, 1.0]))
    np.testing.assert_allclose(work.solve(g), [2.0, 2.0, 2.0], atol=1e-12)
    # a linear term whose optimum leaves the plateau is refused (negative multiplier)
    work.remember(np.array([2.0, 2.0, 2.0]), np.array([1.0, 0.0, 1.0]))
    assert work.solve(np.array([-1.0, -2.0, -3.0])) is None


def test_difference_working_set_refuses_other_rows() -> None:
    with pytest.raises(InvalidParameterError, match="constraints"):
        DifferenceActiveSet(np.eye(2), sp.csr_matrix([[1.0, 1.0]]))


def _grid_sequence(seed: int, n: int) -> tuple[RBFGrid, np.ndarray, list[np.ndarray]]:
    """Bang-bang targets on a 3-D grid (plateaus), flipped in a few samples at a time."""
    rng = np.random.default_rng(seed)
    grid = RBFGrid([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], (4, 4, 4))
    samples = rng.uniform(grid.low, grid.high, (300, 3))
    levels = np.array([-10.0, 0.0, 10.0])
    base = np.digitize(samples @ [3.0, 2.0, 1.0], [-0.5, 0.5])
    targets = []
    for _ in range(n):
        base = base.copy()
        flip = rng.choice(len(base), 4, replace=False)
        base[flip] = rng.integers(3, size=4)
        targets.append(levels[base][:, None])
    return grid, samples, targets


def test_large_fit_path_equals_the_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    """The large-fit path (forced on a 64-RBF grid) gives the backend's solutions to 1e-6.

    1e-6 (relative to the 10-V action range: 1e-7) is far above the solvers' own
    accuracy here: the working-set solutions pass the KKT conditions to 1e-9."""
    monkeypatch.setattr(monotone_fit, "LARGE_FIT_SIZE", 0)
    grid, samples, targets = _grid_sequence(0, 25)
    delta = np.array([[1, 1, 1]])
    large = MonotonePolicyFit(grid, delta, samples)
    plain = MonotonePolicyFit(grid, delta, samples, reuse_active_set=False)
    assert isinstance(large.backend, WorkingSetBackend)
    assert not isinstance(plain.backend, WorkingSetBackend)
    prev_l = prev_p = np.zeros((1, grid.size))
    for t in targets:
        prev_l, ok_l = large.fit(t, prev_l)
        prev_p, ok_p = plain.fit(t, prev_p)
        assert ok_l and ok_p
        assert np.max(large.constraints @ prev_l.ravel()) <= 1e-8
        np.testing.assert_allclose(prev_l, prev_p, rtol=0, atol=1e-6)
    assert large.stats.failures == 0
    assert large.stats.reused > 0          # the working set carried over at least once
    assert large.backend.finder_solves > 0  # and the plateau finder found a new one


def test_plateau_finder_reaches_qpoases_optimum_from_the_previous_solution(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """PlateauActiveSet, started at each previous optimum, returns qpOASES' optimum of
    the next QP (to qpOASES' 1e-6, see above) with nonnegative multipliers that satisfy
    stationarity to the flow's integer scaling (2⁻²⁰ of the largest residual entry)."""
    monkeypatch.setattr(monotone_fit, "LARGE_FIT_SIZE", 10**9)
    grid, samples, targets = _grid_sequence(1, 15)
    delta = np.array([[1, 1, 1]])
    plain = MonotonePolicyFit(grid, delta, samples, reuse_active_set=False)
    phi = plain.phi
    h = 2.0 * phi.T @ phi
    c = sp.csr_matrix(plain.constraints)
    finder = PlateauActiveSet(h, c)
    prev = np.zeros(grid.size)
    for t in targets:
        exact, ok = plain.fit(t, prev.reshape(1, -1))
        assert ok
        g = -2.0 * phi.T @ t[:, 0]
        found = finder.solve(g, prev, 1e-9)
        assert found is not None
        x, lam = found
        np.testing.assert_allclose(x, exact.ravel(), rtol=0, atol=1e-6)
        assert lam.min() >= 0.0 and np.max(c @ x) <= 1e-9
        r = h @ x + g
        assert np.abs(r + c.T @ lam).max() <= 1e-4 * max(1.0, np.abs(r).max())
        prev = exact.ravel()


def test_plateau_finder_refuses_an_infeasible_start() -> None:
    finder = PlateauActiveSet(np.eye(2), sp.csr_matrix([[1.0, -1.0]]))
    assert finder.solve(np.zeros(2), np.array([1.0, 0.0])) is None
    x, lam = finder.solve(np.array([-1.0, 1.0]), np.zeros(2))    # optimum x0 = x1 = 0
    np.testing.assert_allclose(x, [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(lam, [1.0], rtol=1e-5)           # stationarity: -1 + λ = 0


def test_plateau_finder_refuses_other_rows() -> None:
    with pytest.raises(InvalidParameterError, match="constraints"):
        PlateauActiveSet(np.eye(2), sp.csr_matrix([[1.0, 1.0]]))


def _finder_case() -> tuple[np.ndarray, sp.csr_matrix, list[np.ndarray], np.ndarray]:
    """Hessian, constraints, linear terms and a feasible start of the 3-D grid sequence."""
    grid, samples, targets = _grid_sequence(2, 6)
    fit = MonotonePolicyFit(grid, np.array([[1, 1, 1]]), samples, reuse_active_set=False)
    phi = fit.phi
    gs = [-2.0 * phi.T @ t[:, 0] for t in targets]
    return 2.0 * phi.T @ phi, sp.csr_matrix(fit.constraints), gs, np.zeros(grid.size)


def test_plateau_finder_flow_from_arrays_equals_the_sparse_form() -> None:
    """The maximum flow's graph and cut built from arrays (rows joining distinct pairs)
    give the same steps as the scipy.sparse form used when pairs repeat."""
    h, c, gs, x0 = _finder_case()
    fast = PlateauActiveSet(h, c)
    slow = PlateauActiveSet(h, c)
    assert fast._unique
    slow._unique = False
    steps = []
    for g in gs:
        xf, lf = fast.solve(g, x0, 1e-9)
        xs, ls = slow.solve(g, x0, 1e-9)
        assert fast.iterations == slow.iterations
        steps.append(fast.iterations)
        np.testing.assert_array_equal(xf, xs)
        np.testing.assert_array_equal(lf, ls)
        x0 = xf
    assert max(steps) > 2                  # rows entered and left on the way


def test_handed_over_plateaus_give_the_same_working_set_solution() -> None:
    """A working set given the finder's factorized plateaus solves exactly as one that
    factorizes them itself, and a partition whose rows differ is not used."""
    h, c, gs, x0 = _finder_case()
    finder = PlateauActiveSet(h, c)
    for g in gs:
        xf, lam = finder.solve(g, x0, 1e-9)
        part = finder.partition
        assert part is not None and part.k == int(part.labels.max()) + 1
        given, fresh = DifferenceActiveSet(h, c), DifferenceActiveSet(h, c)
        given.remember(xf, lam, 1e-9, part)
        fresh.remember(xf, lam, 1e-9)
        x_given, x_fresh = given.solve(g), fresh.solve(g)
        assert x_fresh is not None
        np.testing.assert_allclose(x_given, x_fresh, rtol=0, atol=1e-12)
        other = part._replace(rows=part.rows[1:])          # not the working set: ignored
        fresh.remember(xf, lam, 1e-9, other)
        np.testing.assert_array_equal(fresh.solve(g), x_fresh)
        x0 = xf


def test_refined_multipliers_certify_stationarity_to_rounding() -> None:
    """The second flow of PlateauActiveSet.refine turns the finder's rounded flow
    (stationary to 2⁻²⁰ of the residual) into multipliers that are nonnegative and
    stationary to 1e-9 relative, on the same working set."""
    h, c, gs, x0 = _finder_case()
    finder = PlateauActiveSet(h, c)
    for g in gs:
        x, lam = finder.solve(g, x0, 1e-9)
        rows = finder.partition.rows
        r = h @ x + g
        before = np.abs(r + c.T @ lam).max()
        refined = finder.refine(x, g, lam, rows)
        assert refined is not None and refined.min() >= 0.0
        assert np.all(refined[np.setdiff1d(np.arange(c.shape[0]), rows)] == 0.0)
        after = np.abs(r + c.T @ refined).max()
        assert after <= 1e-9 * max(1.0, np.abs(g).max())
        assert after <= before
        x0 = x


def test_subtree_sums_solve_the_forest_system() -> None:
    """C_Tᵀ δ = e on a forest of difference rows (both orientations, scaled rows, two
    trees and an isolated node), for e summing to zero on each tree."""
    i = np.array([0, 2, 1, 4, 6])
    j = np.array([1, 1, 3, 5, 4])          # trees {0, 1, 2, 3} and {4, 5, 6}; 7 alone
    s = np.array([1.0, 2.0, 0.5, 1.0, 3.0])
    labels = np.array([0, 0, 0, 0, 1, 1, 1, 2])
    rng = np.random.default_rng(0)
    e = rng.normal(size=8)
    for k in range(3):
        e[labels == k] -= e[labels == k].mean()
    delta = graphs.SubtreeSums(i, j, s, labels).solve(e)
    c_t = sp.csr_matrix((np.concatenate([s, -s]), (np.r_[0:5, 0:5], np.concatenate([i, j]))),
                        shape=(5, 8))
    np.testing.assert_allclose(c_t.T @ delta, e, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_minimum_spanning_tree_forest_equals_kruskal_in_order(seed: int) -> None:
    """forest_in_order (scipy's minimum spanning tree, positions as weights) keeps the
    same edges as Kruskal's rule on the given order by union-find, on random graphs
    with several components, isolated nodes and both edge orientations."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 60))
    pairs = np.array([(a, b) for a in range(n) for b in range(a + 1, n)])
    m = int(rng.integers(1, min(len(pairs), 3 * n) + 1))
    pick = pairs[rng.choice(len(pairs), m, replace=False)]
    flip = rng.random(m) < 0.5
    i = np.where(flip, pick[:, 1], pick[:, 0])
    j = np.where(flip, pick[:, 0], pick[:, 1])
    assert graphs.unique_pairs(i, j, n)
    fast = graphs.forest_in_order(i, j, n, True)
    np.testing.assert_array_equal(fast, graphs.spanning_forest(i, j, n))
    assert fast.dtype == np.int64
    # a forest: no more edges than nodes minus components of the whole graph
    k, _ = connected_components(sp.csr_matrix((np.ones(m), (i, j)), shape=(n, n)),
                                directed=False)
    assert fast.size == n - k


def test_large_fit_refines_the_flow_certificate_when_the_working_set_check_fails(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """WorkingSetBackend.solve's refine branch: with the working-set solve refused until the
    plateau finder's multipliers have been refined, every QP is solved on the refined
    certificate, which passes the KKT conditions to rtol = 1e-9 (independently checked
    here) and gives qpOASES' solution to its accuracy 1e-6 (see above)."""
    monkeypatch.setattr(monotone_fit, "LARGE_FIT_SIZE", 0)
    grid, samples, targets = _grid_sequence(3, 12)
    delta = np.array([[1, 1, 1]])
    large = MonotonePolicyFit(grid, delta, samples)
    plain = MonotonePolicyFit(grid, delta, samples, reuse_active_set=False)
    path = large.backend
    assert isinstance(path, WorkingSetBackend)
    working, finder = path.working, path.finder
    solve, refine = working.solve, finder.refine
    refined = {"pending": False, "calls": 0, "accepted": 0}

    def refine_spy(x: np.ndarray, g: np.ndarray, multipliers: np.ndarray,
                   rows: np.ndarray) -> np.ndarray | None:
        lam = refine(x, g, multipliers, rows)
        refined["calls"] += 1
        refined["pending"] = lam is not None
        if lam is not None:    # stationary to rounding before the working set's correction
            assert lam.min() >= 0.0
            assert np.abs(h @ x + g + c.T @ lam).max() <= 1e-9 * max(1.0, np.abs(g).max())
        return lam

    def solve_after_refine(g: np.ndarray) -> np.ndarray | None:
        if not refined["pending"]:
            return None                    # as if the rounded certificate were refused
        refined["pending"] = False
        x = solve(g)
        refined["accepted"] += x is not None
        return x

    h = 2.0 * large.phi.T @ large.phi
    c = sp.csr_matrix(large.constraints)
    monkeypatch.setattr(working, "solve", solve_after_refine)
    monkeypatch.setattr(finder, "refine", refine_spy)
    prev_l = prev_p = np.zeros((1, grid.size))
    for t in targets:
        before = path.finder_solves
        prev_l, ok_l = large.fit(t, prev_l)
        prev_p, ok_p = plain.fit(t, prev_p)
        assert ok_l and ok_p
        assert path.finder_solves == before + 1          # solved by the refine branch
        x = prev_l.ravel()
        g = -2.0 * large.phi.T @ t[:, 0]
        lam = np.zeros(c.shape[0])
        lam[working.active] = working._lam               # the certificate accepted
        xscale = 1e-9 * max(1.0, np.abs(x).max())
        gscale = 1e-9 * max(1.0, np.abs(g).max())
        cx = c @ x
        assert cx.max() <= xscale                        # primal feasible
        assert lam.min() >= -gscale                      # dual feasible
        assert np.abs(cx[working.active]).max() <= xscale   # complementary
        assert np.abs(h @ x + g + c.T @ lam).max() <= gscale     # stationary
        np.testing.assert_allclose(prev_l, prev_p, rtol=0, atol=1e-6)
    assert refined["calls"] == refined["accepted"] == len(targets)
    assert large.stats.failures == 0 and large.stats.reused == 0


def test_large_fit_path_failure_does_not_escape_fit(monkeypatch: pytest.MonkeyPatch) -> None:
    """A hand-written pass that throws hands the QP to the backend, never an exception
    out of ``fit`` (documented never to raise)."""
    monkeypatch.setattr(monotone_fit, "LARGE_FIT_SIZE", 0)
    grid, samples, targets = _grid_sequence(0, 4)
    delta = np.array([[1, 1, 1]])
    large = MonotonePolicyFit(grid, delta, samples)
    plain = MonotonePolicyFit(grid, delta, samples, reuse_active_set=False)

    def broken(*args: object, **kwargs: object) -> None:
        raise np.linalg.LinAlgError("singular")

    monkeypatch.setattr(large.backend.finder, "solve", broken)
    monkeypatch.setattr(large.backend.working, "solve", broken)
    prev_l = prev_p = np.zeros((1, grid.size))
    for t in targets:
        prev_l, ok_l = large.fit(t, prev_l)
        prev_p, ok_p = plain.fit(t, prev_p)
        assert ok_l and ok_p
        np.testing.assert_allclose(prev_l, prev_p, rtol=0, atol=1e-9)
    assert large.stats.failures == 0 and large.stats.reused == 0


@pytest.mark.parametrize("solver", ["daqp", "qpoases"])
def test_large_fit_path_calls_the_configured_backend(
        monkeypatch: pytest.MonkeyPatch, solver: str) -> None:
    """When the plateau method gives up, the QP goes to the configured backend (no other
    solver), and the working set it leaves is reused by the next QP."""
    monkeypatch.setattr(monotone_fit, "LARGE_FIT_SIZE", 0)
    grid, samples, targets = _grid_sequence(0, 6)
    fit = MonotonePolicyFit(grid, np.array([[1, 1, 1]]), samples, solver=solver)
    path = fit.backend
    assert isinstance(path, WorkingSetBackend) and path.fallback.name == solver
    monkeypatch.setattr(path.finder, "solve", lambda *args, **kwargs: None)
    calls: list[int] = []
    real = path.fallback.solve

    def counting(g: np.ndarray, warm_start: np.ndarray):
        calls.append(1)
        return real(g, warm_start)

    monkeypatch.setattr(path.fallback, "solve", counting)
    prev = np.zeros((1, grid.size))
    for t in targets:
        prev, ok = fit.fit(t, prev)
        assert ok
    assert 0 < len(calls) == len(targets) - fit.stats.reused
