"""LQR-plus-learning policies: sat(L x + phi(x)^T theta) with a monotone correction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.learning.basis import RBFGrid
from lqrl.policies import LQRPlusRBFPolicy


def _zero_policy(problem: lqrl.Problem, design: lqrl.LQRDesign) -> LQRPlusRBFPolicy:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    return LQRPlusRBFPolicy(grid, np.zeros((1, grid.size)), design.L, problem.input_low,
                            problem.input_high, problem.actions)


def test_zero_correction_is_exactly_the_saturated_lqr(problem: lqrl.Problem,
                                                      design: lqrl.LQRDesign,
                                                      lqr_score: float) -> None:
    policy = _zero_policy(problem, design)
    x = np.random.default_rng(0).uniform(problem.state_low, problem.state_high, (500, 2))
    np.testing.assert_array_equal(policy(x), design.policy(x, problem))
    assert lqrl.score(problem, policy) == lqr_score


def test_learning_from_the_lqr_stays_monotone_and_near_it(problem: lqrl.Problem,
                                                          lqr_score: float) -> None:
    config = lqrl.LSPIConfig(policy="lqr+rbf")
    result = lqrl.MonotoneOnlineLSPI(problem, config).learn(30.0, seed=2)
    policy = result.policy()
    assert isinstance(policy, LQRPlusRBFPolicy)
    _, scores = lqrl.learning_curve(problem, result)
    assert scores[0] == pytest.approx(lqr_score, abs=1e-9)   # starts at the saturated LQR
    # the correction is fitted to greedy targets: the learned policy stays within
    # 3 % of the saturated LQR (which is near-optimal on the model)
    assert scores[-1] >= lqr_score - 0.03 * abs(lqr_score)
    # monotone (non-increasing, delta_mon = [-1, -1]) on a dense grid
    g1, g2 = np.meshgrid(np.linspace(-np.pi, np.pi, 61), np.linspace(-16 * np.pi, 16 * np.pi, 61))
    u = policy(np.column_stack([g1.ravel(), g2.ravel()]))[:, 0].reshape(61, 61)
    assert np.all(np.diff(u, axis=1) <= 1e-7) and np.all(np.diff(u, axis=0) <= 1e-7)


def test_lqr_seed_of_an_lqr_plus_policy_is_the_saturated_lqr(problem: lqrl.Problem,
                                                             lqr_score: float) -> None:
    """init="lqr" with the LQR-plus policy starts from ϑ = 0 (the saturated LQR exactly,
    not a fit of the saturation residual); the Q-function still gets the LQR prior."""
    config = lqrl.LSPIConfig(policy="lqr+rbf", init="lqr")
    result = lqrl.MonotoneOnlineLSPI(problem, config).learn(3.0, seed=4)
    np.testing.assert_array_equal(result.params[0], 0.0)
    assert lqrl.score(problem, result.policy(0)) == lqr_score


def test_compiled_and_python_steps_agree(problem: lqrl.Problem) -> None:
    runs = [lqrl.MonotoneOnlineLSPI(problem, lqrl.LSPIConfig(policy="lqr+rbf", compiled=c))
            .learn(5.0, seed=4) for c in (True, False)]
    np.testing.assert_allclose(runs[0].params, runs[1].params, atol=1e-9)


def test_file_round_trip_and_refusals(problem: lqrl.Problem, design: lqrl.LQRDesign,
                                      tmp_path: Path) -> None:
    policy = _zero_policy(problem, design).with_parameters(
        np.random.default_rng(1).normal(size=(1, 81)))
    loaded = lqrl.load_policy(policy.save(tmp_path / "p.npz"))
    assert isinstance(loaded, LQRPlusRBFPolicy)
    x = np.random.default_rng(3).uniform(-3, 3, (50, 2))
    np.testing.assert_array_equal(loaded(x), policy(x))
    with pytest.raises(lqrl.InvalidParameterError, match=r"config\.policy"):
        lqrl.OnlineLSPI(problem, lqrl.LSPIConfig(policy="lqr+rbf"))
    with pytest.raises(lqrl.InvalidParameterError, match="policy"):
        lqrl.LSPIConfig(policy="lqr")


def test_exports_of_an_lqr_plus_policy_on_a_periodic_grid(design: lqrl.LQRDesign,
                                                          tmp_path: Path) -> None:
    import ctypes
    import shutil
    import subprocess

    import casadi

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no C compiler (gcc) on this machine")
    grid = RBFGrid([-np.pi, -50.0], [np.pi, 50.0], (7, 5), periodic=(True, False))
    rng = np.random.default_rng(8)
    policy = LQRPlusRBFPolicy(grid, rng.normal(0, 3, (1, grid.size)), design.L, [-10.0],
                              [10.0], [[-10.0], [0.0], [10.0]])
    x = rng.uniform([-3 * np.pi, -150.0], [3 * np.pi, 150.0], (2000, 2))
    want = policy(x)[:, 0]
    files = policy.export("c", tmp_path / "c")
    lib = tmp_path / "policy.so"
    src = next(f for f in files if f.suffix == ".c")
    subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                    "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"], check=True)
    fn = ctypes.CDLL(str(lib)).lqrl_policy
    out = ctypes.c_double()
    got = []
    for row in x:
        fn((ctypes.c_double * 2)(*row), ctypes.byref(out))
        got.append(out.value)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    saved = next(f for f in policy.export("casadi", tmp_path / "p.casadi")
                 if f.suffix == ".casadi")
    cas = casadi.Function.load(str(saved))
    np.testing.assert_allclose([float(cas(row)) for row in x[:300]], want[:300], rtol=1e-12,
                               atol=1e-12)
