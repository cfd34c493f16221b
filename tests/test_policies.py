"""Monotonicity constraints of eq. (10), the monotonicity of ordered RBF policies
(the paper's conjecture, Sec. III-B), greedy and monotone policies, policy files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import lqrl
from lqrl import GreedyQPolicy, MonotoneRBFPolicy, load_policy, save_policy
from lqrl.evaluation.scoring import discounted_returns, horizon, learning_curve
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.config import LSPIConfig
from lqrl.learning.stepping import PythonSteps
from lqrl.policies import constraint_count, monotonicity_constraints
from lqrl.policies.base import COMPILED_METHODS
from lqrl.policies.lqr_plus import LQRPlusRBFPolicy


def paper_count(sizes: tuple[int, ...], delta: np.ndarray) -> int:
    """Σ_d (N_d − 1) Π_{d' ≠ d} N_d' over the constrained dims of every input row."""
    total = 0
    for row in np.atleast_2d(delta):
        for d, s in enumerate(sizes):
            if row[d] != 0:
                others = [n for k, n in enumerate(sizes) if k != d]
                total += (s - 1) * int(np.prod(others, dtype=int))
    return total


@st.composite
def sizes_and_delta(draw: st.DrawFn, max_dim: int = 4, max_inputs: int = 2,
                    allow_zero: bool = True) -> tuple[tuple[int, ...], np.ndarray]:
    D = draw(st.integers(1, max_dim))
    sizes = tuple(draw(st.lists(st.integers(2, 6), min_size=D, max_size=D)))
    m = draw(st.integers(1, max_inputs))
    values = [-1, 0, 1] if allow_zero else [-1, 1]
    delta = np.array(draw(st.lists(st.lists(st.sampled_from(values), min_size=D, max_size=D),
                                   min_size=m, max_size=m)))
    return sizes, delta


# -- constraint matrix ----------------------------------------------------------------------

@given(sizes_and_delta())
def test_constraint_count_equals_paper_formula(arg: tuple) -> None:
    sizes, delta = arg
    C = monotonicity_constraints(sizes, delta)
    n = int(np.prod(sizes))
    assert C.shape == (paper_count(sizes, delta), delta.shape[0] * n)
    assert constraint_count(sizes, delta) == C.shape[0]


@given(sizes_and_delta())
def test_each_row_is_one_neighbour_pair_with_the_right_sign(arg: tuple) -> None:
    sizes, delta = arg
    C = monotonicity_constraints(sizes, delta).tocsr()
    n = int(np.prod(sizes))
    seen = set()
    for r in range(C.shape[0]):
        cols = C.indices[C.indptr[r]:C.indptr[r + 1]]
        vals = C.data[C.indptr[r]:C.indptr[r + 1]]
        assert cols.size == 2
        order = np.argsort(cols)
        (c_lo, c_hi), (v_lo, v_hi) = cols[order], vals[order]
        j = c_lo // n
        assert c_hi // n == j, "a row couples two inputs"
        i_lo = np.array(np.unravel_index(c_lo % n, sizes))
        i_hi = np.array(np.unravel_index(c_hi % n, sizes))
        diff = i_hi - i_lo
        assert np.count_nonzero(diff) == 1 and diff.sum() == 1, "not grid neighbours"
        d = int(np.flatnonzero(diff)[0])
        sign = delta[j, d]
        assert sign != 0, "a δ = 0 dimension is constrained"
        # Row encodes δ_d ϑ_i − δ_d ϑ_{i+e_d} <= 0, i.e. δ_d ϑ_i <= δ_d ϑ_{i+e_d}.
        assert (v_lo, v_hi) == (float(sign), -float(sign))
        seen.add((j, d, int(c_lo)))
    assert len(seen) == C.shape[0], "a neighbour pair appears twice"


def test_zero_delta_dimensions_drop_out() -> None:
    sizes = (4, 5, 3)
    full = monotonicity_constraints(sizes, [1, -1, 1]).shape[0]
    without_2 = monotonicity_constraints(sizes, [1, 0, 1]).shape[0]
    assert full - without_2 == 4 * (5 - 1) * 3
    assert monotonicity_constraints(sizes, [0, 0, 0]).shape == (0, 60)
    assert constraint_count(sizes, [0, 0, 0]) == 0


def test_paper_3x3_example_eq_11() -> None:
    # Eq. (11): increasing along the second index, decreasing along the first.
    C = monotonicity_constraints((3, 3), [-1, 1])
    assert C.shape == (12, 9)
    theta = np.array([[1.0, 2.0, 3.0], [0.0, 1.5, 2.5], [-1.0, 0.0, 0.5]])
    assert np.all(C @ theta.ravel() <= 0)
    broken = theta.copy()
    broken[1, 1] = 2.1  # now theta[1,1] > theta[0,1]: violates the column ordering
    assert np.sum(C @ broken.ravel() > 0) == 1


def test_paper_dc_motor_constraints() -> None:
    C = monotonicity_constraints((9, 9), [[-1, -1]])
    assert C.shape == (2 * 8 * 9, 81)


# -- the conjecture: ordered parameters give monotone policies --------------------------------

def ordered_params(raw: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Parameters satisfying eq. (10) for one input: nested cumulative sums of the
    non-negative ``raw`` along the constrained dimensions, flipped where δ = −1."""
    theta = np.array(raw, dtype=float)
    for d, s in enumerate(delta):
        if s != 0:
            theta = np.cumsum(theta, axis=d)
            if s < 0:
                theta = np.flip(theta, axis=d)
    return theta


def dense_states(grid: RBFGrid, per_step: int) -> tuple[np.ndarray, tuple[int, ...]]:
    """A dense grid of states: ``per_step`` points between neighbouring centres."""
    axes = [np.linspace(lo, hi, per_step * (n - 1) + 1)
            for lo, hi, n in zip(grid.low, grid.high, grid.sizes)]
    shape = tuple(a.size for a in axes)
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1), shape


def monotonicity_violation(policy: MonotoneRBFPolicy, delta: np.ndarray, per_step: int) -> float:
    """Largest ``−δ_d (h(x + Δ e_d) − h(x))`` over a dense grid (<= 0 if monotone)."""
    x, shape = dense_states(policy.grid, per_step)
    h = policy.raw(x)
    worst = -np.inf
    for j in range(h.shape[1]):
        hj = h[:, j].reshape(shape)
        for d, s in enumerate(delta[j]):
            if s != 0:
                worst = max(worst, float(np.max(-s * np.diff(hj, axis=d))))
    return worst


def _check_monotone(sizes: tuple[int, ...], delta: np.ndarray, raws: list[np.ndarray],
                    offset: float, per_step: int) -> None:
    grid = RBFGrid(np.zeros(len(sizes)) - 1.0, np.arange(1, len(sizes) + 1, dtype=float), sizes)
    params = np.stack([ordered_params(r, row).ravel() + offset for r, row in zip(raws, delta)])
    assert np.all(monotonicity_constraints(sizes, delta) @ params.ravel() <= 1e-12)
    no_saturation = 1e12 * np.ones(len(delta))
    pol = MonotoneRBFPolicy(grid, params, -no_saturation, no_saturation)
    scale = max(1.0, float(np.max(np.abs(params))))
    assert monotonicity_violation(pol, delta, per_step) <= 1e-10 * scale


increments = st.floats(0.0, 100.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=200)
@given(hnp.arrays(float, (9, 9), elements=increments),
       st.sampled_from([-1, 1]), st.sampled_from([-1, 0, 1]), st.floats(-50, 50))
def test_ordered_9x9_rbf_policy_is_monotone(raw: np.ndarray, d1: int, d2: int,
                                            offset: float) -> None:
    _check_monotone((9, 9), np.array([[d1, d2]]), [raw], offset, per_step=6)


@st.composite
def monotone_case(draw: st.DrawFn) -> tuple:
    sizes, delta = draw(sizes_and_delta(max_dim=3, max_inputs=2))
    raws = [draw(hnp.arrays(float, sizes, elements=increments)) for _ in range(len(delta))]
    return sizes, delta, raws, draw(st.floats(-50, 50))


@settings(max_examples=200)
@given(monotone_case())
def test_ordered_rbf_policy_is_monotone_any_size(case: tuple) -> None:
    sizes, delta, raws, offset = case
    _check_monotone(sizes, delta, raws, offset, per_step=5 if len(sizes) < 3 else 3)


def test_violation_check_can_fail() -> None:
    """The dense-grid check detects a policy ordered in the wrong direction."""
    raw = np.ones((9, 9))
    grid = RBFGrid([-1.0, -1.0], [1.0, 1.0], (9, 9))
    wrong = ordered_params(raw, np.array([1, 1])).reshape(1, -1)
    pol = MonotoneRBFPolicy(grid, wrong, [-1e12], [1e12])
    assert monotonicity_violation(pol, np.array([[-1, -1]]), per_step=4) > 0.1


# -- policies ----------------------------------------------------------------------------------

def test_greedy_policy_ties_go_to_first_action(problem: lqrl.Problem) -> None:
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (9, 9)),
                             problem.actions)
    pol = GreedyQPolicy(basis, np.zeros(basis.size))
    x = np.random.default_rng(0).uniform(problem.state_low, problem.state_high, (50, 2))
    np.testing.assert_array_equal(pol(x), np.full((50, 1), -10.0))
    theta = np.zeros((3, 81))
    theta[2] = 1.0  # action +10 best everywhere
    np.testing.assert_array_equal(GreedyQPolicy(basis, theta)(x[0]), [10.0])


def test_monotone_policy_saturates_and_quantizes(problem: lqrl.Problem) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (3, 3))
    params = np.linspace(-30, 30, 9).reshape(1, 9)
    pol = MonotoneRBFPolicy(grid, params, problem.input_low, problem.input_high, problem.actions)
    x = grid.centers()
    raw = pol.raw(x)
    u = pol(x)
    np.testing.assert_allclose(u, np.clip(raw, -10, 10))
    assert u.min() == -10 and u.max() == 10
    np.testing.assert_array_equal(pol.action_index(x),
                                  np.argmin(np.abs(u - np.array([-10, 0, 10])), axis=1))
    assert pol(x[0]).shape == (1,)


@pytest.mark.parametrize("kind", ["monotone-rbf", "greedy-q"])
def test_save_load_round_trip(tmp_path: Path, problem: lqrl.Problem, kind: str) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (5, 4))
    rng = np.random.default_rng(7)
    if kind == "monotone-rbf":
        pol = MonotoneRBFPolicy(grid, rng.normal(0, 8, (1, 20)), problem.input_low,
                                problem.input_high, problem.actions)
        want_params = (1, 20)
    else:
        pol = GreedyQPolicy(StateActionBasis(grid, problem.actions), rng.normal(size=(3, 20)))
        want_params = (3, 20)
    path = tmp_path / "policy.npz"
    save_policy(pol, path, problem.input_low, problem.input_high)
    with np.load(path) as f:
        assert set(f.files) == {"kind", "low", "high", "sizes", "widths", "params", "actions",
                                "input_low", "input_high", "format_version"}
        assert str(f["kind"]) == kind
        assert f["params"].shape == want_params
        assert f["actions"].shape == (3, 1)
        np.testing.assert_array_equal(f["sizes"], [5, 4])
    loaded = load_policy(path)
    assert type(loaded) is type(pol)
    x = rng.uniform(problem.state_low, problem.state_high, (100, 2))
    np.testing.assert_array_equal(loaded(x), pol(x))


def test_load_policy_refuses_bad_files(tmp_path: Path) -> None:
    with pytest.raises(lqrl.ResultsError, match="path"):
        load_policy(tmp_path / "missing.npz")
    np.savez(tmp_path / "partial.npz", kind=np.array("greedy-q"))
    with pytest.raises(lqrl.ResultsError, match="missing keys"):
        load_policy(tmp_path / "partial.npz")
    (tmp_path / "junk.npz").write_text("not an archive")
    with pytest.raises(lqrl.ResultsError):
        load_policy(tmp_path / "junk.npz")


# -- compiled forms of subclasses -----------------------------------------------------------

def _monotone(problem: lqrl.Problem, cls: type = MonotoneRBFPolicy) -> MonotoneRBFPolicy:
    grid = RBFGrid(problem.state_low, problem.state_high, (5, 5))
    params = np.linspace(-5.0, 5.0, grid.size)[None, :]
    return cls(grid, params, problem.input_low, problem.input_high, problem.actions)


def test_the_kinds_have_compiled_forms(problem: lqrl.Problem) -> None:
    mono = _monotone(problem)
    greedy = GreedyQPolicy(StateActionBasis(mono.grid, problem.actions),
                           np.zeros((problem.n_actions, mono.grid.size)), problem.input_low,
                           problem.input_high)
    lqr_plus = LQRPlusRBFPolicy(mono.grid, mono.params, lqrl.discounted_lqr(problem).L,
                                problem.input_low, problem.input_high, problem.actions)
    for policy in (mono, greedy, lqr_plus):
        assert policy.compiled() is not None, type(policy).__name__


@pytest.mark.parametrize("name", COMPILED_METHODS)
@pytest.mark.parametrize("parent", [MonotoneRBFPolicy, LQRPlusRBFPolicy])
def test_a_subclass_overriding_what_the_compiled_form_computes_has_none(
        problem: lqrl.Problem, name: str, parent: type) -> None:
    mono = _monotone(problem)
    args: tuple = (mono.grid, mono.params)
    if parent is LQRPlusRBFPolicy:
        args += (lqrl.discounted_lqr(problem).L,)
    args += (problem.input_low, problem.input_high, problem.actions)

    def same(self: Any, *a: Any, **k: Any) -> Any:   # the parent's method, overridden
        return getattr(parent, name)(self, *a, **k)

    child = type("Child", (parent,), {name: same})
    assert child(*args).compiled() is None
    # its own _compile says it computes the new method: it keeps that compiled form
    own = type("Own", (parent,), {name: same, "_compile": parent._compile})
    assert own(*args).compiled() is not None
    # ... and passes it on to a subclass that changes nothing it computes, not to others
    assert type("Grandchild", (own,), {"describe": parent.describe})(*args).compiled()
    assert type("Changed", (own,), {name: same})(*args).compiled() is None
    # the subclass's own instances say so; the parent's are unaffected
    assert parent(*args).compiled() is not None


def test_a_subclass_without_a_kind_of_its_own_does_not_take_its_parents(
        problem: lqrl.Problem, tmp_path: Path) -> None:
    sub = type("Sub", (MonotoneRBFPolicy,), {"stacked_inputs": MonotoneRBFPolicy.stacked_inputs})
    path = _monotone(problem, sub).save(tmp_path / "policy.npz")
    assert type(load_policy(path)) is MonotoneRBFPolicy


class _SameInputs(MonotoneRBFPolicy):
    """The parent's inputs through an override of ``stacked_inputs``: no compiled form."""

    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        return super().stacked_inputs(params, x)

    def with_parameters(self, params: np.ndarray) -> _SameInputs:
        return _SameInputs(self.grid, params, self.input_low, self.input_high, self.actions)


class _SubclassLearner(lqrl.MonotoneOnlineLSPI):
    def make_policy(self, params: np.ndarray) -> MonotoneRBFPolicy:
        return _SameInputs(self.grid, params, self.problem.input_low, self.problem.input_high,
                           self.problem.actions)


def test_a_subclass_run_takes_the_python_steps(problem: lqrl.Problem) -> None:
    learner = _SubclassLearner(problem)
    result = learner.learn(6.0, seed=0)
    assert isinstance(result.prototype, _SameInputs) and result.prototype.compiled() is None
    plant = problem.plant()
    try:
        assert isinstance(learner.stepper(plant), PythonSteps)
    finally:
        plant.close()
    # the parent's run made in Python steps, step for step
    python = lqrl.MonotoneOnlineLSPI(problem, LSPIConfig(compiled=False)).learn(6.0, seed=0)
    np.testing.assert_array_equal(result.params, python.params)
    # and scored by the numpy path
    states = problem.eval_states
    x_init = np.broadcast_to(states, (len(result.params), *states.shape))

    def act(x: np.ndarray) -> np.ndarray:
        return problem.saturate_input(result.prototype.stacked_inputs(result.params, x))

    want = discounted_returns(problem, x_init, act, horizon(problem)).mean(axis=1)
    np.testing.assert_array_equal(learning_curve(problem, result)[1], want)
