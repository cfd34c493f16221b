"""The optimised learners against a plain, literal implementation of Algorithms 1 and 2.

The reference below follows the paper line by line: dense state-action features
``φ(x, u)``, the ``Γ``/``z`` update of lines 7-8 after every transition, the
policy evaluated from scratch with the full RBF vector, and no batching. It
draws its randomness in the order documented in ``_OnlineLearner._run``.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqrl
from lqrl.learning.loop import exploration_schedule
from lqrl.learning.monotone_fit import MonotonePolicyFit


def _phi_sa(grid: lqrl.learning.basis.RBFGrid, n_actions: int, x: np.ndarray, a: int) -> np.ndarray:
    out = np.zeros(n_actions * grid.size)
    out[a * grid.size:(a + 1) * grid.size] = grid(x)
    return out


def _reference(problem: lqrl.Problem, config: lqrl.LSPIConfig, algorithm: str,
               duration: float, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    grid = lqrl.learning.basis.RBFGrid(problem.state_low, problem.state_high, config.sizes)
    acts, na = problem.actions, problem.n_actions
    n = na * grid.size
    if algorithm == "monotone":
        samples = rng.uniform(problem.state_low, problem.state_high,
                              size=(config.n_samples, problem.nstates))
        fit = MonotonePolicyFit(grid, lqrl.discounted_lqr(problem).delta_mon, samples,
                                reuse_active_set=False)   # the solver on every QP
        vartheta = np.zeros((1, grid.size))

        def h(x: np.ndarray) -> int:               # saturate, then nearest discrete action
            u = np.clip(grid(x) @ vartheta[0], problem.input_low[0], problem.input_high[0])
            return int(np.argmin(np.abs(acts[:, 0] - u)))
    else:
        theta = np.zeros(n)

        def h(x: np.ndarray) -> int:               # greedy, ties to the first action
            return int(np.argmax([_phi_sa(grid, na, x, a) @ theta for a in range(na)]))

    gamma_mat = config.regularization * np.eye(n)  # line 2
    z = np.zeros(n)
    eps0, decay = exploration_schedule(config, problem.dt)
    trial = round(config.trial_length / problem.dt)
    n_steps = round(duration / problem.dt)
    snap_every = round(config.snapshot_interval / problem.dt)
    snaps = [vartheta.copy() if algorithm == "monotone" else theta.reshape(na, -1).copy()]
    ell = 0
    for start in range(0, n_steps, trial):
        x = rng.uniform(problem.state_low, problem.state_high)   # line 3, per trial
        coins = rng.random(trial)
        random_actions = rng.integers(na, size=trial)
        for i in range(min(trial, n_steps - start)):
            k = start + i
            eps = eps0 * decay**k
            a = int(random_actions[i]) if coins[i] < eps else h(x)        # line 5
            u = acts[a]
            x_next = np.clip(problem.A @ x + problem.B @ u, problem.state_low,
                             problem.state_high)                          # line 6
            r = -(x @ problem.Q @ x) - (u @ problem.R @ u)
            f = _phi_sa(grid, na, x, a)
            gamma_mat += np.outer(f, f) - problem.gamma * np.outer(
                f, _phi_sa(grid, na, x_next, h(x_next)))                  # line 7
            z += f * r                                                    # line 8
            if k == (ell + 1) * config.k_theta:                           # line 9
                th = np.linalg.solve(gamma_mat, z)                        # line 10
                if algorithm == "monotone":                               # Alg. 2 line 11
                    q = fit.phi @ th.reshape(na, -1).T
                    targets = acts[np.argmax(q, axis=1)]
                    vartheta, _ = fit.fit(targets, vartheta)
                else:                                                     # Alg. 1 line 11
                    theta = th
                ell += 1
            x = x_next
            if (k + 1) % snap_every == 0:
                snaps.append(vartheta.copy() if algorithm == "monotone"
                             else theta.reshape(na, -1).copy())
    return snaps


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("algorithm", ["online", "monotone"])
def test_optimised_learner_equals_literal_algorithm(algorithm: str, compiled: bool) -> None:
    problem = lqrl.dc_motor_problem()
    config = lqrl.LSPIConfig(sizes=(5, 5), snapshot_interval=0.5, n_samples=200,
                             compiled=compiled)
    duration = 3.0                       # 600 steps, 5 improvements, two trials
    learner = (lqrl.MonotoneOnlineLSPI if algorithm == "monotone" else lqrl.OnlineLSPI)(
        problem, config)
    result = learner.learn(duration, seed=7)
    ref = _reference(problem, config, algorithm, duration, seed=7)
    assert result.params.shape[0] == len(ref) == 7
    assert result.n_improvements == 5
    changed = [not np.allclose(p, 0.0) for p in ref]
    assert any(changed), "the reference never left the initial policy: test is vacuous"
    for got, want in zip(result.params, ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-7)
