"""Gymnasium environments of the registry problems (``lqrl.envs``)."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest

import lqrl
from lqrl.learning.basis import RBFGrid

gymnasium = pytest.importorskip("gymnasium")
envs = importlib.import_module("lqrl.envs")


# the action box is the physical input box on purpose, not [-1, 1]
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_check_env(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(env_id)
    try:
        check_env(env.unwrapped, skip_render_check=True)   # raises on a broken contract
        problem = env.unwrapped.problem
        np.testing.assert_array_equal(env.observation_space.low, problem.state_low)
        np.testing.assert_array_equal(env.observation_space.high, problem.state_high)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_registered_ids() -> None:
    assert {"lqrl/DCMotor-v0", "lqrl/TwoInertia-v0"} <= set(envs.ENV_IDS)
    assert set(envs.ENV_IDS) <= set(gymnasium.registry)


def episode(env, seed: int, actions_seed: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(actions_seed)
    xs, rs = [obs], []
    done = False
    while not done:
        obs, r, terminated, truncated, _ = env.step(env.action_space.sample())
        xs.append(obs)
        rs.append(r)
        done = terminated or truncated
    return np.array(xs), np.array(rs)


@pytest.mark.parametrize("discrete", [False, True])
def test_seeding_gives_identical_episodes(discrete: bool) -> None:
    a = envs.ProblemEnv("dc_motor", discrete=discrete)
    b = envs.ProblemEnv("dc_motor", discrete=discrete)
    xa, ra = episode(a, 3, 5)
    xb, rb = episode(b, 3, 5)
    np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(ra, rb)
    xc, _ = episode(b, 4, 5)
    assert not np.array_equal(xa[0], xc[0])


def test_reset_draws_uniformly_from_the_seed() -> None:
    """Gymnasium seeds ``np_random`` with ``default_rng(seed)``'s generator."""
    env = envs.ProblemEnv("two_inertia")
    p = env.problem
    for seed in (0, 1, 17):
        x0, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(
            x0, np.random.default_rng(seed).uniform(p.state_low, p.state_high))


def test_reward_sum_equals_rollout() -> None:
    """One trial of the env under a policy is lqrl's own simulation of that policy."""
    env = envs.ProblemEnv("dc_motor", trial_length=1.5)
    p = env.problem
    grid = RBFGrid(p.state_low, p.state_high, (9, 9))
    rng = np.random.default_rng(2)
    policy = lqrl.MonotoneRBFPolicy(grid, rng.normal(0, 10, (1, grid.size)), p.input_low,
                                    p.input_high)
    for x0 in ([1.0, 3.0], [-3.0, 40.0]):
        obs, _ = env.reset(options={"x0": x0})
        total, steps, truncated = 0.0, 0, False
        while not truncated:
            obs, r, terminated, truncated, _ = env.step(policy(obs))
            assert not terminated
            total += r
            steps += 1
        ref = lqrl.rollout(p, policy, np.array(x0), 1.5)
        assert steps == len(ref["r"]) == round(1.5 / p.dt)
        assert total == pytest.approx(float(np.sum(ref["r"])), rel=1e-12)
        np.testing.assert_allclose(obs, ref["x"][-1], rtol=1e-12, atol=1e-12)


def test_actions_are_saturated_or_indexed() -> None:
    env = envs.ProblemEnv("dc_motor")
    env.reset(options={"x0": [0.0, 0.0]})
    _, r, *_, info = env.step(np.array([100.0]))
    np.testing.assert_array_equal(info["u"], [10.0])
    assert r == pytest.approx(-0.01 * 10.0**2)
    denv = envs.ProblemEnv("dc_motor", discrete=True)
    assert denv.action_space.n == 3
    denv.reset(options={"x0": [1.0, 0.0]})
    *_, info = denv.step(0)
    np.testing.assert_array_equal(info["u"], denv.problem.actions[0])


def test_bad_input() -> None:
    env = envs.ProblemEnv("dc_motor")
    with pytest.raises(lqrl.InvalidParameterError, match=r"step: expected a call to reset"):
        env.step(np.zeros(1))
    with pytest.raises(lqrl.InvalidParameterError, match=r"options\['x0'\]: expected states "
                       r"inside the state box"):
        env.reset(options={"x0": [5.0, 0.0]})
    with pytest.raises(lqrl.InvalidParameterError, match=r"trial_length: expected"):
        envs.ProblemEnv("dc_motor", trial_length=0.0)
    denv = envs.ProblemEnv("dc_motor", discrete=True)
    denv.reset(seed=0)
    with pytest.raises(lqrl.InvalidParameterError, match=r"action: expected an action index "
                       r"in \[0, 3\)"):
        denv.step(3)


def test_missing_gymnasium_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    monkeypatch.delitem(sys.modules, "lqrl.envs")
    with pytest.raises(lqrl.DependencyError, match=r'pip install "lqrl\[gym\]"'):
        importlib.import_module("lqrl.envs")
