"""The pendulum swing-up problem: its physics, its linearisation, its reference scores."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import lqrl
from lqrl.plants.checks import plant_violations
from lqrl.plants.nonlinear import NonlinearPlant
from lqrl.problems.pendulum import (
    PendulumParameters,
    energy_swingup_policy,
    pendulum_swingup_problem,
    pendulum_system,
)
from lqrl.problems.registry import get_entry, get_problem
from lqrl.training import ExperimentResult, TrainConfig, run_experiment

DOC = Path(__file__).resolve().parents[1] / "docs" / "nonlinear.md"

# the physical parameters, written out again
J, M, G, ELL, B_F, K_M, R_A = 1.91e-4, 0.055, 9.81, 0.042, 3e-6, 53.6e-3, 9.50
TS = 0.005

Policy = Callable[[np.ndarray], np.ndarray]


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    return pendulum_swingup_problem()


@pytest.fixture(scope="module")
def gain(problem: lqrl.Problem) -> np.ndarray:
    return lqrl.discounted_lqr(problem).L


def test_linearisation_is_the_textbook_one_discretised_by_zoh(problem: lqrl.Problem) -> None:
    a_c = np.array([[0.0, 1.0], [M * G * ELL / J, -(B_F + K_M**2 / R_A) / J]])
    b_c = np.array([0.0, K_M / (R_A * J)])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = a_c, b_c
    phi = expm(aug * TS)
    np.testing.assert_allclose(problem.A, phi[:2, :2], rtol=1e-12)
    np.testing.assert_allclose(problem.B, phi[:2, 2:], rtol=1e-12)
    assert problem.dt == TS


def test_problem_definition(problem: lqrl.Problem) -> None:
    assert problem.name == "pendulum_swingup" and problem.gamma == 0.98
    assert problem.periodic == (True, False) and not problem.plant_is_model
    np.testing.assert_allclose(problem.state_low, [-math.pi, -15 * math.pi])
    np.testing.assert_allclose(problem.state_high, [math.pi, 15 * math.pi])
    np.testing.assert_array_equal(problem.actions, [[-3.0], [0.0], [3.0]])
    rng = np.random.default_rng(0)
    x = rng.uniform(problem.state_low, problem.state_high, (50, 2))
    u = rng.uniform(-3, 3, (50, 1))
    np.testing.assert_allclose(problem.reward(x, u),
                               -5 * x[:, 0] ** 2 - 0.1 * x[:, 1] ** 2 - u[:, 0] ** 2)
    grid = {(a, w) for a in (-math.pi, -math.pi / 2, 0.0, math.pi / 2)
            for w in math.pi * np.array([-10, -3, -1, 0, 1, 3, 10])}
    assert {tuple(s) for s in problem.eval_states.tolist()} == grid
    assert len(problem.eval_states) == 28


def test_registry_entry() -> None:
    entry = get_entry("pendulum_swingup")
    p = get_problem("pendulum_swingup")
    assert entry.sizes == (11, 11) and p.name == entry.name
    assert p.n_actions * math.prod(entry.sizes) <= 1000


def test_plant_is_the_nonlinear_pendulum_with_one_rk4_step(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    assert isinstance(plant, NonlinearPlant) and plant.method == "rk4" and plant.substeps == 1
    assert plant_violations(plant, close=True) == []

    def f(x: np.ndarray, u: float) -> np.ndarray:
        return np.array([x[1], (M * G * ELL * math.sin(x[0]) - B_F * x[1]
                                - K_M**2 / R_A * x[1] + K_M / R_A * u) / J])

    with problem.plant() as plant:
        x = plant.reset(np.array([2.0, -5.0]))
        for u in (3.0, -3.0, 0.0, 1.5):
            k1 = f(x, u)
            k2 = f(x + TS / 2 * k1, u)
            k3 = f(x + TS / 2 * k2, u)
            k4 = f(x + TS * k3, u)
            expected = x + TS / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x = plant.step(np.array([u]))
            np.testing.assert_allclose(x, expected, rtol=1e-12)


def test_the_motor_cannot_lift_the_mass_in_one_go() -> None:
    p = PendulumParameters()
    # at 3 V the stall torque K u / R is below the largest gravity torque m g l
    assert p.stall_torque == pytest.approx(K_M * 3 / R_A)
    assert p.stall_torque < p.gravity_torque == pytest.approx(M * G * ELL)


def _closed_loop(problem: lqrl.Problem, policy: Policy, x0: Sequence[float],
                 steps: int) -> np.ndarray:
    with problem.plant() as plant:
        x = plant.reset(np.asarray(x0, dtype=float))
        xs = [x]
        for _ in range(steps):
            x = plant.step(policy(x))
            xs.append(x)
    return np.array(xs)


def test_saturated_lqr_balances_near_upright(problem: lqrl.Problem, gain: np.ndarray) -> None:
    xs = _closed_loop(problem, lambda x: np.clip(gain @ x, -3, 3), [0.3, 0.0], 400)
    assert np.all(np.abs(xs[-50:]) < 1e-2)        # settled upright after 2 s


def test_saturated_lqr_does_not_swing_up(problem: lqrl.Problem, gain: np.ndarray) -> None:
    steps = round(5.0 / problem.dt)
    xs = _closed_loop(problem, lambda x: np.clip(gain @ x, -3, 3), [-math.pi, 0.0], steps)
    assert np.all(-math.pi <= xs[:, 0]) and np.all(xs[:, 0] < math.pi)
    assert np.min(np.abs(xs[:, 0])) > math.pi / 4   # never within π/4 of upright in 5 s


def _horizon(problem: lqrl.Problem) -> int:
    # the smallest K with γ^K max|ρ| / (1 - γ) <= 0.1
    g, rmax = problem.gamma, problem.reward_bound()
    return math.ceil(math.log(0.1 * (1 - g) / rmax) / math.log(g))


def _discounted_return(problem: lqrl.Problem, policy: Policy, x0: Sequence[float],
                       horizon: int) -> float:
    with problem.plant() as plant:
        x, total, disc = plant.reset(np.asarray(x0, dtype=float)), 0.0, 1.0
        for _ in range(horizon):
            u = policy(x)
            total += disc * float(problem.reward(x, u))
            disc *= problem.gamma
            x = plant.step(u)
    return total


def _documented_scores() -> dict[str, tuple[float, float]]:
    rows = re.findall(r"^\| (u ≡ 0|saturated LQR[^|]*?) \| (-?[\d.]+) \| (-?[\d.]+) \|$",
                      DOC.read_text(encoding="utf-8"), flags=re.MULTILINE)
    return {name.split()[0]: (float(a), float(b)) for name, a, b in rows}


def test_reference_scores(problem: lqrl.Problem, gain: np.ndarray) -> None:
    horizon = _horizon(problem)
    assert problem.gamma ** horizon * problem.reward_bound() / (1 - problem.gamma) <= 0.1
    policies = {"u": lambda x: np.zeros(1), "saturated": lambda x: np.clip(gain @ x, -3, 3)}
    down = [-math.pi, 0.0]
    scores = {}
    for key, policy in policies.items():
        grid = np.mean([_discounted_return(problem, policy, x0, horizon)
                        for x0 in problem.eval_states])
        scores[key] = (float(grid), _discounted_return(problem, policy, down, horizon))
    # hanging at rest is an equilibrium: u = 0 keeps -5 π² every step
    g = problem.gamma
    assert scores["u"][1] == pytest.approx(-5 * math.pi**2 * (1 - g**horizon) / (1 - g),
                                           rel=1e-9)
    # upright at rest: the LQR keeps it there at zero cost
    assert _discounted_return(problem, policies["saturated"], [0.0, 0.0], horizon) == 0.0
    # every return is bounded by the reward bound
    for grid, from_down in scores.values():
        assert -problem.reward_bound() / (1 - g) <= min(grid, from_down) < 0
    assert scores["saturated"][0] > scores["u"][0]
    documented = _documented_scores()
    assert set(documented) == {"u", "saturated"}
    for key, (grid, from_down) in scores.items():
        assert documented[key][0] == pytest.approx(grid, abs=0.01), key
        assert documented[key][1] == pytest.approx(from_down, abs=0.01), key


def test_own_system_builds_like_the_registry() -> None:
    heavier = PendulumParameters(m=0.08)
    p = lqrl.Problem.from_nonlinear(
        pendulum_system(heavier), [0, 0], [0], TS, Q=np.diag([5.0, 0.1]), R=[[1.0]],
        gamma=0.98, state_low=[-math.pi, -15 * math.pi], state_high=[math.pi, 15 * math.pi],
        input_low=[-3], input_high=[3], actions=[-3, 0, 3], periodic=[True, False])
    assert p.A[1, 0] > pendulum_swingup_problem().A[1, 0]   # more gravity, faster fall


# -- the energy swing-up reference policy ------------------------------------------

def _energy(x: np.ndarray) -> float:
    # kinetic plus potential energy, 0 upright at rest, written out from the physics
    return 0.5 * J * x[1] ** 2 + M * G * ELL * (math.cos(x[0]) - 1.0)


def test_energy_swingup_reaches_and_stays_upright(problem: lqrl.Problem) -> None:
    policy = energy_swingup_policy(problem)
    steps = round(6.0 / problem.dt)
    xs = _closed_loop(problem, lambda x: policy(x)[0], [-math.pi, 0.0], steps)
    near = np.abs(xs[:, 0]) < 0.3
    first = int(np.argmax(near))
    assert near[first] and first * problem.dt <= 5.0        # reached within 5 s
    assert np.all(near[first:])                             # and stays for the rest of 6 s
    assert abs(_energy(xs[-1])) < 1e-6 * M * G * ELL        # at rest upright


def test_energy_swingup_pumps_with_the_motion(problem: lqrl.Problem) -> None:
    policy = energy_swingup_policy(problem, gain=1e6)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(-math.pi, -0.6, 200), rng.uniform(-20, 20, 200)])
    x = x[np.abs(x[:, 1]) > 1e-3]
    u = policy(x)[:, 0]
    e = np.array([_energy(s) for s in x])
    # below the upright's energy: full voltage with the motion; above it: against it
    np.testing.assert_array_equal(u, np.where(e < 0, 3.0, -3.0) * np.sign(x[:, 1]))
    near = np.array([[0.1, 0.5], [-0.2, -1.0]])
    np.testing.assert_allclose(policy(near), np.clip(near @ lqrl.discounted_lqr(problem).L.T,
                                                     -3, 3))


@pytest.mark.parametrize(("kwargs", "name"), [({"gain": 0.0}, "gain"),
                                             ({"catch_angle": -1.0}, "catch_angle"),
                                             ({"catch_angle": 4.0}, "catch_angle")])
def test_energy_swingup_rejects_bad_settings(kwargs: dict, name: str) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=name):
        energy_swingup_policy(**kwargs)


# -- a short learning run on the nonlinear plant ---------------------------------

@pytest.fixture(scope="module")
def short_run(problem: lqrl.Problem) -> ExperimentResult:
    # monotone only in the region about the upright that for_problem derives (the
    # angle is periodic: monotonicity round the whole circle is refused)
    derived = lqrl.LSPIConfig.for_problem(problem, sizes=(11, 11))
    lspi = lqrl.LSPIConfig(sizes=(11, 11), trial_length=3.0, epsilon_final_time=100.0,
                           policy="lqr+rbf", snapshot_interval=3.0, region=derived.region,
                           region_margin=derived.region_margin)
    config = TrainConfig(algorithm="monotone", duration=6.0, lspi=lspi,
                         problem="pendulum_swingup", score_on="plant")
    with problem.plant() as plant:
        return run_experiment(config, problem, plant, seed=0)


def test_lqr_plus_learning_starts_at_the_saturated_lqr(problem: lqrl.Problem, gain: np.ndarray,
                                                      short_run: ExperimentResult) -> None:
    # the first snapshot (correction 0) is the saturated LQR: its score, simulated here
    # state by state, equals the learning curve's first point
    horizon = _horizon(problem)
    expected = np.mean([_discounted_return(problem, lambda x: np.clip(gain @ x, -3, 3), x0,
                                           horizon) for x0 in problem.eval_states])
    assert short_run.times[0] == 0.0
    assert short_run.scores_plant[0] == pytest.approx(expected, rel=1e-9)


def test_short_lqr_plus_learning_run_stays_bounded(problem: lqrl.Problem,
                                                  short_run: ExperimentResult) -> None:
    g, horizon = problem.gamma, _horizon(problem)
    zero = np.mean([_discounted_return(problem, lambda x: np.zeros(1), x0, horizon)
                    for x0 in problem.eval_states])
    scores = short_run.scores_plant
    assert len(scores) == 3 and np.all(np.isfinite(scores))
    # no return can be worse than the reward bound every step, nor better than 0
    assert np.all(scores >= -problem.reward_bound() / (1 - g)) and np.all(scores < 0)
    # starting from the LQR, a few improvements must not end worse than doing nothing
    assert scores[-1] > zero
    # the learned policy still catches the pendulum near the upright: from 0.3 rad it
    # stays within 0.3 rad and comes to rest (a learned offset may shift the rest angle)
    policy = short_run.learning.policy()
    xs = _closed_loop(problem, lambda x: policy(x[None, :])[0], [0.3, 0.0], 400)
    assert np.all(np.abs(xs[:, 0]) <= 0.3 + 1e-12) and abs(xs[-1, 1]) < 1e-2
