"""``lqrl cosim``: a controller FMU in closed loop with the linear plant and the DC motor FMU,
against lqrl's own Python closed loop (:func:`lqrl.rollout`)."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.errors import DependencyError
from lqrl.export import export_policy
from lqrl.export.cosim import cosimulate
from lqrl.learning.basis import RBFGrid

X0S = [(1.0, 3.0), (-2.5, -40.0), (0.0, 0.0), (3.0, 10.0)]

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="CMake or gcc not installed")


@pytest.fixture(scope="session")
def dc_problem() -> lqrl.Problem:
    return lqrl.dc_motor_problem()


@pytest.fixture(scope="session")
def dc_policy(dc_problem: lqrl.Problem) -> lqrl.MonotoneRBFPolicy:
    """A monotone policy: the saturated LQR gain fitted on the RBFs, plus noise, so that
    trajectories both saturate and settle."""
    grid = RBFGrid(dc_problem.state_low, dc_problem.state_high, (9, 9))
    L = lqrl.discounted_lqr(dc_problem).L
    rng = np.random.default_rng(4)
    params = (grid.centers() @ np.atleast_2d(L).T).T + rng.normal(0.0, 1.0, (1, grid.size))
    return lqrl.MonotoneRBFPolicy(grid, params, dc_problem.input_low, dc_problem.input_high,
                                  dc_problem.actions)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory, dc_problem, dc_policy) -> dict[str, Path]:
    """The controller exported twice (input named like the linear model's and like the
    DC motor FMU's), and the DC motor FMU if it builds."""
    root = tmp_path_factory.mktemp("cosim")
    out = {"linear": export_policy(dc_policy, "fmu", root / "ctrl.fmu", problem=dc_problem)[0],
           "fmu": export_policy(dc_policy, "fmu", root / "ctrl_u.fmu", problem=dc_problem,
                                input_names=["u"])[0]}
    try:
        from lqrl.plants.fmu_build import build_fmu

        out["plant"] = build_fmu(root / "dc_motor.fmu")
    except DependencyError:
        pass
    return out


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    table = np.array([[float(v) if v else np.nan for v in row] for row in rows[1:]])
    return rows[0], table


@pytest.mark.parametrize("x0", X0S)
def test_cli_cosim_with_linear_plant_equals_rollout(tmp_path, fmus, dc_problem, dc_policy,
                                                    x0) -> None:
    out = tmp_path / "out"
    assert main(["cosim", "--controller", str(fmus["linear"]), "--plant", "linear",
                 "--x0=" + ",".join(map(str, x0)), "--duration", "1.5", "--out", str(out)]) == 0
    header, table = read_csv(out / "trajectory.csv")
    assert header == ["t", "angle", "velocity", "voltage", "reward"]
    ref = lqrl.rollout(dc_problem, dc_policy, np.array(x0), 1.5)
    assert table.shape == (len(ref["t"]), 5)
    np.testing.assert_allclose(table[:, 0], ref["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(table[:, 1:3], ref["x"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(table[:-1, 3], ref["u"][:, 0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(table[:-1, 4], ref["r"], rtol=1e-9, atol=1e-9)
    assert np.isnan(table[-1, 3:]).all()
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("x0", X0S[:2])
def test_cosim_with_dc_motor_fmu(fmus, dc_problem, dc_policy, x0) -> None:
    """The DC motor FMU integrates the same continuous model exactly under the zero-order
    hold as python-control's c2d, so the closed loops agree to rounding (accumulated
    over 300 steps of the two matrix exponentials)."""
    if "plant" not in fmus:
        pytest.skip("the DC motor FMU does not build here")
    tr = cosimulate(fmus["fmu"], f"fmu:{fmus['plant']}", dc_problem, x0=x0, duration=1.5)
    ref = lqrl.rollout(dc_problem, dc_policy, np.array(x0), 1.5)
    np.testing.assert_allclose(tr["x"], ref["x"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tr["r"], ref["r"], rtol=1e-9, atol=1e-9)


def test_problem_is_read_from_the_controller(fmus, dc_problem, dc_policy) -> None:
    tr = cosimulate(fmus["linear"], "linear", None, x0=[0.5, 1.0], duration=0.5)
    ref = lqrl.rollout(dc_problem, dc_policy, np.array([0.5, 1.0]), 0.5)
    assert len(tr["r"]) == 100
    np.testing.assert_allclose(tr["x"], ref["x"], rtol=1e-9, atol=1e-9)


def test_mismatched_names_are_listed(tmp_path, fmus, capsys) -> None:
    """The controller's output 'voltage' does not name the DC motor FMU's input 'u'."""
    plant = fmus.get("plant")
    if plant is None:
        pytest.skip("the DC motor FMU does not build here")
    code = main(["cosim", "--controller", str(fmus["linear"]), "--plant", str(plant),
                 "--x0", "0,0", "--duration", "0.1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "controller outputs ['voltage'] vs plant inputs ['u']" in err
    assert "controller inputs ['angle', 'velocity'] vs plant states ['angle', 'velocity']" in err
    assert not (tmp_path / "o").exists()


def test_mismatched_names_linear(fmus, dc_problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"controller outputs \['u'\] vs "
                       r"plant inputs \['voltage'\]"):
        cosimulate(fmus["fmu"], "linear", dc_problem, x0=[0, 0], duration=0.1)


def test_bad_x0_and_controller(tmp_path, fmus, dc_problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"x0: expected states inside"):
        cosimulate(fmus["linear"], "linear", dc_problem, x0=[10.0, 0.0], duration=0.1)
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"not a zip")
    with pytest.raises(lqrl.InvalidParameterError, match=r"controller: expected an FMU"):
        cosimulate(bad, "linear", dc_problem, x0=[0.0, 0.0], duration=0.1)
