"""NonlinearPlant: python-control NonlinearIOSystems simulated as lqrl plants."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import lqrl
from lqrl.plants.checks import check_plant, plant_violations
from lqrl.plants.nonlinear import NonlinearPlant

DT = 0.05
BIG = [1e3, 1e3]          # a box the test trajectories never reach


def forced_pendulum(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
    """A damped pendulum with a time-varying forcing term (so the clock matters)."""
    return np.array([x[1], -params["w2"] * math.sin(x[0]) - 0.1 * x[1] + u[0]
                     + 0.2 * math.cos(3.0 * t)])


def _sys(**kw: object) -> control.NonlinearIOSystem:
    return control.nlsys(forced_pendulum, None, states=["angle", "speed"], inputs=["u"],
                         params={"w2": 4.0}, name="forced", **kw)


def _plant(**kw: object) -> NonlinearPlant:
    return NonlinearPlant(_sys(), [-b for b in BIG], BIG, [-2.0], [2.0], DT, **kw)


def _inputs(k: int = 40) -> np.ndarray:
    return np.random.default_rng(0).uniform(-2.0, 2.0, size=(k, 1))


def _f(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    # the same equations as forced_pendulum, written out again with w2 = 4
    return np.array([x[1], -4.0 * np.sin(x[0]) - 0.1 * x[1] + u[0] + 0.2 * np.cos(3.0 * t)])


def _hand_rk4(x0: np.ndarray, us: np.ndarray, substeps: int) -> np.ndarray:
    h = DT / substeps
    x, t, out = np.array(x0, dtype=float), 0.0, []
    for u in us:
        for _ in range(substeps):
            k1 = _f(t, x, u)
            k2 = _f(t + h / 2, x + h / 2 * k1, u)
            k3 = _f(t + h / 2, x + h / 2 * k2, u)
            k4 = _f(t + h, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        out.append(x.copy())
    return np.array(out)


def _run(plant: NonlinearPlant, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
    plant.reset(x0)
    return np.array([plant.step(u) for u in us])


@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_matches_a_hand_written_rk4(substeps: int) -> None:
    x0, us = np.array([0.3, -1.0]), _inputs()
    got = _run(_plant(substeps=substeps), x0, us)
    np.testing.assert_allclose(got, _hand_rk4(x0, us, substeps), rtol=0, atol=1e-12)


def test_rk4_and_solve_ivp_match_a_tight_reference() -> None:
    x0, us = np.array([2.0, 0.5]), _inputs(20)
    # reference: scipy at tight tolerance, input held over each sample
    ref, x = [], x0.copy()
    for k, u in enumerate(us):
        sol = solve_ivp(lambda t, y, u=u: _f(t, y, u), (k * DT, (k + 1) * DT), x,
                        method="DOP853", rtol=1e-12, atol=1e-13)
        x = sol.y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    np.testing.assert_allclose(_run(_plant(substeps=20), x0, us), ref, rtol=0, atol=1e-8)
    ivp = _run(_plant(method="solve_ivp", rtol=1e-11, atol=1e-12), x0, us)
    np.testing.assert_allclose(ivp, ref, rtol=0, atol=1e-8)
    # the plain RK4 with one step is an approximation, but a close one at this dt
    assert np.max(np.abs(_run(_plant(), x0, us) - ref)) < 1e-3


def test_params_override_the_system_defaults() -> None:
    x0, us = np.array([0.3, 0.0]), _inputs(5)
    stiff = _run(_plant(params={"w2": 9.0}), x0, us)
    assert not np.allclose(stiff, _run(_plant(), x0, us))


def test_periodic_states_wrap_and_others_saturate() -> None:
    # a free rotor: angle' = speed, speed' = u; RK4 is exact on this polynomial system
    rotor = control.nlsys(lambda t, x, u, p: np.array([x[1], u[0]]), None, states=2, inputs=1,
                          name="rotor")
    plant = NonlinearPlant(rotor, [-math.pi, -10.0], [math.pi, 10.0], [-1.0], [1.0], 0.1,
                           periodic=[True, False])
    assert plant.periodic == (True, False)
    x = plant.reset(np.array([3.0, 7.0]))
    for k in range(1, 60):
        x = plant.step(np.array([1.0]))
        speed = min(7.0 + 0.1 * k, 10.0)
        assert x[1] == pytest.approx(speed, abs=1e-12)            # saturated at 10
        assert -math.pi <= x[0] < math.pi                          # wrapped, never at +π
    # with zero input the angle advances by speed*dt, modulo 2π into [-π, π)
    x = plant.reset(np.array([0.0, 10.0]))
    for k in range(1, 30):
        x = plant.step(np.array([0.0]))
        expected = (k * 1.0 + math.pi) % (2 * math.pi) - math.pi
        assert x[0] == pytest.approx(expected, abs=1e-12)
    check_plant(plant, close=True)


def test_discrete_time_system_steps_its_update() -> None:
    def update(t: float, x: np.ndarray, u: np.ndarray, p: dict) -> np.ndarray:
        return np.array([0.5 * x[0] + x[1] ** 2, -0.3 * x[0] + u[0] + t])

    sys = control.nlsys(update, None, states=2, inputs=1, dt=0.1, name="map")
    plant = NonlinearPlant(sys, [-100, -100], [100, 100], [-2], [2])
    assert plant.dt == 0.1 and plant.method == "discrete"
    x = plant.reset(np.array([0.5, -0.2]))
    for k, u in enumerate(_inputs(10)):
        expected = np.array([0.5 * x[0] + x[1] ** 2, -0.3 * x[0] + u[0] + 0.1 * k])
        x = plant.step(u)
        np.testing.assert_allclose(x, expected, rtol=1e-15)
    check_plant(plant, close=True)
    with pytest.raises(lqrl.InvalidParameterError, match=r"^dt: expected the discrete"):
        NonlinearPlant(sys, [-1, -1], [1, 1], [-1], [1], dt=0.2)


@pytest.mark.parametrize("kw", [{}, {"method": "solve_ivp"}, {"method": "Radau"},
                                {"periodic": (True, False)}])
def test_continuous_plants_conform(kw: dict) -> None:
    plant = NonlinearPlant(_sys(), [-math.pi, -8.0], [math.pi, 8.0], [-2.0], [2.0], DT, **kw)
    assert plant_violations(plant, steps=20, close=True) == []


def test_box_sizes_must_match_the_system_by_name() -> None:
    with pytest.raises(lqrl.InvalidParameterError,
                       match=r"state_low, state_high: expected 2 entries, one per state of "
                             r"system 'forced' \['angle', 'speed'\], got \[3\]"):
        NonlinearPlant(_sys(), [-1, -1, -1], [1, 1, 1], [-1], [1], DT)
    with pytest.raises(lqrl.InvalidParameterError, match=r"^input_low, input_high: expected 1"):
        NonlinearPlant(_sys(), [-1, -1], [1, 1], [-1, -1], [1, 1], DT)


@pytest.mark.parametrize(("kw", "name"), [
    ({"periodic": [True]}, "periodic"),
    ({"periodic": [1, 0]}, "periodic"),
    ({"periodic": "yes"}, "periodic"),
    ({"method": "euler"}, "method"),
    ({"substeps": 0}, "substeps"),
    ({"rtol": -1.0}, "rtol"),
    ({"dt": None}, "dt"),
    ({"dt": 0.0}, "dt"),
])
def test_bad_settings_name_the_parameter(kw: dict, name: str) -> None:
    args = {"dt": DT, **kw}
    with pytest.raises(lqrl.InvalidParameterError, match=f"^{name}: expected"):
        NonlinearPlant(_sys(), [-1, -1], [1, 1], [-1], [1], **args)


def test_not_a_system_is_refused() -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"^sys: expected a control"):
        NonlinearPlant(lambda t, x, u: x, [-1], [1], [-1], [1], DT)  # type: ignore[arg-type]


def test_blow_up_and_a_failing_update_are_plant_errors() -> None:
    blow = control.nlsys(lambda t, x, u, p: np.array([1e300 * x[0] ** 3]), None, states=1,
                         inputs=1, name="blow")
    plant = NonlinearPlant(blow, [-10.0], [10.0], [-1.0], [1.0], 1.0)
    plant.reset(np.array([5.0]))
    with pytest.raises(lqrl.PlantError, match="non-finite state"):
        plant.step(np.array([0.0]))

    def broken(t: float, x: np.ndarray, u: np.ndarray, p: dict) -> np.ndarray:
        raise ZeroDivisionError("oops")

    plant = NonlinearPlant(control.nlsys(broken, None, states=1, inputs=1, name="bad"),
                           [-1.0], [1.0], [-1.0], [1.0], 0.1)
    plant.reset(np.zeros(1))
    with pytest.raises(lqrl.PlantError, match=r"'bad' raised ZeroDivisionError: oops"):
        plant.step(np.zeros(1))


def test_bad_inputs_are_refused_and_leave_the_state() -> None:
    plant = _plant()
    x = plant.reset(np.array([0.1, 0.2]))
    for bad in (np.array([2.5]), np.array([np.nan]), np.zeros(2)):
        with pytest.raises(lqrl.InvalidParameterError, match=r"^u: expected"):
            plant.step(bad)
    np.testing.assert_array_equal(plant.reset(x), x)
