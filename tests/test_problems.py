"""The problem registry, the two-inertia benchmark plant and ``--problem`` on the CLI.

The model is checked against its physics (matrix entries from a torque balance
written independently here, ZOH = matrix exponential, energy balance,
equilibrium under constant voltage, a well-resolved shaft resonance); the
scores against closed forms (the zero policy's return from a Lyapunov
equation, the unconstrained LQR value as an upper bound); learning against
the saturated-LQR and zero-policy scores.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import lqrl
from lqrl.cli import main
from lqrl.errors import InvalidParameterError, MonotonicityWarning
from lqrl.problems.cart_pole import CartPoleParameters, cart_pole_continuous, cart_pole_problem
from lqrl.problems.problem import grid_states
from lqrl.problems.registry import DEFAULT_PROBLEM, PROBLEMS, get_entry, get_problem, problem_names
from lqrl.problems.three_mass import (
    ThreeMassParameters,
    three_mass_continuous,
    three_mass_problem,
)
from lqrl.problems.two_inertia import (
    TWO_INERTIA_X0,
    TwoInertiaParameters,
    shaft_stiffness,
    two_inertia_continuous,
    two_inertia_problem,
    two_inertia_system,
)

#: Simulated length (s) of the learning run checked here (the report gives 300 s).
LEARN_S = 60.0

PARAMS = TwoInertiaParameters()


@pytest.fixture(scope="module")
def ti() -> lqrl.Problem:
    """The two-inertia problem with default parameters."""
    return two_inertia_problem()


@pytest.fixture(scope="module")
def ti_design(ti: lqrl.Problem) -> lqrl.LQRDesign:
    """Its discounted LQR design; a negligible gain entry would warn, and fails here."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", MonotonicityWarning)
        return lqrl.discounted_lqr(ti)


@pytest.fixture(scope="module")
def ti_scores(ti: lqrl.Problem, ti_design: lqrl.LQRDesign) -> dict[str, float]:
    """Scores of the saturated LQR and of u ≡ 0 on the problem's score grid."""
    return {
        "lqr": lqrl.score(ti, lambda x: ti_design.policy(x, ti)),
        "zero": lqrl.score(ti, lambda x: np.zeros((x.shape[0], 1))),
    }


def _max_abs_state(problem: lqrl.Problem, act: Callable[[np.ndarray], np.ndarray],
                   steps: int) -> np.ndarray:
    """Largest |x_d| along the *unclipped* trajectories from the score grid."""
    x = np.array(problem.eval_states)
    top = np.abs(x).max(axis=0)
    for _ in range(steps):
        x = x @ problem.A.T + problem.saturate_input(act(x)) @ problem.B.T
        top = np.maximum(top, np.abs(x).max(axis=0))
    return top


# -- the model against the physics ----------------------------------------------------------


def test_continuous_matrices_from_torque_balance() -> None:
    p = PARAMS
    # E dx/dt = F x + G u, rows: kinematics, motor torque balance, load torque balance.
    E = np.diag([1.0, p.J_m, p.J_l])
    i_per_u, i_per_w = 1.0 / p.R, -p.K / p.R              # armature current i = (u - K w_m)/R
    F = np.array([
        [0.0, 1.0, -1.0],
        [-p.k, p.K * i_per_w - p.b_m - p.d, p.d],
        [p.k, p.d, -p.b_l - p.d],
    ])
    G = np.array([[0.0], [p.K * i_per_u], [0.0]])
    sys = two_inertia_continuous(p)
    assert sys.isctime(strict=True)
    np.testing.assert_allclose(sys.A, np.linalg.solve(E, F), rtol=1e-14)
    np.testing.assert_allclose(sys.B, np.linalg.solve(E, G), rtol=1e-14)
    np.testing.assert_array_equal(sys.C, np.eye(3))
    np.testing.assert_array_equal(sys.D, np.zeros((3, 1)))


def test_discrete_model_is_the_matrix_exponential() -> None:
    for dt in (0.005, 0.002):
        cont = two_inertia_continuous()
        disc = two_inertia_system(dt=dt)
        assert disc.dt == dt
        M = np.zeros((4, 4))
        M[:3, :3], M[:3, 3:] = cont.A, cont.B
        E = scipy.linalg.expm(M * dt)
        np.testing.assert_allclose(disc.A, E[:3, :3], rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(disc.B, E[:3, 3:], rtol=1e-10, atol=1e-13)


def test_energy_balance_and_open_loop_dissipation() -> None:
    p = PARAMS
    A, B = np.asarray(two_inertia_continuous(p).A), np.asarray(two_inertia_continuous(p).B)
    P = 0.5 * np.diag([p.k, p.J_m, p.J_l])   # stored energy x^T P x (shaft spring + rotors)
    # dE/dt = -x^T D x + (K/R) w_m u: friction, shaft damping and copper losses dissipate ...
    D = np.diag([0.0, p.b_m + p.K**2 / p.R, p.b_l]) + p.d * np.array(
        [[0.0, 0.0, 0.0], [0.0, 1.0, -1.0], [0.0, -1.0, 1.0]])
    np.testing.assert_allclose(A.T @ P + P @ A, -D, atol=1e-14)
    assert np.linalg.eigvalsh(D).min() >= 0.0
    # ... and the electrical input power K i w_m + copper loss enters through B.
    np.testing.assert_allclose(2 * P @ B, [[0.0], [p.K / p.R], [0.0]], rtol=1e-14, atol=1e-18)
    # Sampled with u = 0, the energy never grows, and the open loop is asymptotically stable.
    Ad = np.asarray(two_inertia_system(p).A)
    assert np.linalg.eigvalsh(Ad.T @ P @ Ad - P).max() <= 1e-15
    assert np.abs(np.linalg.eigvals(Ad)).max() < 1.0


def test_constant_voltage_equilibrium() -> None:
    p, u = PARAMS, 10.0
    # Steady state: both rotors at w*, the shaft carries the load friction b_l w*,
    # the motor torque K (u - K w*)/R balances both frictions.
    w = p.K * u / (p.K**2 + p.R * (p.b_m + p.b_l))
    x_star = np.array([p.b_l * w / p.k, w, w])
    cont = two_inertia_continuous(p)
    np.testing.assert_allclose(cont.A @ x_star + cont.B[:, 0] * u, 0.0, atol=1e-9)
    disc = two_inertia_system(p)
    np.testing.assert_allclose(disc.A @ x_star + disc.B[:, 0] * u, x_star, rtol=1e-10)
    # Friction keeps the no-load speed below u/K; like the paper's motor, the 10-V speed
    # lies beyond the speed box (the task is braking from moderate speeds).
    assert 10 * math.pi < w < u / p.K
    # Without input the only equilibrium is rest (A is invertible).
    assert abs(np.linalg.det(cont.A)) > 0


def test_shaft_resonance_is_well_resolved(ti: lqrl.Problem) -> None:
    lam = np.linalg.eigvals(two_inertia_continuous().A)
    pair = lam[np.abs(lam.imag) > 0]
    assert pair.size == 2
    omega_d = float(np.abs(pair.imag).max())
    # Lightly damped: the modulus is within 5 % of sqrt(k (1/J_m + 1/J_l)) ...
    assert abs(abs(pair[0]) - PARAMS.resonance_frequency) <= 0.05 * PARAMS.resonance_frequency
    # ... and one period of the shaft mode spans at least 10 sampling periods.
    assert 2 * math.pi / omega_d >= 10 * ti.dt
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ti.A)),
                               np.sort_complex(np.exp(lam * ti.dt)), rtol=1e-10)


def test_default_parameters_match_their_documented_sources() -> None:
    p = PARAMS
    assert p.k == pytest.approx(shaft_stiffness(79e9, 1.0e-3, 0.100), rel=1e-3)
    disc_mass = 7850 * math.pi * 0.030**2 * 0.005            # steel, 60 mm x 5 mm
    assert p.J_l == pytest.approx(0.5 * disc_mass * 0.030**2, rel=1e-2)
    j_eq = p.J_m * p.J_l / (p.J_m + p.J_l)
    assert p.d / (2 * math.sqrt(p.k * j_eq)) == pytest.approx(0.02, rel=0.05)
    dc = lqrl.problems.dc_motor.DCMotorParameters()
    assert (p.J_m, p.b_m, p.K, p.R) == (dc.J, dc.b, dc.K, dc.R)
    # Shear stress at the box's 1-rad twist, G (d/2) twist / length, below spring steel's ~800 MPa.
    assert 79e9 * 0.5e-3 * 1.0 / 0.100 < 800e6


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"J_l": 0.0}, "J_l"), ({"k": -1.0}, "k"), ({"d": -1e-6}, "d"), ({"R": float("nan")}, "R"),
    ({"b_l": "x"}, "b_l"),
])
def test_bad_parameters_are_refused(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(InvalidParameterError, match=rf"^{name}: expected"):
        TwoInertiaParameters(**kwargs)


@pytest.mark.parametrize(("call", "name"), [
    (lambda: two_inertia_system(dt=0.0), "dt"),
    (lambda: shaft_stiffness(79e9, -1e-3, 0.1), "diameter"),
    (lambda: two_inertia_problem(gamma=1.0), "gamma"),
    (lambda: two_inertia_problem(actions=(-10.0, 0.0, 20.0)), "actions"),
])
def test_bad_problem_arguments_are_refused(call: Callable[[], object], name: str) -> None:
    with pytest.raises(InvalidParameterError, match=rf"^{name}: expected"):
        call()


# -- the problem: LQR, scores ---------------------------------------------------------------


def test_problem_shape_and_lqr_directions(ti: lqrl.Problem, ti_design: lqrl.LQRDesign) -> None:
    assert (ti.nstates, ti.ninputs, ti.n_actions, ti.name) == (3, 1, 3, "two_inertia")
    np.testing.assert_array_equal(ti.eval_states, TWO_INERTIA_X0)
    assert ti.eval_states.shape == (27, 3)
    assert ti_design.L.shape == (1, 3)
    # Every entry carries a sign: more twist, motor speed or load speed -> less voltage.
    assert ti_design.delta_mon.tolist() == [[-1, -1, -1]]
    assert np.abs(ti_design.closed_loop_eigenvalues).max() < 1.0


def test_score_trajectories_stay_inside_the_box(ti: lqrl.Problem,
                                                ti_design: lqrl.LQRDesign) -> None:
    """From the score grid neither reference policy reaches the box: no clipping enters."""
    steps = lqrl.horizon(ti)
    for act in (lambda x: ti_design.policy(x, ti), lambda x: np.zeros((x.shape[0], 1))):
        assert np.all(_max_abs_state(ti, act, steps) < ti.state_high)


def test_reference_scores_against_closed_forms(ti: lqrl.Problem, ti_design: lqrl.LQRDesign,
                                               ti_scores: dict[str, float]) -> None:
    x0 = ti.eval_states
    # u = 0 (no clipping, previous test): the return is -x0^T P0 x0 with
    # P0 = Q + gamma A^T P0 A, up to the truncation tolerance 0.1.
    P0 = scipy.linalg.solve_discrete_lyapunov(math.sqrt(ti.gamma) * ti.A.T, ti.Q)
    zero_closed = -float(np.mean(np.einsum("ij,jk,ik->i", x0, P0, x0)))
    assert ti_scores["zero"] == pytest.approx(zero_closed, abs=0.1)
    # No input-saturated policy beats the unconstrained discounted LQR value -x0^T S x0.
    unconstrained = -float(np.mean(np.einsum("ij,jk,ik->i", x0, ti_design.S, x0)))
    assert ti_scores["lqr"] <= unconstrained + 0.1
    # The saturated LQR is clearly better than doing nothing: it removes over 40 %
    # of the zero policy's cost.
    assert ti_scores["lqr"] - ti_scores["zero"] >= 0.4 * abs(ti_scores["zero"])


# -- learning ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ti_monotone(ti: lqrl.Problem) -> tuple[np.ndarray, np.ndarray, lqrl.LearningResult]:
    """Algorithm 2 with the registry's recommended settings, LEARN_S seconds, seed 0."""
    result = lqrl.MonotoneOnlineLSPI(ti, get_entry("two_inertia").recommended_config()).learn(
        LEARN_S, seed=0)
    times, scores = lqrl.learning_curve(ti, result)
    return times, scores, result


def test_monotone_learning_reaches_saturated_lqr(
        ti: lqrl.Problem, ti_design: lqrl.LQRDesign, ti_scores: dict[str, float],
        ti_monotone: tuple[np.ndarray, np.ndarray, lqrl.LearningResult]) -> None:
    times, scores, result = ti_monotone
    lqr, zero = ti_scores["lqr"], ti_scores["zero"]
    assert result.delta_mon.tolist() == ti_design.delta_mon.tolist()
    assert result.params.shape[1:] == (1, 125)
    assert times[-1] == LEARN_S
    assert scores[0] == pytest.approx(zero, abs=1e-9)          # θ = ϑ = 0 is u ≡ 0
    final = scores[-1]
    assert final >= lqr - 0.05 * abs(lqr)                       # within 5 % of the LQR ...
    assert final >= zero + 0.9 * (lqr - zero)                   # ... closing > 90 % of the gap
    # Upper bound: if its trajectories stay inside the box, no policy with inputs in
    # [-10, 10] can beat the unconstrained LQR value.
    policy = result.policy(-1)
    assert np.all(_max_abs_state(ti, policy, lqrl.horizon(ti)) < ti.state_high)
    x0 = ti.eval_states
    assert final <= -float(np.mean(np.einsum("ij,jk,ik->i", x0, ti_design.S, x0))) + 0.1
    assert result.qp["failures"] == 0


def test_monotone_beats_plain_online_lspi(
        ti: lqrl.Problem, ti_monotone: tuple[np.ndarray, np.ndarray, lqrl.LearningResult]) -> None:
    online = lqrl.OnlineLSPI(ti, get_entry("two_inertia").recommended_config()).learn(
        LEARN_S, seed=0)
    _, online_scores = lqrl.learning_curve(ti, online)
    assert ti_monotone[1][-1] > online_scores[-1]


# -- the registry -------------------------------------------------------------------------------


def test_registry_names_and_entries() -> None:
    assert problem_names() == tuple(PROBLEMS)
    assert problem_names()[:2] == ("dc_motor", "two_inertia")
    assert {"cart_pole", "three_mass"} <= set(PROBLEMS)
    assert DEFAULT_PROBLEM == "dc_motor"
    scaling = {"cart_pole", "three_mass"}      # the scaling studies' larger grids
    for name, entry in PROBLEMS.items():
        problem = get_problem(name)
        assert entry.name == name == problem.name
        config = entry.recommended_config()
        assert len(config.sizes) == problem.nstates
        if name in scaling:
            continue
        # Fits a 2-core machine: at most ~1000 Q basis functions, enough QP samples.
        assert problem.n_actions * math.prod(config.sizes) <= 1000
        assert config.n_samples >= math.prod(config.sizes)
    np.testing.assert_array_equal(get_problem().A, lqrl.dc_motor_problem().A)
    np.testing.assert_array_equal(get_problem("two_inertia").B, two_inertia_problem().B)
    assert get_entry("dc_motor").recommended_config() == lqrl.LSPIConfig()   # the paper's
    assert get_entry("two_inertia").recommended_config().sizes == (5, 5, 5)
    assert get_entry("two_inertia").recommended_config(n_samples=500).n_samples == 500
    with pytest.raises(TypeError):
        PROBLEMS["x"] = PROBLEMS["dc_motor"]  # type: ignore[index]


@pytest.mark.parametrize("name", ["nope", "", "DC_MOTOR", 3, None, ["dc_motor"]])
def test_unknown_problem_names_list_the_registered_ones(name: object) -> None:
    with pytest.raises(InvalidParameterError) as info:
        get_problem(name)  # type: ignore[arg-type]
    msg = str(info.value)
    assert msg.startswith(f"problem: expected one of {list(PROBLEMS)}, got ")
    assert "\n" not in msg


def test_unknown_config_override_is_refused() -> None:
    with pytest.raises(InvalidParameterError, match=r"^overrides: expected LSPIConfig fields"):
        get_entry("two_inertia").recommended_config(grid=(3, 3, 3))


# -- the command line ---------------------------------------------------------------------------


def test_cli_lqr_json_for_the_two_inertia_problem(capsys: pytest.CaptureFixture[str],
                                                  ti: lqrl.Problem,
                                                  ti_design: lqrl.LQRDesign) -> None:
    assert main(["lqr", "--json", "--problem", "two_inertia"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    data = json.loads(out)
    assert set(data) == {"A", "B", "dt", "gamma", "L", "delta_mon"}
    np.testing.assert_allclose(data["A"], two_inertia_system().A, rtol=1e-15)
    np.testing.assert_allclose(data["B"], two_inertia_system().B, rtol=1e-15)
    assert np.shape(data["A"]) == (3, 3) and np.shape(data["B"]) == (3, 1)
    np.testing.assert_allclose(data["L"], ti_design.L, rtol=1e-12)
    assert data["delta_mon"] == [[-1, -1, -1]] and data["dt"] == 0.005

    assert main(["lqr", "--problem", "two_inertia"]) == 0
    assert capsys.readouterr().out.startswith("Two-inertia drive, dt = 0.005 s")
    assert main(["lqr", "--json"]) == 0                        # the default is unchanged
    np.testing.assert_allclose(json.loads(capsys.readouterr().out)["A"],
                               lqrl.dc_motor_problem().A, rtol=1e-15)


@pytest.mark.parametrize("command", ["lqr", "train"])
def test_cli_bad_problem_is_one_line_listing_the_names(
        command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [command, "--problem", "nope"]
    if command == "train":
        argv += ["--duration", "3", "--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "--problem" in lines[0] and "'dc_motor'" in lines[0] and "'two_inertia'" in lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert not (tmp_path / "out").exists()


def test_cli_train_on_the_two_inertia_problem(tmp_path: Path, ti: lqrl.Problem,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["train", "--problem", "two_inertia", "--duration", "3", "--seed", "1",
                 "--out", str(out)]) == 0
    assert "final score" in capsys.readouterr().out
    with np.load(out / "policy.npz") as f:
        np.testing.assert_array_equal(f["sizes"], [5, 5, 5])
        assert f["params"].shape == (1, 125)
        np.testing.assert_allclose(f["high"], ti.state_high)
    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert info["config"]["lspi"]["sizes"] == [5, 5, 5]
    assert info["delta_mon"] == [[-1, -1, -1]]
    assert info["n_improvements"] == (round(3 / 0.005) - 1) // 100
    last = float((out / "curve.csv").read_text(encoding="utf-8").splitlines()[-1].split(",")[1])
    assert lqrl.score(ti, lqrl.load_policy(out / "policy.npz")) == pytest.approx(last, rel=1e-12)


# -- the 4-state cart-pole and the 6-state three-mass oscillator --------------------------


def _cart_pole_nonlinear(x: np.ndarray, force: float, p: CartPoleParameters) -> np.ndarray:
    """Lagrange's equations of a point-mass pole on a cart with rail friction.

    (M + m) p'' + m l (φ'' cos φ - φ'² sin φ) = F - b p',
    l φ'' + p'' cos φ = g sin φ  (φ from the upright, positive along p).
    """
    _, v, phi, w = x
    mass = np.array([[p.M + p.m, p.m * p.length * math.cos(phi)],
                     [math.cos(phi), p.length]])
    rhs = np.array([force - p.b * v + p.m * p.length * w**2 * math.sin(phi),
                    p.g * math.sin(phi)])
    acc = np.linalg.solve(mass, rhs)
    return np.array([v, acc[0], w, acc[1]])


def test_cart_pole_is_the_linearised_lagrangian() -> None:
    p = CartPoleParameters()
    sys = cart_pole_continuous(p)
    h = 1e-6
    jac = np.column_stack([(_cart_pole_nonlinear(h * e, 0.0, p)
                            - _cart_pole_nonlinear(-h * e, 0.0, p)) / (2 * h)
                           for e in np.eye(4)])
    b = (_cart_pole_nonlinear(np.zeros(4), h, p) - _cart_pole_nonlinear(np.zeros(4), -h, p)) / (
        2 * h)
    np.testing.assert_allclose(sys.A, jac, atol=1e-6)
    np.testing.assert_allclose(np.ravel(sys.B), b, atol=1e-6)
    # one unstable real pole near sqrt((M + m) g / (M l)) (friction moves it a little)
    unstable = np.linalg.eigvals(sys.A).real.max()
    assert unstable == pytest.approx(p.unstable_pole, rel=0.05)


def _three_mass_newton(p: ThreeMassParameters) -> tuple[np.ndarray, np.ndarray]:
    """A, B from the force on each cart: wall-1, 1-2 and 2-3 spring-damper pairs."""
    links = [(None, 0), (0, 1), (1, 2)]
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    for left, right in links:
        for cart, sign in ((right, -1.0), (left, 1.0)):
            if cart is None:
                continue
            # force on `cart` from the link: -k (x_right - x_left) on the right cart
            for other, s2 in ((right, 1.0), (left, -1.0)):
                if other is None:
                    continue
                A[3 + cart, other] += sign * s2 * p.k / p.m
                A[3 + cart, 3 + other] += sign * s2 * p.c / p.m
    B = np.zeros((6, 1))
    B[3, 0] = 1.0 / p.m
    return A, B


def test_three_mass_matches_newtons_law() -> None:
    p = ThreeMassParameters()
    A, B = _three_mass_newton(p)
    sys = three_mass_continuous(p)
    np.testing.assert_allclose(sys.A, A, atol=1e-12)
    np.testing.assert_allclose(sys.B, B, atol=1e-12)
    # undamped modes: ω² = eigenvalues of K/m, all below the 10-ms Nyquist rate / 10
    omega = np.sqrt(np.linalg.eigvalsh(p.stiffness_matrix() / p.m))
    assert omega.max() * 0.01 < math.pi / 10


@pytest.mark.parametrize("build, cont", [(cart_pole_problem, cart_pole_continuous),
                                         (three_mass_problem, three_mass_continuous)])
def test_new_problems_are_the_zoh_of_their_model(build: Callable[[], lqrl.Problem],
                                                 cont: Callable[[], object]) -> None:
    prob, sys = build(), cont()
    n = prob.nstates
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = sys.A, sys.B
    phi = scipy.linalg.expm(aug * prob.dt)
    np.testing.assert_allclose(prob.A, phi[:n, :n], atol=1e-12)
    np.testing.assert_allclose(prob.B, phi[:n, n:], atol=1e-12)


def _score_by_hand(prob: lqrl.Problem, act: Callable[[np.ndarray], np.ndarray]) -> float:
    """The mean discounted return over the score grid, one state at a time, with the
    box clipping of the plant and a horizon within 0.1 of the infinite sum."""
    bound = max(float(x @ prob.Q @ x + u @ prob.R @ u)
                for x in grid_states(list(zip(prob.state_low, prob.state_high)))
                for u in grid_states(list(zip(prob.input_low, prob.input_high))))
    steps = math.ceil(math.log(0.1 * (1 - prob.gamma) / bound) / math.log(prob.gamma))
    total = 0.0
    for x0 in prob.eval_states:
        x, ret = np.array(x0, dtype=float), 0.0
        for k in range(steps):
            u = np.clip(act(x[None, :])[0], prob.input_low, prob.input_high)
            ret -= prob.gamma**k * float(x @ prob.Q @ x + u @ prob.R @ u)
            x = np.clip(prob.A @ x + prob.B @ u, prob.state_low, prob.state_high)
        total += ret
    return total / len(prob.eval_states)


@pytest.mark.parametrize("build", [cart_pole_problem, three_mass_problem])
def test_new_problems_reference_scores(build: Callable[[], lqrl.Problem]) -> None:
    prob = build()
    design = lqrl.discounted_lqr(prob)
    assert design.delta_mon.shape == (1, prob.nstates)
    assert np.all(design.delta_mon != 0)           # every state carries a direction
    lqr = lambda x: design.policy(x, prob)          # noqa: E731
    zero = lambda x: np.zeros((x.shape[0], 1))     # noqa: E731
    s_lqr, s_zero = _score_by_hand(prob, lqr), _score_by_hand(prob, zero)
    assert lqrl.score(prob, lqr) == pytest.approx(s_lqr, rel=1e-9)
    assert lqrl.score(prob, zero) == pytest.approx(s_zero, rel=1e-9)
    # the saturated LQR keeps its trajectories inside the box and beats doing nothing
    assert np.all(_max_abs_state(prob, lqr, lqrl.horizon(prob)) <= prob.state_high)
    assert s_lqr - s_zero >= 0.25 * abs(s_zero)
    # and cannot beat the unconstrained discounted LQR value -x0^T S x0
    x0 = prob.eval_states
    assert s_lqr <= -float(np.mean(np.einsum("ij,jk,ik->i", x0, design.S, x0))) + 0.1


def test_new_problems_are_registered_with_their_grids() -> None:
    assert PROBLEMS["cart_pole"].sizes == (5, 5, 5, 5)
    assert PROBLEMS["three_mass"].sizes == (4,) * 6
    for name in ("cart_pole", "three_mass"):
        prob = get_problem(name)
        assert prob.name == name and len(PROBLEMS[name].sizes) == prob.nstates


def test_new_problem_parameters_are_validated() -> None:
    with pytest.raises(InvalidParameterError, match="length"):
        CartPoleParameters(length=0.0)
    with pytest.raises(InvalidParameterError, match="k"):
        ThreeMassParameters(k=-1.0)
