"""The Problem object, for the DC motor and for a user's own linear system."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqrl
from lqrl.plants import LinearPlant


def _three_state_two_input() -> lqrl.Problem:
    A = np.array([[1.0, 0.1, 0.0], [0.0, 0.9, 0.1], [0.0, 0.0, 0.8]])
    B = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.2]])
    sys = control.ss(A, B, np.eye(3), np.zeros((3, 2)), 0.1)
    return lqrl.Problem(system=sys, Q=np.eye(3), R=0.1 * np.eye(2), gamma=0.9,
                        state_low=[-1, -2, -3], state_high=[1, 2, 3],
                        input_low=[-1, -2], input_high=[1, 2],
                        actions=[[-1, 0, 1], [-2, 2]])


def test_user_problem_any_number_of_states_and_inputs() -> None:
    p = _three_state_two_input()
    assert (p.nstates, p.ninputs, p.dt) == (3, 2, 0.1)
    # Level lists give their Cartesian product, first input slowest.
    assert p.n_actions == 6
    np.testing.assert_array_equal(p.actions[:3], [[-1, -2], [-1, 2], [0, -2]])
    # Default score grid: 5 points per dimension.
    assert p.eval_states.shape == (125, 3)
    np.testing.assert_allclose(p.eval_states.min(axis=0), p.state_low)
    np.testing.assert_allclose(p.eval_states.max(axis=0), p.state_high)
    design = lqrl.discounted_lqr(p)
    assert design.L.shape == (2, 3)
    assert design.delta_mon.shape == (2, 3)


def test_reward_batched_and_bound() -> None:
    p = _three_state_two_input()
    rng = np.random.default_rng(1)
    x = rng.uniform(p.state_low, p.state_high, (500, 3))
    u = rng.uniform(p.input_low, p.input_high, (500, 2))
    r = p.reward(x, u)
    expected = -np.sum(x * x, axis=1) - 0.1 * np.sum(u * u, axis=1)
    np.testing.assert_allclose(r, expected)
    bound = p.reward_bound()
    # Convex cost: the maximum is at a corner: |x|^2 + 0.1 |u|^2 at the far corner.
    assert bound == pytest.approx(1 + 4 + 9 + 0.1 * (1 + 4))
    assert np.all(-r <= bound)


def test_dc_motor_reward_bound(problem: lqrl.Problem) -> None:
    assert problem.reward_bound() == pytest.approx(
        5 * np.pi**2 + 0.01 * (16 * np.pi) ** 2 + 0.01 * 100)


def test_saturation_helpers(problem: lqrl.Problem) -> None:
    np.testing.assert_allclose(problem.saturate_state([10.0, -100.0]),
                               [np.pi, -16 * np.pi])
    np.testing.assert_allclose(problem.saturate_input([[25.0], [-3.0]]), [[10.0], [-3.0]])


def test_problem_is_read_only(problem: lqrl.Problem) -> None:
    with pytest.raises(AttributeError):
        problem.gamma = 0.5  # type: ignore[misc]
    for arr in (problem.state_low, problem.actions, problem.eval_states):
        assert not arr.flags.writeable


def test_plant_of_problem(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    assert isinstance(plant, LinearPlant)
    assert plant.dt == problem.dt
    x = plant.reset(np.array([0.5, 1.0]))
    np.testing.assert_allclose(plant.step(np.array([2.0])),
                               problem.A @ x + problem.B @ [2.0])


# -- C matrix, periodic states, the problem's own plant -------------------------------------


def _linear_kwargs(**kw: object) -> dict:
    sys = control.ss([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], np.eye(2), np.zeros((2, 1)), 0.1)
    base = dict(system=sys, Q=np.eye(2), R=np.eye(1), gamma=0.9, state_low=[-np.pi, -1],
                state_high=[np.pi, 1], input_low=[-1], input_high=[1], actions=[-1, 0, 1])
    return {**base, **kw}


def test_system_with_outputs_learns_on_its_states() -> None:
    """A model with sensor outputs (C != I) is accepted, with a warning: the problem
    keeps A, B and the state names, drops C and D, and is the state-feedback problem."""
    sys = control.ss([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], [[1.0, 0.0]], [[0.0]], 0.1,
                     states=["position", "speed"], inputs=["force"], outputs=["y"])
    with pytest.warns(lqrl.StateFeedbackWarning, match=r"^system: its 1 output\(s\) "
                      r"\(C of shape \(1, 2\), not the \(2, 2\) identity\) are not used"):
        problem = lqrl.Problem(**_linear_kwargs(system=sys))
    full = lqrl.Problem(**_linear_kwargs(system=control.ss(sys.A, sys.B, np.eye(2),
                                                           np.zeros((2, 1)), 0.1)))
    np.testing.assert_array_equal(problem.system.C, np.eye(2))
    np.testing.assert_array_equal(problem.A, full.A)
    np.testing.assert_array_equal(problem.B, full.B)
    assert problem.system.state_labels == ["position", "speed"]
    assert problem.system.output_labels == ["position", "speed"]
    assert problem.system.input_labels == ["force"]
    np.testing.assert_array_equal(lqrl.discounted_lqr(problem).L, lqrl.discounted_lqr(full).L)
    x = np.array([0.5, -0.2])
    with problem.plant() as a, full.plant() as b:
        a.reset(x)
        b.reset(x)
        np.testing.assert_array_equal(a.step(np.array([1.0])), b.step(np.array([1.0])))
    scaled = control.ss(sys.A, sys.B, 2 * np.eye(2), np.zeros((2, 1)), 0.1)
    with pytest.warns(lqrl.StateFeedbackWarning):
        np.testing.assert_array_equal(lqrl.Problem(**_linear_kwargs(system=scaled)).system.C,
                                      np.eye(2))


@pytest.mark.parametrize("periodic", [[True], (True, False, False), "ab", [1, 0], 3])
def test_bad_periodic_flags_name_the_parameter(periodic: object) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"^periodic: expected a sequence of 2 "
                                                         r"bools"):
        lqrl.Problem(**_linear_kwargs(periodic=periodic))


def test_linear_problem_plant_is_its_model(problem: lqrl.Problem) -> None:
    assert problem.periodic == (False, False)
    assert problem.plant_is_model
    assert isinstance(problem.plant(), LinearPlant)


def test_periodic_linear_problem_wraps_in_its_plant() -> None:
    p = lqrl.Problem(**_linear_kwargs(periodic=[True, False]))
    assert p.periodic == (True, False) and not p.plant_is_model
    plant = p.plant()
    lqrl.check_plant(plant, close=True)
    x = plant.reset(np.array([3.1, 1.0]))
    x1 = plant.step(np.array([1.0]))
    raw = p.A @ [3.1, 1.0] + p.B @ [1.0]            # 3.2 in the angle, 1.0 speed
    np.testing.assert_allclose(x1, [raw[0] - 2 * np.pi, 1.0], atol=1e-14)
    np.testing.assert_allclose(p.constrain_state(raw), x1, atol=1e-14)
    np.testing.assert_allclose(p.constrain_state([[-4.0, -5.0]]), [[2 * np.pi - 4.0, -1.0]])
    assert x[0] == 3.1


def test_plant_factory_must_be_callable() -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"^plant_factory: expected a callable"):
        lqrl.Problem(**_linear_kwargs(plant_factory=3))


def _duffing(c: float = 0.0, outputs: object = None) -> control.NonlinearIOSystem:
    # x'' = -x - x^3 - 0.2 x' + u (+ c): linearisation A = [[0, 1], [-1, -0.2]], B = [0, 1]
    return control.nlsys(lambda t, x, u, p: np.array([x[1], -x[0] - x[0] ** 3 - 0.2 * x[1]
                                                      + u[0] + c]),
                         outputs, states=2, inputs=1, outputs=2 if outputs is None else 1,
                         name="duffing")


def _nl_kwargs(**kw: object) -> dict:
    base = dict(Q=np.eye(2), R=np.eye(1), gamma=0.9, state_low=[-2, -2], state_high=[2, 2],
                input_low=[-1], input_high=[1], actions=[-1, 0, 1])
    return {**base, **kw}


def test_from_nonlinear_linearises_discretises_and_keeps_the_plant() -> None:
    from scipy.linalg import expm

    from lqrl.plants.nonlinear import NonlinearPlant

    p = lqrl.Problem.from_nonlinear(_duffing(), [0, 0], [0], 0.1, substeps=4,
                                    name="duffing", **_nl_kwargs())
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = [[0, 1], [-1, -0.2]], [0, 1]
    phi = expm(aug * 0.1)
    np.testing.assert_allclose(p.A, phi[:2, :2], rtol=1e-10)
    np.testing.assert_allclose(p.B, phi[:2, 2:], rtol=1e-10)
    assert p.dt == 0.1 and not p.plant_is_model and p.name == "duffing"
    plant = p.plant()
    assert isinstance(plant, NonlinearPlant) and plant.substeps == 4
    lqrl.check_plant(plant, close=True)
    # far from the origin the plant is the nonlinear system, not the linear model
    x = plant.reset(np.array([1.5, 0.0]))
    assert not np.allclose(plant.step(np.zeros(1)), p.A @ x, atol=1e-3)


def test_from_nonlinear_refuses_outputs_other_than_states() -> None:
    sys = _duffing(outputs=lambda t, x, u, p: x[:1])
    with pytest.raises(lqrl.InvalidParameterError,
                       match=r"^C: expected the \(2, 2\) identity: the outputs of sys must be "
                             r"its states"):
        lqrl.Problem.from_nonlinear(sys, [0, 0], [0], 0.1, **_nl_kwargs())


@pytest.mark.parametrize(("args", "name"), [
    (([0.5, 0], [0]), "xeq, ueq"),                 # not the origin
    (([0, 0], [0.0]), "xeq, ueq"),                 # with c = 1 the origin is no equilibrium
    (([0, 0, 0], [0]), "xeq"),
])
def test_from_nonlinear_needs_an_equilibrium_at_the_origin(args: tuple, name: str) -> None:
    sys = _duffing(c=1.0 if args[0] == [0, 0] else 0.0)
    with pytest.raises(lqrl.InvalidParameterError, match=f"^{name}"):
        lqrl.Problem.from_nonlinear(sys, *args, 0.1, **_nl_kwargs())


def test_from_nonlinear_checks_plant_settings_at_once() -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"^periodic: expected"):
        lqrl.Problem.from_nonlinear(_duffing(), [0, 0], [0], 0.1, periodic=[True],
                                    **_nl_kwargs())
    with pytest.raises(lqrl.InvalidParameterError, match=r"^method: expected"):
        lqrl.Problem.from_nonlinear(_duffing(), [0, 0], [0], 0.1, method="euler",
                                    **_nl_kwargs())
    with pytest.raises(lqrl.InvalidParameterError, match=r"^sys: expected"):
        lqrl.Problem.from_nonlinear("duffing", [0, 0], [0], 0.1,  # type: ignore[arg-type]
                                    **_nl_kwargs())
