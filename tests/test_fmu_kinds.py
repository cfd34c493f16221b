"""FMUs as other tools export them: pythonfmu (initial state through parameters),
FMI 2.0 model exchange, FMI 3.0 co-simulation; ``lqrl fmu info``; spec errors.

Every FMU is built once per session in a temporary folder: the DC motor of
``models/dc_motor`` (FMI 2.0 CS + ME) and the FMI 3.0 variant in
``tests/fmus/dc_motor_fmi3`` with the machine's C compiler through fmpy's CMake
project, the foreign-style motor ``tests/fmus/dc_motor_pythonfmu.py`` with
pythonfmu. The reference is :class:`lqrl.LinearPlant` of
``lqrl.dc_motor_problem()`` (python-control's zero-order hold), or where
friction is on, python-control's ``c2d`` of the friction model written here.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import control
import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.learning.config import LSPIConfig
from lqrl.plants.fmu import FMUPlant
from lqrl.plants.fmu_build import build_fmu
from lqrl.plants.spec import SPEC_KEYS, make_plant
from lqrl.problems.dc_motor import DCMotorParameters

FMUS = Path(__file__).parent / "fmus"
#: Required agreement with the linear plant (relative to each state's largest magnitude).
MATCH = 1e-9

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("cc") is None,
                                reason="building the test FMUs needs CMake and a C compiler")


@pytest.fixture(scope="session")
def motor_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """models/dc_motor: FMI 2.0 co-simulation and model exchange in one binary."""
    return build_fmu(tmp_path_factory.mktemp("fmu2") / "dc_motor.fmu")


@pytest.fixture(scope="session")
def fmi3_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/fmus/dc_motor_fmi3: FMI 3.0 co-simulation."""
    return build_fmu(tmp_path_factory.mktemp("fmu3") / "dc_motor3.fmu",
                     source=FMUS / "dc_motor_fmi3")


@pytest.fixture(scope="session")
def python_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/fmus/dc_motor_pythonfmu.py built by pythonfmu (FMI 2.0 co-simulation)."""
    builder = pytest.importorskip("pythonfmu.builder")
    out = tmp_path_factory.mktemp("pythonfmu")
    return Path(builder.FmuBuilder.build_FMU(FMUS / "dc_motor_pythonfmu.py", dest=out))


def python_spec(path: Path, extra: str = "") -> str:
    return f"fmu:{path}?inputs=voltage&states=theta,omega&hidden=&start=theta0,omega0{extra}"


def trajectory(plant: lqrl.Plant, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
    xs = [plant.reset(x0)]
    xs.extend(plant.step(u) for u in us)
    return np.array(xs)


def rel_error(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)))


@pytest.fixture(scope="module")
def saturating_run(problem: lqrl.Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2,000 random inputs from a random start, and the linear plant's trajectory."""
    rng = np.random.default_rng(11)
    x0 = rng.uniform(problem.state_low, problem.state_high)
    us = rng.uniform(problem.input_low, problem.input_high, size=(2000, 1))
    ref = trajectory(problem.plant(), x0, us)
    on_bound = np.any((ref == problem.state_low) | (ref == problem.state_high), axis=1)
    assert on_bound.sum() > 100, "the run must exercise the state saturation"
    return x0, us, ref


def test_state_box_is_the_papers(problem: lqrl.Problem) -> None:
    np.testing.assert_allclose(problem.state_low, [-np.pi, -16 * np.pi])
    np.testing.assert_allclose(problem.state_high, [np.pi, 16 * np.pi])


# -- a foreign FMU: outputs that cannot be started, initial state through parameters ------
def test_outputs_without_start_values_are_refused_with_a_hint(python_fmu: Path,
                                                              problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError) as info:
        make_plant(f"fmu:{python_fmu}?inputs=voltage&states=theta,omega&hidden=", problem)
    message = str(info.value)
    assert message.startswith("state_names: ") and "initial calculated" in message
    assert "start_parameters" in message and "start=" in message


def test_python_fmu_with_start_parameters_matches_linear_plant(
        python_fmu: Path, problem: lqrl.Problem, saturating_run: tuple) -> None:
    x0, us, ref = saturating_run
    with make_plant(python_spec(python_fmu), problem) as plant:
        assert isinstance(plant, FMUPlant) and plant.interface == "cs"
        assert rel_error(trajectory(plant, x0, us), ref) <= MATCH


def test_python_fmu_coulomb_friction_parameter(python_fmu: Path,
                                               problem: lqrl.Problem) -> None:
    """One step with tau_c: the ZOH of the motor with the friction torque as a second
    input held at -tau_c sign(omega), computed here with python-control."""
    p, tau_c = DCMotorParameters(), 0.005
    a = [[0, 1], [0, -(p.b / p.J + p.K ** 2 / (p.R * p.J))]]
    b = [[0, 0], [p.K / (p.R * p.J), -1 / p.J]]
    zoh = control.c2d(control.ss(a, b, np.eye(2), np.zeros((2, 2))), problem.dt, method="zoh")
    with make_plant(python_spec(python_fmu, f"&tau_c={tau_c}"), problem) as plant:
        for x0, u in (([0.5, 20.0], 3.0), ([-1.0, -8.0], -2.0), ([0.0, 4.0], -10.0)):
            x, sign = np.array(x0), np.sign(x0[1])
            plant.reset(x)
            expected = zoh.A @ x + zoh.B @ np.array([u, tau_c * sign])
            np.testing.assert_allclose(plant.step(np.array([u])), expected, rtol=1e-12)
        linear = problem.plant()
        x = np.array([0.5, 20.0])
        plant.reset(x)
        linear.reset(x)
        assert plant.step(np.zeros(1))[1] < linear.step(np.zeros(1))[1] - 1e-3  # friction brakes


def test_observe_and_actuate_map_units_and_order(python_fmu: Path, problem: lqrl.Problem,
                                                 saturating_run: tuple) -> None:
    """The plant's input in percent of 10 V, the FMU's outputs read in reverse order."""
    x0, us, ref = saturating_run
    with FMUPlant(python_fmu, problem.dt, problem.state_low, problem.state_high, [-100.0],
                  [100.0], input_names=["voltage"], state_names=["omega", "theta"],
                  hidden_states=(), start_parameters=["theta0", "omega0"],
                  observe=lambda y: y[::-1], actuate=lambda u: u / 10.0) as plant:
        assert rel_error(trajectory(plant, x0, us * 10.0), ref) <= MATCH
        with pytest.raises(lqrl.InvalidParameterError, match="u: expected an input inside"):
            plant.step(np.array([150.0]))
    with FMUPlant.for_problem(python_fmu, problem, input_names=["voltage"],
                              state_names=["theta", "omega"], hidden_states=(),
                              start_parameters=["theta0", "omega0"],
                              observe=lambda y: y[:1]) as plant, pytest.raises(
            lqrl.InvalidParameterError, match="observe: expected a callable returning 2"):
        plant.reset(np.zeros(2))


# -- FMI 2.0 model exchange and FMI 3.0 co-simulation of the DC motor ---------------------
@pytest.mark.parametrize("kind", ["me", "fmi3"])
def test_interface_matches_linear_plant_with_saturation(
        kind: str, motor_fmu: Path, fmi3_fmu: Path, problem: lqrl.Problem,
        saturating_run: tuple) -> None:
    x0, us, ref = saturating_run
    options = ({"interface": "me"} if kind == "me" else {"hidden_states": ()})
    path = motor_fmu if kind == "me" else fmi3_fmu
    with FMUPlant.for_problem(path, problem, **options) as plant:
        assert (plant.interface, plant.fmi_version) == (
            ("me", "2.0") if kind == "me" else ("cs", "3.0"))
        assert rel_error(trajectory(plant, x0, us), ref) <= MATCH


def test_model_exchange_saturation_by_reinitialisation(motor_fmu: Path, problem: lqrl.Problem,
                                                       saturating_run: tuple) -> None:
    """With ``observe`` the plant cannot write the continuous states directly and
    re-initialises the FMU at the clipped state instead; the result is the same."""
    x0, us, ref = saturating_run
    ref = ref[:501]
    assert np.sum((ref == problem.state_low) | (ref == problem.state_high)) > 20
    with FMUPlant.for_problem(motor_fmu, problem, interface="me",
                              observe=lambda y: np.array([y[0], y[1]])) as plant:
        assert rel_error(trajectory(plant, x0, us[:500]), ref) <= MATCH


def test_model_exchange_with_held_inputs_matches_linear_plant(motor_fmu: Path,
                                                               problem: lqrl.Problem) -> None:
    """Inputs held over several steps, as the learner's discrete actions are: CVode
    then goes on without a restart, which must not cost accuracy."""
    rng = np.random.default_rng(13)
    us = np.repeat(rng.choice([-10.0, 0.0, 10.0], size=(400, 1)), 5, axis=0)
    x0 = np.array([2.5, 30.0])
    ref = trajectory(problem.plant(), x0, us)
    assert np.any(ref == problem.state_high)
    with FMUPlant.for_problem(motor_fmu, problem, interface="me", tolerance=1e-12) as plant:
        assert rel_error(trajectory(plant, x0, us), ref) <= MATCH


def test_model_exchange_third_order_model_matches_co_simulation(motor_fmu: Path,
                                                                problem: lqrl.Problem) -> None:
    """With the inductance the ME model is stiff (L/R = 88 µs); CVode must still agree
    with the co-simulation's exact step, saturation included."""
    rng = np.random.default_rng(12)
    us, x0 = rng.uniform(-10, 10, size=(300, 1)), np.array([2.5, 40.0])
    runs = []
    for interface in ("cs", "me"):
        with FMUPlant.for_problem(motor_fmu, problem, interface=interface,
                                  parameters={"use_inductance": True}) as plant:
            runs.append(trajectory(plant, x0, us))
    assert np.any(runs[0] == problem.state_high)
    assert rel_error(runs[1], runs[0]) <= 1e-7


def test_model_exchange_fault_is_reported(motor_fmu: Path, problem: lqrl.Problem) -> None:
    with FMUPlant.for_problem(motor_fmu, problem, interface="me",
                              parameters={"fault": 1, "fault_time": 0.012}) as plant:
        plant.reset(np.zeros(2))
        plant.step(np.ones(1))
        plant.step(np.ones(1))
        with pytest.raises(lqrl.PlantError, match=r"fmi2GetDerivatives returned status 3 "
                           r"\(fmi2Error\).*step index 2.*injected fault"):
            plant.step(np.ones(1))
        plant.reset(np.zeros(2))  # recovers as for co-simulation


def test_interface_option_is_checked(motor_fmu: Path, fmi3_fmu: Path,
                                     problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="interface: expected one of auto"):
        FMUPlant.for_problem(motor_fmu, problem, interface="co-simulation")
    with pytest.raises(lqrl.InvalidParameterError,
                       match=r"a model-exchange FMU.*FMI 3.0 with: cs"):
        FMUPlant.for_problem(fmi3_fmu, problem, interface="me", hidden_states=())
    with make_plant(f"fmu:{motor_fmu}?interface=me&tolerance=1e-8", problem) as plant:
        assert plant.interface == "me"


@pytest.mark.parametrize("kind", ["cs2", "me2", "cs3", "pythonfmu"])
def test_every_fmu_kind_passes_the_plant_check(kind: str, motor_fmu: Path, fmi3_fmu: Path,
                                               python_fmu: Path,
                                               problem: lqrl.Problem) -> None:
    spec = {"cs2": f"fmu:{motor_fmu}?interface=cs", "me2": f"fmu:{motor_fmu}?interface=me",
            "cs3": f"fmu:{fmi3_fmu}?hidden=", "pythonfmu": python_spec(python_fmu)}[kind]
    with make_plant(spec, problem) as plant:
        lqrl.check_plant(plant)
        folder = plant.directory
    assert plant.closed and not folder.exists()


# -- lqrl fmu info ----------------------------------------------------------------------
def info(path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> str:
    assert main(["fmu", "info", str(path), *extra]) == 0
    return capsys.readouterr().out


def test_info_of_the_dc_motor_fmu(motor_fmu: Path, problem: lqrl.Problem,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(info(motor_fmu, capsys, "--json"))
    assert data["fmi_version"] == "2.0"
    assert set(data["interfaces"]) == {"cs", "me"}
    assert all(kind["binary"] for kind in data["interfaces"].values())
    assert [v["name"] for v in data["inputs"]] == ["u"]
    assert [v["name"] for v in data["outputs"]] == ["angle", "velocity", "current"]
    params = {v["name"]: v for v in data["parameters"]}
    physics = DCMotorParameters()
    for name in ("J", "b", "K", "R", "L"):
        assert params[name]["start"] == getattr(physics, name)
        assert params[name]["causality"] == "parameter"
        assert params[name]["variability"] == "fixed"
    assert params["J"]["unit"] == "kg.m2" and params["use_inductance"]["type"] == "Boolean"
    assert data["continuous_states"] == ["angle", "velocity", "current"]
    assert data["event_indicators"] == 0
    assert data["suggested_spec"] == (f"fmu:{motor_fmu}?inputs=u&states=angle,velocity"
                                      "&hidden=current")
    text = info(motor_fmu, capsys)
    assert "FMI version: 2.0" in text and "co-simulation" in text and "model exchange" in text
    assert data["suggested_spec"] in text
    assert any(line.split()[:2] == ["J", "Real"] for line in text.splitlines())


def test_info_of_the_foreign_fmu_suggests_start_parameters(
        python_fmu: Path, problem: lqrl.Problem, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(info(python_fmu, capsys, "--json"))
    assert data["fmi_version"] == "2.0" and list(data["interfaces"]) == ["cs"]
    assert {v["name"]: v["initial"] for v in data["outputs"]} == {"theta": "calculated",
                                                                  "omega": "calculated"}
    assert {v["name"] for v in data["parameters"]} >= {"theta0", "omega0", "tau_c"}
    spec = data["suggested_spec"]
    assert "start=theta0,omega0" in spec and "inputs=voltage" in spec
    with make_plant(spec, problem) as plant:  # the suggestion works as it is
        x = np.array([0.3, -2.0])
        assert np.allclose(plant.reset(x), x)
    assert spec in info(python_fmu, capsys)


def test_info_of_the_fmi3_fmu(fmi3_fmu: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(info(fmi3_fmu, capsys, "--json"))
    assert data["fmi_version"] == "3.0" and list(data["interfaces"]) == ["cs"]
    assert [(v["name"], v["type"], v["unit"]) for v in data["inputs"]] == [("u", "Float64",
                                                                            "V")]
    assert {v["name"]: v["start"] for v in data["parameters"]}["R"] == DCMotorParameters().R
    text = info(fmi3_fmu, capsys)
    assert "FMI version: 3.0" in text and "states=angle,velocity" in text


def test_info_of_a_missing_file_is_one_error_line(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fmu", "info", str(tmp_path / "none.fmu")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no such file" in err


# -- spec errors --------------------------------------------------------------------------
def test_wrong_spec_key_names_the_keys_that_exist(python_fmu: Path,
                                                  problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError) as error:
        make_plant(f"fmu:{python_fmu}?inputs=voltage&states=theta,omega&strat=theta0,omega0",
                   problem)
    message = str(error.value)
    assert message.startswith("plant: ") and "'strat'" in message
    for key in (*SPEC_KEYS, "theta0", "tau_c"):
        assert key in message
    with pytest.raises(lqrl.InvalidParameterError, match="tolerance=NUMBER"):
        make_plant(f"fmu:{python_fmu}?tolerance=tight", problem)


# -- learning ---------------------------------------------------------------------------
def test_short_learning_run_on_model_exchange_equals_linear_plant(
        motor_fmu: Path, problem: lqrl.Problem) -> None:
    config = LSPIConfig(snapshot_interval=0.5, compiled=False)
    linear = lqrl.MonotoneOnlineLSPI(problem, config).learn(2.0, seed=3)
    with FMUPlant.for_problem(motor_fmu, problem, interface="me") as plant:
        fmu = lqrl.MonotoneOnlineLSPI(problem, config, plant=plant).learn(2.0, seed=3)
    assert linear.n_steps == fmu.n_steps == round(2.0 / problem.dt)
    times, scores = lqrl.learning_curve(problem, linear)
    fmu_times, fmu_scores = lqrl.learning_curve(problem, fmu)
    np.testing.assert_array_equal(times, fmu_times)
    assert len(times) >= 4
    np.testing.assert_allclose(fmu_scores, scores, rtol=1e-6)
    np.testing.assert_allclose(fmu.params, linear.params, rtol=1e-6, atol=1e-6)
