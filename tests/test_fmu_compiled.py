"""The FMU's C functions called from compiled code: the same steps as ``FMUPlant.step``.

The compiled loop (:class:`lqrl.learning.stepping.CompiledFMUSteps`) and the
batch step make the calls the Python step makes, in its order, so their states
are the Python step's bit for bit (same library, same inputs); errors carry the
same messages. Co-simulation FMUs of both FMI versions are checked, with a
hidden state and parameters (the DC motor with ``use_inductance``) and without.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.errors import PlantError
from lqrl.learning.basis import RBFGrid
from lqrl.learning.config import LSPIConfig
from lqrl.learning.stepping import CompiledFMUSteps, PythonSteps, make_stepper
from lqrl.plants.capabilities import SupportsBatchSteps
from lqrl.plants.fmu import BatchFMUPlant, FMUPlant
from lqrl.plants.fmu_build import build_fmu
from lqrl.policies.monotone import MonotoneRBFPolicy

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None,
                                reason="building the FMU needs CMake")

FMUS = Path(__file__).parent / "fmus"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("fmus")
    return {"fmi2": build_fmu(folder / "dc_motor.fmu"),
            "fmi3": build_fmu(folder / "dc_motor3.fmu", source=FMUS / "dc_motor_fmi3")}


#: (FMU, options) of the co-simulation plants checked.
KINDS = {
    "fmi2": ("fmi2", {}),
    "fmi2-inductance": ("fmi2", {"parameters": {"use_inductance": True, "J": 3.5e-5}}),
    "fmi2-no-hidden": ("fmi2", {"hidden_states": ()}),
    "fmi3": ("fmi3", {"hidden_states": ()}),
    "me-dopri5": ("fmi2", {"interface": "me", "integrator": "dopri5"}),
    "me-dopri5-inductance": ("fmi2", {"interface": "me", "integrator": "dopri5",
                                      "parameters": {"use_inductance": True}}),
    "me-cvode": ("fmi2", {"interface": "me"}),
    "me-cvode-inductance": ("fmi2", {"interface": "me",
                                     "parameters": {"use_inductance": True}}),
}


def _plant(fmus: dict[str, Path], kind: str, problem: lqrl.Problem, **extra) -> FMUPlant:
    name, options = KINDS[kind]
    return FMUPlant.for_problem(fmus[name], problem, **{**options, **extra})


def _steppers(plant: FMUPlant, problem: lqrl.Problem) -> tuple[PythonSteps, CompiledFMUSteps,
                                                               MonotoneRBFPolicy]:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    params = np.random.default_rng(2).uniform(-15, 15, (1, grid.size))
    policy = MonotoneRBFPolicy(grid, params, problem.input_low, problem.input_high,
                               problem.actions)
    args = (plant, policy, grid, problem.actions, problem.input_low, problem.input_high)
    compiled = make_stepper(*args)
    assert isinstance(compiled, CompiledFMUSteps)
    return make_stepper(*args, compiled=False), compiled, policy


@pytest.mark.parametrize("kind", list(KINDS))
def test_compiled_segments_are_the_python_steps_bit_for_bit(fmus, problem, kind) -> None:
    rng = np.random.default_rng(4)
    count = 400                                   # long enough to saturate often
    explore = rng.random(count) < 0.7
    random_actions = rng.integers(0, problem.n_actions, count)
    x0 = np.array([0.5, -3.0])
    segments = []
    for which in (0, 1):
        with _plant(fmus, kind, problem) as plant:
            steppers = _steppers(plant, problem)
            plant.reset(x0)
            last, seg = steppers[which](steppers[2], x0, explore, random_actions)
            segments.append((last, seg))
            after = plant.step(problem.actions[0])     # the FMU went on from the same state
            segments[-1] += (after,)
    (l0, s0, a0), (l1, s1, a1) = segments
    clipped = np.any((s0.x_next == problem.state_low) | (s0.x_next == problem.state_high))
    assert clipped, "the check must include saturated steps"
    np.testing.assert_array_equal(s1.x, s0.x)
    np.testing.assert_array_equal(s1.a, s0.a)
    np.testing.assert_array_equal(s1.x_next, s0.x_next)
    np.testing.assert_array_equal(l1, l0)
    np.testing.assert_array_equal(a1, a0)


@pytest.mark.parametrize("kind", ["fmi2-inductance", "fmi3", "me-dopri5", "me-cvode"])
def test_compiled_learning_run_equals_the_python_loop(fmus, problem, kind) -> None:
    results = []
    for compiled in (True, False):
        with _plant(fmus, kind, problem) as plant:
            learner = lqrl.MonotoneOnlineLSPI(problem, plant=plant,
                                              config=LSPIConfig(compiled=compiled))
            results.append(learner.learn(10.0, seed=3))
    np.testing.assert_allclose(results[0].params, results[1].params, rtol=1e-9, atol=1e-12)
    assert results[0].n_steps == results[1].n_steps


@pytest.mark.parametrize("kind, fault, words", [
    ("fmi2", 1, "fmi2DoStep returned status 3 .* injected fault"),
    ("fmi2", 2, "non-finite output"),
    ("me-dopri5", 1, "fmi2GetDerivatives returned status 3"),
    ("me-dopri5", 2, "Dormand-Prince failed|non-finite"),
    ("me-cvode", 1, "fmi2GetDerivatives returned status 3 .* injected fault"),
    ("me-cvode", 2, "CVode failed .*CVode error|non-finite")])
def test_compiled_failures_carry_the_python_message(fmus, problem, kind, fault,
                                                    words) -> None:
    messages, counts = [], []
    explore = np.ones(40, dtype=bool)
    random_actions = np.full(40, 2)
    for which in (0, 1):
        with _plant(fmus, kind, problem,
                    parameters={"fault": fault, "fault_time": 0.0125}) as plant:
            steppers = _steppers(plant, problem)
            plant.reset(np.zeros(2))
            with pytest.raises(PlantError, match=words) as info:
                steppers[which](steppers[2], np.zeros(2), explore, random_actions)
            messages.append(str(info.value))
            counts.append(info.value.steps_in_segment)
    assert messages[0] == messages[1]
    # co-simulation fails in the first step that starts at t >= 0.0125 (index 3); model
    # exchange in the step whose integration reaches it (index 2)
    assert counts[0] == counts[1] == (2 if kind.startswith("me") else 3)


def test_compiled_steps_only_where_step_does_no_more(fmus, problem) -> None:
    acts = problem.actions
    with FMUPlant.for_problem(fmus["fmi2"], problem, interface="me") as plant:
        assert plant.compiled_fmu(acts) is not None           # CVode, compiled callbacks
    with _plant(fmus, "fmi2", problem, observe=lambda y: y) as plant:
        assert plant.compiled_fmu(acts) is None               # a Python callable
    with _plant(fmus, "fmi2", problem) as plant:
        assert plant.compiled_fmu(acts * 2) is None           # inputs outside the box
        assert plant.compiled_fmu(acts) is not None
        plant.close()
        assert plant.compiled_fmu(acts) is None


@pytest.mark.parametrize("kind", ["fmi2-no-hidden", "fmi3"])
def test_batch_step_is_a_reset_and_a_step_and_leaves_the_plant_alone(fmus, problem,
                                                                     kind) -> None:
    rng = np.random.default_rng(8)
    x = rng.uniform(problem.state_low, problem.state_high, (300, 2))
    u = rng.uniform(problem.input_low, problem.input_high, (300, 1))
    with _plant(fmus, kind, problem) as plant, _plant(fmus, kind, problem) as twin:
        assert isinstance(plant, BatchFMUPlant) and isinstance(plant, SupportsBatchSteps)
        assert plant.batch_step_is_step is False
        plant.reset(np.array([0.1, 1.0]))
        twin.reset(np.array([0.1, 1.0]))
        plant.step(np.array([10.0]))
        twin.step(np.array([10.0]))
        got = plant.batch_step(x, u, 0.0)
        want = np.array([(twin.reset(a), twin.step(b))[1] for a, b in zip(x, u)])
        np.testing.assert_array_equal(got, want)
        assert np.any(got == problem.state_high) or np.any(got == problem.state_low)
        twin.reset(np.array([0.1, 1.0]))
        twin.step(np.array([10.0]))
        np.testing.assert_array_equal(plant.step(np.array([-10.0])),
                                      twin.step(np.array([-10.0])))
        with pytest.raises(ValueError, match="inside the state box"):
            plant.batch_step(x * 100, u)
        with pytest.raises(ValueError, match="inputs inside"):
            plant.batch_step(x, u * 100)


def test_plants_with_hidden_states_do_not_batch_step(fmus, problem) -> None:
    with _plant(fmus, "fmi2", problem) as plant:              # the armature current
        assert not isinstance(plant, SupportsBatchSteps)


@pytest.mark.parametrize("kind", ["fmi2-inductance", "fmi3", "me-cvode"])
def test_compiled_learning_curve_on_the_fmu_equals_the_python_scores(fmus, problem,
                                                                     kind) -> None:
    with _plant(fmus, kind, problem) as plant:
        result = lqrl.MonotoneOnlineLSPI(problem, plant=plant).learn(20.0, seed=2)
        _, fast = lqrl.learning_curve(problem, result, plant=plant)
        python = [lqrl.score(problem, result.policy(i), plant=plant)
                  for i in range(len(result.times))]
    # the RBF values use the C library's exp rather than numpy's: equal to rounding
    np.testing.assert_allclose(fast, python, rtol=1e-12)


def test_pooled_learning_curve_equals_the_serial_one(fmus, problem) -> None:
    # model exchange with CVode: a plant the scorer steps in Python
    with FMUPlant.for_problem(fmus["fmi2"], problem, interface="me") as plant:
        result = lqrl.MonotoneOnlineLSPI(problem, plant=plant).learn(10.0, seed=1)
        x0 = problem.eval_states[::4]
        serial = lqrl.learning_curve(problem, result, x0=x0, plant=plant, tol=1.0)
        pooled = lqrl.learning_curve(problem, result, x0=x0, plant=plant, tol=1.0, workers=2)
    np.testing.assert_array_equal(serial[0], pooled[0])
    np.testing.assert_array_equal(serial[1], pooled[1])
    with pytest.raises(ValueError, match="workers"):
        lqrl.learning_curve(problem, result, workers=0)


def test_dopri5_follows_the_exact_model_closer_than_cvode_and_is_refused_elsewhere(
        fmus, problem) -> None:
    rng = np.random.default_rng(9)
    us = rng.choice([-10.0, 0.0, 10.0], 400)[:, None]
    x0 = np.array([0.3, 2.0])
    linear = problem.plant()
    exact = np.array([linear.reset(x0)] + [linear.step(u) for u in us])
    errors = {}
    for integrator in ("cvode", "dopri5"):
        with FMUPlant.for_problem(fmus["fmi2"], problem, interface="me",
                                  integrator=integrator) as plant:
            xs = np.array([plant.reset(x0)] + [plant.step(u) for u in us])
        errors[integrator] = float(np.max(np.abs(xs - exact) / np.max(np.abs(exact), axis=0)))
    # the documented bound for model exchange at the default tolerance 1e-11
    assert errors["dopri5"] <= 1e-9 and errors["cvode"] <= 1e-6
    with pytest.raises(ValueError, match="integrator: expected 'cvode' or 'dopri5'"):
        FMUPlant.for_problem(fmus["fmi2"], problem, interface="me", integrator="rk4")


def test_train_scores_the_same_on_one_and_two_workers(fmus, tmp_path, capsys,
                                                       monkeypatch) -> None:
    """``lqrl train --workers``: the curve of greedy policies (which the scorer steps
    in Python, on model exchange with CVode here) is the serial one with 2 worker
    processes; a bad count is named."""
    from lqrl.cli import main
    from lqrl.evaluation import pool

    pooled = []
    real = pool.pooled_scores
    monkeypatch.setattr(pool, "pooled_scores",
                        lambda *a, **k: pooled.append(a[5]) or real(*a, **k))
    spec = f"fmu:{fmus['fmi2']}?interface=me"
    curves = []
    for workers in (1, 2):
        out = tmp_path / f"workers{workers}"
        assert main(["train", "--plant", spec, "--algorithm", "online", "--duration", "10",
                     "--seed", "1", "--score-on", "plant", "--workers", str(workers),
                     "--out", str(out)]) == 0
        curves.append((out / "curve.csv").read_text())
    header, *rows = curves[0].splitlines()
    assert len(rows) == 3 and "plant" in header
    assert all(np.isfinite(float(row.split(",")[-1])) for row in rows)
    assert curves[1] == curves[0]
    assert pooled == [2]                 # the 2-worker run scored on the pool
    capsys.readouterr()
    for bad in ("0", "-2"):
        assert main(["train", "--plant", spec, "--duration", "10", "--workers", bad,
                     "--out", str(tmp_path / "bad")]) != 0
        err = capsys.readouterr().err
        assert "workers" in err and f"got {bad}" in err
    assert not (tmp_path / "bad" / "run.json").exists()
