"""The DC motor FMU, its build, the FMU plant and the ``fmu:`` plant specs.

The FMU is compiled once per session from ``models/dc_motor`` into a temporary
folder. Reference trajectories come from :class:`lqrl.LinearPlant` (the
python-control ZOH model) and, for the third-order model, from python-control's
``c2d`` of the continuous three-state equations written out here.
"""

from __future__ import annotations

import pickle
import shutil
import tempfile
import zipfile
from pathlib import Path

import control
import fmpy
import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.learning.config import LSPIConfig
from lqrl.plants.fmu import FMUPlant
from lqrl.plants.fmu_build import build_fmu
from lqrl.plants.spec import make_plant, parse_fmu_spec, resolve_spec
from lqrl.training import TrainConfig, run_experiment

#: Documented bound (docs/fmu.md, models/README.md): with use_inductance the
#: states stay within this fraction of the state box half-width of the
#: two-state model's.
INDUCTANCE_BOUND = 0.01
#: Documented bound on the RSS growth of 1,000 reset cycles (bytes).
RESET_RSS_BOUND = 2**19
#: Documented bound on the RSS growth of 100 open/close cycles (bytes).
OPEN_CLOSE_RSS_BOUND = 8 * 2**20

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None,
                                reason="building the FMU needs CMake")


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The DC motor FMU, built once from the committed source."""
    return build_fmu(tmp_path_factory.mktemp("fmu") / "dc_motor.fmu")


def trajectory(plant: lqrl.Plant, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
    """States ``x_0 .. x_N`` of ``plant`` from ``x0`` under the inputs ``us``."""
    xs = [plant.reset(x0)]
    xs.extend(plant.step(u) for u in us)
    return np.array(xs)


def closed_loop_inputs(problem: lqrl.Problem, steps: int, seed: int) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Random inputs that keep the linear model inside its box: saturated LQR
    feedback plus uniform noise, recorded from the linear plant."""
    rng = np.random.default_rng(seed)
    gain = lqrl.discounted_lqr(problem).L
    plant = problem.plant()
    x0 = rng.uniform(problem.state_low, problem.state_high) / 4
    x, us = plant.reset(x0), []
    for _ in range(steps):
        u = np.clip(gain @ x + rng.uniform(-6, 6, 1), problem.input_low, problem.input_high)
        us.append(u)
        x = plant.step(u)
    return x0, np.array(us)


def rel_error(x: np.ndarray, ref: np.ndarray) -> float:
    """Largest error per state dimension relative to that dimension's largest magnitude."""
    return float(np.max(np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)))


def three_state_plant(problem: lqrl.Problem) -> control.StateSpace:
    """ZOH model of angle, velocity and current (independent of the C code)."""
    p = lqrl.problems.dc_motor.DCMotorParameters()
    a = [[0, 1, 0], [0, -p.b / p.J, p.K / p.J], [0, -p.K / p.L, -p.R / p.L]]
    cont = control.ss(a, [[0], [0], [1 / p.L]], np.eye(3), np.zeros((3, 1)))
    return control.c2d(cont, problem.dt, method="zoh")


# -- the build --------------------------------------------------------------------------
def test_build_contains_binary_sources_and_valid_description(fmu_path: Path) -> None:
    names = zipfile.ZipFile(fmu_path).namelist()
    binary = f"binaries/{fmpy.platform}/dc_motor{fmpy.sharedLibraryExtension}"
    assert {"modelDescription.xml", binary, "sources/dc_motor.c"} <= set(names)
    md = fmpy.read_model_description(str(fmu_path), validate=True)
    assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == "dc_motor"
    assert md.modelExchange.modelIdentifier == "dc_motor"  # both interfaces, one binary
    assert md.numberOfContinuousStates == 3
    starts = {v.name: float(v.start) for v in md.modelVariables
              if v.type == "Real" and v.start is not None}
    params = lqrl.problems.dc_motor.DCMotorParameters()
    for name in ("J", "b", "K", "R", "L"):
        assert starts[name] == getattr(params, name)


def test_build_rejects_bad_source_and_output(tmp_path: Path) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="source"):
        build_fmu(tmp_path / "x.fmu", source=tmp_path)
    with pytest.raises(lqrl.InvalidParameterError, match=r"out.*\.fmu"):
        build_fmu(tmp_path / "x.zip")


# -- dynamics ---------------------------------------------------------------------------
def test_one_step_matches_python_control_zoh(fmu_path: Path, problem: lqrl.Problem) -> None:
    sys_d = lqrl.problems.dc_motor.dc_motor_system()
    rng = np.random.default_rng(1)
    with FMUPlant.for_problem(fmu_path, problem) as plant:
        for _ in range(50):
            x = rng.uniform(problem.state_low, problem.state_high) / 2
            u = rng.uniform(problem.input_low, problem.input_high)
            plant.reset(x)
            np.testing.assert_allclose(plant.step(u), sys_d.A @ x + sys_d.B @ u,
                                       rtol=1e-6, atol=1e-12)


def test_trajectory_equals_linear_plant_inside_box(fmu_path: Path,
                                                   problem: lqrl.Problem) -> None:
    x0, us = closed_loop_inputs(problem, 2000, seed=2)
    ref = trajectory(problem.plant(), x0, us)
    assert np.all((ref > problem.state_low) & (ref < problem.state_high)), "saturated"
    with FMUPlant.for_problem(fmu_path, problem) as plant:
        assert rel_error(trajectory(plant, x0, us), ref) <= 1e-6


def test_trajectory_equals_linear_plant_with_saturation(fmu_path: Path,
                                                        problem: lqrl.Problem) -> None:
    rng = np.random.default_rng(3)
    us = rng.uniform(-10, 10, size=(2000, 1))
    x0 = np.array([2.5, 30.0])
    ref = trajectory(problem.plant(), x0, us)
    on_bound = np.any((ref == problem.state_low) | (ref == problem.state_high), axis=1)
    assert on_bound.sum() > 100, "the test must exercise saturation"
    with FMUPlant.for_problem(fmu_path, problem) as plant:
        assert rel_error(trajectory(plant, x0, us), ref) <= 1e-6


def test_inductance_model_is_third_order_zoh_and_close_to_two_state(
        fmu_path: Path, problem: lqrl.Problem) -> None:
    x0, us = closed_loop_inputs(problem, 2000, seed=4)
    sys3 = three_state_plant(problem)
    x3, ref3 = np.r_[x0, 0.0], [np.r_[x0, 0.0]]
    for u in us:
        x3 = sys3.A @ x3 + sys3.B @ u
        ref3.append(x3)
    ref3 = np.array(ref3)[:, :2]
    assert np.all((ref3 > problem.state_low) & (ref3 < problem.state_high)), "saturated"
    ref2 = trajectory(problem.plant(), x0, us)
    half = (problem.state_high - problem.state_low) / 2
    with FMUPlant.for_problem(fmu_path, problem, parameters={"use_inductance": True}) as plant:
        got = trajectory(plant, x0, us)
        assert rel_error(got, ref3) <= 1e-6
        deviation = np.max(np.abs(got - ref2), axis=0) / half
        assert np.all(deviation <= INDUCTANCE_BOUND)
        assert np.all(deviation > 1e-6), "use_inductance must change the dynamics"
        # with saturation too (the current is carried over the re-initialisation)
        rng = np.random.default_rng(5)
        us_sat, x_sat = rng.uniform(-10, 10, size=(2000, 1)), np.array([2.5, 30.0])
        dev_sat = np.max(np.abs(trajectory(plant, x_sat, us_sat)
                                - trajectory(problem.plant(), x_sat, us_sat)), axis=0) / half
        assert np.all(dev_sat <= INDUCTANCE_BOUND)


@pytest.mark.parametrize("inductance", [False, True])
def test_passes_plant_conformance_check(fmu_path: Path, problem: lqrl.Problem,
                                        inductance: bool) -> None:
    with FMUPlant.for_problem(fmu_path, problem,
                              parameters={"use_inductance": inductance}) as plant:
        lqrl.check_plant(plant)                  # raises AssertionError on a broken rule
        assert not plant.closed                  # the checks leave the plant usable
    assert plant.closed                          # and the with block frees it


def test_learning_on_fmu_scores_like_linear_plant(fmu_path: Path,
                                                  problem: lqrl.Problem) -> None:
    """A short run (the FMU steps equal the linear plant's to ~1e-14, so the learning
    curves agree closely; the 600-s comparison is measured in docs/fmu.md)."""
    config = TrainConfig(duration=6.0, seed=7, lspi=LSPIConfig(snapshot_interval=1.5,
                                                                   compiled=False))
    linear = run_experiment(config, problem, problem.plant())
    with make_plant(f"fmu:{fmu_path}", problem) as plant:
        fmu = run_experiment(config, problem, plant)
    assert len(linear.scores) >= 4
    np.testing.assert_allclose(fmu.scores, linear.scores, rtol=1e-6)


# -- resources --------------------------------------------------------------------------
def _rss_bytes() -> int:
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS in /proc/self/status")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")
def test_reset_and_open_close_cycles_bound_memory_and_clean_up(
        fmu_path: Path, problem: lqrl.Problem, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    rng = np.random.default_rng(6)
    starts = rng.uniform(problem.state_low, problem.state_high, size=(1100, 2))
    u_max = problem.input_high
    with FMUPlant.for_problem(fmu_path, problem) as plant:
        folder = plant.directory
        assert folder.parent == tmp_path and folder.is_dir()
        for x0 in starts[:100]:  # warm-up: allocator pools, caches
            plant.reset(x0)
            plant.step(u_max)
        before = _rss_bytes()
        for x0 in starts[100:]:
            plant.reset(x0)
            for _ in range(3):
                plant.step(u_max)  # saturates often: exercises the re-initialisation too
        reset_growth = _rss_bytes() - before
    assert not folder.exists()
    assert reset_growth < RESET_RSS_BOUND

    for _ in range(10):
        FMUPlant.for_problem(fmu_path, problem).close()
    before = _rss_bytes()
    for _ in range(100):
        with FMUPlant.for_problem(fmu_path, problem) as plant:
            plant.reset(starts[0])
            plant.step(u_max)
    open_close_growth = _rss_bytes() - before
    assert open_close_growth < OPEN_CLOSE_RSS_BOUND
    assert list(tmp_path.iterdir()) == []


def test_folder_freed_after_error_and_by_close(fmu_path: Path, problem: lqrl.Problem,
                                               tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with pytest.raises(lqrl.PlantError), FMUPlant.for_problem(
            fmu_path, problem, parameters={"fault": 1, "fault_time": 0.0}) as plant:
        plant.step(np.zeros(1))
    assert plant.closed and not plant.directory.exists()
    with pytest.raises(lqrl.PlantError, match=r"fmi2ExitInitializationMode.*J > 0"):
        FMUPlant.for_problem(fmu_path, problem, parameters={"J": -1.0})
    plant = FMUPlant.for_problem(fmu_path, problem)
    plant.close()
    plant.close()  # idempotent
    with pytest.raises(lqrl.PlantError, match="closed"):
        plant.reset(np.zeros(2))
    assert list(tmp_path.iterdir()) == []


def test_plant_is_not_picklable_and_says_what_to_do(fmu_path: Path,
                                                    problem: lqrl.Problem) -> None:
    with FMUPlant.for_problem(fmu_path, problem) as plant, pytest.raises(TypeError,
                                                                         match="make_plant"):
        pickle.dumps(plant)


# -- errors -----------------------------------------------------------------------------
def test_missing_file_and_non_fmu_files(tmp_path: Path, problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"path: .*no such file"):
        FMUPlant.for_problem(tmp_path / "missing.fmu", problem)
    text = tmp_path / "text.fmu"
    text.write_text("not an FMU")
    with pytest.raises(lqrl.InvalidParameterError, match=r"path: expected an FMU.*BadZipFile"):
        FMUPlant.for_problem(text, problem)
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("readme.txt", "no model description")
    with pytest.raises(lqrl.InvalidParameterError, match="path: expected an FMU"):
        FMUPlant.for_problem(empty, problem)


def test_fmu_without_binary_for_this_platform(fmu_path: Path, tmp_path: Path,
                                              problem: lqrl.Problem) -> None:
    stripped = tmp_path / "source_only.fmu"
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(lqrl.InvalidParameterError, match=r"binary for .*lqrl fmu build"):
        FMUPlant.for_problem(stripped, problem)


@pytest.mark.parametrize(("option", "value"), [
    ("state_names", ("angle", "speed")),
    ("input_names", ("voltage",)),
    ("hidden_states", ("flux",)),
    ("parameters", {"inertia": 1.0}),
])
def test_wrong_variable_name_lists_the_variables(fmu_path: Path, problem: lqrl.Problem,
                                                 option: str, value: object) -> None:
    with pytest.raises(lqrl.InvalidParameterError) as info:
        FMUPlant.for_problem(fmu_path, problem, **{option: value})
    message = str(info.value)
    assert message.startswith(f"{option}: ")
    assert "its variables are: angle, velocity, current, u, J" in message


def test_variable_of_wrong_kind(fmu_path: Path, problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"input_names: .*causality input"):
        FMUPlant.for_problem(fmu_path, problem, input_names=("J",))
    with pytest.raises(lqrl.InvalidParameterError, match=r"parameters: .*parameter"):
        FMUPlant.for_problem(fmu_path, problem, parameters={"angle": 1.0})
    with pytest.raises(lqrl.InvalidParameterError, match=r"use_inductance.*Boolean"):
        FMUPlant.for_problem(fmu_path, problem, parameters={"use_inductance": "maybe"})
    with pytest.raises(lqrl.InvalidParameterError, match="state_names: expected 2 names"):
        FMUPlant.for_problem(fmu_path, problem, state_names=("angle",))


def test_do_step_error_names_function_status_time_and_step(fmu_path: Path,
                                                           problem: lqrl.Problem) -> None:
    fault_time = 0.0125
    first_bad = int(np.ceil(fault_time / problem.dt))  # first step starting at t >= fault_time
    with FMUPlant.for_problem(fmu_path, problem,
                              parameters={"fault": 1, "fault_time": fault_time}) as plant:
        plant.reset(np.zeros(2))
        for _ in range(first_bad):
            plant.step(np.ones(1))
        with pytest.raises(lqrl.PlantError) as info:
            plant.step(np.ones(1))
        message = str(info.value)
        for part in ("fmi2DoStep", "status 3 (fmi2Error)", f"t = {first_bad * problem.dt:.6g} s",
                     f"step index {first_bad}", "injected fault"):
            assert part in message
        plant.reset(np.zeros(2))  # fmi2Reset recovers from fmi2Error
        assert np.all(np.isfinite(plant.step(np.ones(1))))


def test_non_finite_output_raises(fmu_path: Path, problem: lqrl.Problem) -> None:
    with FMUPlant.for_problem(fmu_path, problem,
                              parameters={"fault": 2, "fault_time": 0.01}) as plant:
        plant.reset(np.zeros(2))
        plant.step(np.ones(1))
        plant.step(np.ones(1))
        with pytest.raises(lqrl.PlantError, match=r"fmi2GetReal.*non-finite output angle = nan"
                           r".*step index 2"):
            plant.step(np.ones(1))


# -- plant specs and the CLI -------------------------------------------------------------
def test_parse_fmu_spec() -> None:
    path, options = parse_fmu_spec("fmu:a/b.fmu?states=p,w&inputs=v&hidden=&J=2&use_inductance=1")
    assert path == "a/b.fmu"
    assert options == {"state_names": ("p", "w"), "input_names": ("v",), "hidden_states": (),
                       "parameters": {"J": "2", "use_inductance": "1"}}
    assert parse_fmu_spec("fmu:x.fmu") == ("x.fmu", {})
    for bad in ("fmu:", "fmu:x.fmu?J", "fmu:x.fmu?J=1&J=2", "fmi:x.fmu"):
        with pytest.raises(lqrl.InvalidParameterError, match="plant"):
            parse_fmu_spec(bad)


def test_resolve_spec_makes_the_path_absolute(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert resolve_spec("linear") == "linear"
    assert resolve_spec("fmu:m/x.fmu?J=2") == f"fmu:{tmp_path.resolve() / 'm' / 'x.fmu'}?J=2"


def test_make_plant_passes_parameters(fmu_path: Path, problem: lqrl.Problem) -> None:
    x0, u = np.array([0.0, 10.0]), np.array([10.0])
    with make_plant(f"fmu:{fmu_path}", problem) as two, \
            make_plant(f"fmu:{fmu_path}?use_inductance=true", problem) as three:
        assert isinstance(two, FMUPlant)
        two.reset(x0)
        three.reset(x0)
        assert not np.allclose(two.step(u), three.step(u), rtol=1e-6, atol=0)
    with pytest.raises(lqrl.InvalidParameterError, match="plant"):
        make_plant("quadratic", problem)


def test_cli_build_then_train_on_fmu(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["fmu", "build", "--out", "tmp/x.fmu"]) == 0
    assert (tmp_path / "tmp" / "x.fmu").is_file()
    assert main(["train", "--plant", "fmu:tmp/x.fmu", "--duration", "3",
                 "--out", "run"]) == 0
    assert (tmp_path / "run" / "run.json").is_file()
    capsys.readouterr()
    assert main(["train", "--plant", "fmu:tmp/missing.fmu", "--duration", "10"]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "missing.fmu" in err and "no such file" in err
