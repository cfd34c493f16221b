"""The optimal-control reference (lqrl.optimal): convergence to the Riccati value, the
paper's motor, a bang-bang optimum, periodic states, plants, bad input, the policy's files."""

from __future__ import annotations

import itertools
import json
import math
import shutil
import subprocess
from pathlib import Path

import control
import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.control.lqr import discounted_lqr
from lqrl.dp import OptimalResult, StateGrid
from lqrl.dp.transitions import table_bytes
from lqrl.errors import InvalidParameterError
from lqrl.plants.base import BoxedPlant
from lqrl.policies import TabulatedPolicy


def scalar_problem(a: float, b: float, *, q: float = 1.0, r: float = 1.0, gamma: float = 0.9,
                   box: float = 1.0, umax: float = 1.0, periodic: bool = False,
                   actions: tuple[float, ...] = (-1.0, 0.0, 1.0)) -> lqrl.Problem:
    sys = control.ss([[a]], [[b]], [[1.0]], [[0.0]], dt=0.1)
    low, high = (-math.pi, math.pi) if periodic else (-box, box)
    return lqrl.Problem(sys, [[q]], [[r]], gamma, [low], [high], [-umax], [umax],
                        np.array(actions)[:, None] * umax, name="scalar",
                        periodic=(periodic,))


# -- the grid ----------------------------------------------------------------------------
def test_multilinear_interpolation_is_exact_on_multiaffine_functions() -> None:
    grid = StateGrid([-1.0, 0.0, 2.0], [1.0, 3.0, 5.0], [5, 4, 3])
    nodes = grid.nodes()

    def f(x: np.ndarray) -> np.ndarray:
        return 1.0 + 2 * x[:, 0] - x[:, 1] + 0.5 * x[:, 0] * x[:, 1] * x[:, 2]

    x = np.random.default_rng(0).uniform([-1, 0, 2], [1, 3, 5], (500, 3))
    np.testing.assert_allclose(grid.interpolate(f(nodes), x), f(x), rtol=1e-12, atol=1e-12)
    index, weight = grid.weights(x)
    assert index.shape == (500, 8) and np.allclose(weight.sum(axis=1), 1.0)
    outside = np.array([[5.0, -4.0, 9.0]])             # clamped to the nearest box point
    np.testing.assert_allclose(grid.interpolate(f(nodes), outside),
                               f(np.array([[1.0, 0.0, 5.0]])))


@pytest.mark.parametrize("sizes", [(301, 7), (41, 301), (3, 1001)])
def test_nodes_of_a_bounded_axis_lie_inside_the_box(sizes: tuple[int, int]) -> None:
    # bounds whose step does not add up exactly: low + step·(N-1) overshoots by rounding
    low, high = np.array([-np.pi, -16 * np.pi]), np.array([np.pi, 0.3])
    nodes = StateGrid(low, high, sizes).nodes()
    assert np.all(nodes >= low) and np.all(nodes <= high)
    np.testing.assert_array_equal(nodes.min(axis=0), low)
    np.testing.assert_array_equal(nodes.max(axis=0), high)


def test_periodic_axis_wraps_round_the_circle() -> None:
    grid = StateGrid([-math.pi, 0.0], [math.pi, 1.0], [12, 2], (True, False))
    assert grid.centers_1d[0][-1] < math.pi               # no node at high (it is low)
    values = np.cos(grid.nodes()[:, 0])
    just_below = grid.interpolate(values, np.array([[math.pi - 1e-9, 0.5]]))
    at_low = grid.interpolate(values, np.array([[-math.pi, 0.5]]))
    np.testing.assert_allclose(just_below, at_low, atol=1e-8)
    # between the last node and low + period the blend is of the last and the first node
    mid = grid.centers_1d[0][-1] + grid.widths[0] / 2
    np.testing.assert_allclose(grid.interpolate(values, np.array([[mid, 0.0]])),
                               (values[-2] + values[0]) / 2)
    np.testing.assert_allclose(grid.interpolate(values, np.array([[mid + 2 * math.pi, 0]])),
                               (values[-2] + values[0]) / 2)


# -- convergence to the Riccati value ----------------------------------------------------
def test_linear_quadratic_value_converges_to_riccati_as_the_grid_is_refined() -> None:
    """No bound is active: V* = -S x².  Interpolating the concave V* from below, the DP
    value lies below it, by at most γ S h² / (4 (1 - γ)) from the grid step h plus
    (R + γ b² S) (Δu / 2)² / (1 - γ) from the input levels' spacing Δu."""
    a, b, gamma = 0.95, 0.5, 0.9
    problem = scalar_problem(a, b, gamma=gamma, umax=1.0)
    design = discounted_lqr(problem)
    S = float(design.S[0, 0])
    assert abs(float(design.L[0, 0])) < 1.0               # |u*| < 1 on |x| <= 1: not active
    levels = 2001
    du = 2.0 / (levels - 1)
    level_error = (1.0 + gamma * b * b * S) * (du / 2) ** 2 / (1 - gamma)
    errors = []
    for n in (11, 21, 41, 81):
        res = lqrl.optimal(problem, grid=n, levels=levels, tol=1e-10, check=False,
                           report=False, progress=False)
        x = res.axes[0]
        gap = -S * x**2 - res.value
        h = 2.0 / (n - 1)
        bound = gamma * S * h * h / (4 * (1 - gamma)) + level_error + 1e-9
        assert gap.min() > -1e-7                           # below V* (up to the residual)
        assert gap.max() <= bound
        errors.append(gap.max())
    assert all(e2 < e1 / 3 for e1, e2 in itertools.pairwise(errors))   # O(h²): ≈ 4x per halving


# -- the paper's motor -------------------------------------------------------------------
def test_dc_motor_dp_matches_the_saturated_lqr() -> None:
    """On the paper's linear motor the saturated LQR is optimal: the DP score is within
    0.05 % of it, and both are far above u ≡ 0."""
    res = lqrl.optimal("dc_motor", grid=101, levels=41, check=False, progress=False)
    rep = res.report
    assert isinstance(res, OptimalResult) and rep is not None
    assert abs(rep.dp - rep.saturated_lqr) <= 5e-4 * abs(rep.saturated_lqr)
    assert abs(rep.dp_tabulated - rep.saturated_lqr) <= 5e-4 * abs(rep.saturated_lqr)
    assert rep.zero < rep.saturated_lqr - 200
    assert res.residual < 1e-6 and res.iterations >= 2
    assert rep.dp == lqrl.score(lqrl.dc_motor_problem(), res.lookahead)


def test_half_resolution_check_and_same_result_twice() -> None:
    a = lqrl.optimal("dc_motor", grid=41, levels=11, progress=False)
    b = lqrl.optimal("dc_motor", grid=41, levels=11, progress=False)
    np.testing.assert_array_equal(a.value, b.value)
    assert a.report is not None and a.report.half_grid == (21, 21)
    assert a.report.dp_half is not None
    assert a.report.converged_change == pytest.approx(a.report.dp - a.report.dp_half)
    assert "headroom" in a.report.table() and json.loads(a.report.to_json())["grid"] == [41, 41]


def test_learner_actions_score_below_continuous_levels() -> None:
    """Fewer inputs can only lose: the DP with the 3 learner actions scores below the
    one with 41 levels (which contain them), on the same grid. Both iterates rise to
    their fixed points from below, the 41-level one ends within tol γ / (1 - γ) of its."""
    three = lqrl.optimal("dc_motor", grid=61, actions=lqrl.dc_motor_problem().actions,
                         check=False, progress=False)
    many = lqrl.optimal("dc_motor", grid=61, levels=41, check=False, progress=False)
    assert three.levels.shape == (3, 1)
    assert np.all(three.value <= many.value + 1e-6 * 0.95 / 0.05)
    assert three.report.dp < many.report.dp


# -- a bang-bang optimum -----------------------------------------------------------------
def test_bang_bang_optimum_at_the_input_bound() -> None:
    """x' = x + b u, |u| <= 0.1, a negligible input weight: from |x| > b u_max the
    optimum pushes at full input towards 0 (every step closer lowers every later cost)."""
    b, umax = 0.5, 0.1
    problem = scalar_problem(1.0, b, r=1e-6, umax=umax, gamma=0.95)
    res = lqrl.optimal(problem, grid=201, levels=21, check=False, report=False,
                       progress=False)
    x = res.axes[0]
    far = np.abs(x) > 2 * b * umax
    u = res.policy.table[0]
    np.testing.assert_array_equal(u[far], -umax * np.sign(x[far]))
    # and the value there is the bang-bang trajectory's return (within the grid error)
    start = 0.8
    xs, total, disc = start, 0.0, 1.0
    for _ in range(2000):
        uk = -np.clip(xs / b, -umax, umax)
        total += disc * (-(xs**2) - 1e-6 * uk**2)
        xs, disc = xs + b * uk, disc * 0.95
    assert res.value_at(np.array([[start]]))[0] == pytest.approx(total, rel=2e-3)


# -- periodic states and other plants ----------------------------------------------------
class DriftPlant(BoxedPlant):
    """x' = wrap(x + 0.3 + 0.1 u) on [-π, π): a plant stepping many states at once."""

    def __init__(self) -> None:
        super().__init__(0.1, [-math.pi], [math.pi], [-1.0], [1.0], 1, 1)
        self._x = np.zeros(1)

    def reset(self, x0: np.ndarray) -> np.ndarray:
        self._x = self._checked_x0(x0).copy()
        return self._x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        self._x = self.batch_step(self._x[None, :], self._checked_u(u)[None, :])[0]
        return self._x.copy()

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        nxt = np.asarray(x) + 0.3 + 0.1 * np.asarray(u)
        return -math.pi + np.mod(nxt + math.pi, 2 * math.pi)


class OneAtATime(DriftPlant):
    """The same plant without batch steps (as an FMU)."""

    batch_step = None  # type: ignore[assignment]

    def step(self, u: np.ndarray) -> np.ndarray:
        nxt = self._x + 0.3 + 0.1 * self._checked_u(u)
        self._x = -math.pi + np.mod(nxt + math.pi, 2 * math.pi)
        return self._x.copy()


def test_periodic_state_is_wrapped_and_plants_step_once_per_pair() -> None:
    """With one input level the DP evaluates the drift round the circle; its value
    matches the simulated return (not the clipped one, which stays at π), and the
    plant stepped one state at a time gives the same table as the batch one."""
    problem = scalar_problem(1.0, 0.1, gamma=0.9, periodic=True)
    res = lqrl.optimal(problem, DriftPlant(), grid=400, actions=[[0.0]], check=False,
                       report=False, progress=False, tol=1e-9)
    assert res.grid.periodic == (True,) and "batch steps" in res.source

    def simulated(x0: float) -> float:
        x, total, disc = x0, 0.0, 1.0
        for _ in range(400):
            total += disc * -(x * x)
            x = -math.pi + math.fmod(x + 0.3 + math.pi, 2 * math.pi)
            disc *= 0.9
        return total

    for x0 in (-3.0, 0.0, 2.9, 3.1):
        assert res.value_at(np.array([[x0]]))[0] == pytest.approx(simulated(x0), abs=0.5)
    clipped = -(math.pi**2) / (1 - 0.9)                    # saturated at π forever
    assert res.value_at(np.array([[3.1]]))[0] > clipped + 30
    slow = lqrl.optimal(problem, OneAtATime(), grid=60, actions=[[0.0]], check=False,
                        report=False, progress=False)
    fast = lqrl.optimal(problem, DriftPlant(), grid=60, actions=[[0.0]], check=False,
                        report=False, progress=False)
    assert "one state at a time" in slow.source
    np.testing.assert_allclose(slow.value, fast.value, rtol=1e-12)


def test_pendulum_dp_swings_up_and_beats_the_lqr() -> None:
    """On the swing-up the DP policy is far better than the saturated LQR (the issue
    measured -1414.9 against -1543.97 on 301²); a coarse grid already shows it."""
    res = lqrl.optimal("pendulum_swingup", grid=101, levels=11, check=False, progress=False)
    rep = res.report
    assert "NonlinearPlant" in rep.plant
    assert rep.dp > rep.saturated_lqr + 80 and rep.headroom_percent > 5
    roll = lqrl.rollout(lqrl.get_problem("pendulum_swingup"), res.policy,
                        np.array([-math.pi, 0.0]), 5.0)
    assert np.all(np.abs(roll["x"][-200:, 0]) < 0.2)      # up over the last second


# -- bad input ---------------------------------------------------------------------------
def test_bad_input_is_refused_with_the_parameter_named() -> None:
    five = lqrl.Problem(control.ss(np.eye(5), np.ones((5, 1)), np.eye(5), np.zeros((5, 1)),
                                   dt=0.1), np.eye(5), [[1.0]], 0.9, -np.ones(5), np.ones(5),
                        [-1.0], [1.0], [-1.0, 1.0])
    with pytest.raises(InvalidParameterError, match=r"problem: expected a problem of at most "
                       r"4 states.*'5 states \(linear\)'"):
        lqrl.optimal(five, progress=False)
    four = lqrl.Problem(control.ss(np.eye(4), np.ones((4, 1)), np.eye(4), np.zeros((4, 1)),
                                   dt=0.1), np.eye(4), [[1.0]], 0.9, -np.ones(4), np.ones(4),
                        [-1.0], [1.0], [-1.0, 1.0])
    need = table_bytes(21**4, 41, 4)
    with pytest.raises(InvalidParameterError, match=r"grid: .*fits in memory.*needing "
                       r"[\d.]+ (GiB|MiB) with 1.0 MiB available"):
        lqrl.optimal(four, grid=21, memory_limit=2**20, progress=False)
    assert need > 2**20
    problem = lqrl.dc_motor_problem()
    cases = [({"grid": 1}, r"grid: expected an int or 2 ints"),
             ({"grid": [11, 11, 11]}, r"grid: expected an int or 2 ints"),
             ({"levels": 1}, r"levels\[0\]: expected an integer >= 2"),
             ({"levels": [[-20.0, 0.0]]}, r"levels: expected input levels inside the input "
                                          r"box"),
             ({"actions": [[1.0, 2.0]]}, r"actions: expected an \(n_actions, 1\) array"),
             ({"tol": 0.0}, r"tol: expected a positive number"),
             ({"max_iterations": 0}, r"max_iterations: expected an integer >= 1")]
    for kwargs, message in cases:
        with pytest.raises(InvalidParameterError, match=message):
            lqrl.optimal(problem, progress=False, **kwargs)
    with pytest.raises(InvalidParameterError, match=r"plant: expected a plant, 'model' or "
                       "None"):
        lqrl.optimal(problem, "nonsense", progress=False)
    with pytest.raises(InvalidParameterError, match=r"problem: expected one of"):
        lqrl.optimal("no_such_problem", progress=False)
    with pytest.raises(lqrl.SolverError, match=r"residual .* after 2 backups"):
        lqrl.optimal(problem, grid=11, levels=3, max_iterations=2, evaluation_sweeps=0,
                     progress=False)


def test_cost_is_printed_only_when_progress_is_on(capsys) -> None:
    lqrl.optimal("dc_motor", grid=11, levels=3, check=False, report=False, progress=True)
    err = capsys.readouterr().err
    assert "121 nodes" not in err and "11 x 11 nodes x 3 input levels: 363 transitions" in err
    lqrl.optimal("dc_motor", grid=11, levels=3, check=False, report=False, progress=False)
    assert capsys.readouterr().err == ""


# -- the policy: score, files, export ----------------------------------------------------
@pytest.fixture(scope="module")
def pendulum_solution() -> OptimalResult:
    return lqrl.optimal("pendulum_swingup", grid=31, levels=7, check=False, report=False,
                        progress=False)


def test_policy_saves_loads_and_acts(tmp_path: Path, pendulum_solution: OptimalResult) -> None:
    pol = pendulum_solution.policy
    problem = lqrl.get_problem("pendulum_swingup")
    assert isinstance(pol, lqrl.Policy) and pol.kind == "tabulated"
    lqrl.save_policy(pol, tmp_path / "policy.npz")
    back = lqrl.load_policy(tmp_path / "policy.npz")
    assert isinstance(back, TabulatedPolicy) and back.grid.periodic == (True, False)
    x = np.random.default_rng(3).uniform(problem.state_low, problem.state_high, (300, 2))
    np.testing.assert_array_equal(back(x), pol(x))
    assert lqrl.score(problem, back) == lqrl.score(problem, pol)
    # the learner's action: the nearest discrete action to the tabulated input
    nearest = np.argmin(np.abs(pol(x) - problem.actions[:, 0]), axis=1)
    np.testing.assert_array_equal(pol.action_index(x), nearest)
    assert pol.act(x[0]) == nearest[0]
    np.testing.assert_array_equal(pol.stacked_inputs(pol.parameters[None], x[None])[0], pol(x))
    # inputs at the nodes are the greedy levels, between them a blend, always in the box
    assert set(np.unique(pol.table)) <= set(pendulum_solution.levels[:, 0])
    assert np.all((pol(x) >= -3.0) & (pol(x) <= 3.0))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_policy_exports_to_c_and_casadi(tmp_path: Path, pendulum_solution: OptimalResult
                                        ) -> None:
    import ctypes

    import casadi

    pol = pendulum_solution.policy
    problem = lqrl.get_problem("pendulum_swingup")
    src, _ = pol.export("c", tmp_path / "c", problem=problem)
    lib = tmp_path / "p.so"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                    "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"], check=True)
    f = ctypes.CDLL(str(lib)).lqrl_policy
    f.restype = None
    ptr = ctypes.POINTER(ctypes.c_double)
    rng = np.random.default_rng(5)
    x = rng.uniform(-3, 3, (1000, 2)) * np.array([math.pi, 60.0])   # also out of the box
    got = np.empty((len(x), 1))
    for i in range(len(x)):
        xi = np.ascontiguousarray(x[i])
        f(xi.ctypes.data_as(ptr), got[i].ctypes.data_as(ptr))
    np.testing.assert_allclose(got, pol(x), rtol=1e-12, atol=1e-12)
    pol.export("casadi", tmp_path / "p.casadi", problem=problem)
    fn = casadi.Function.load(str(tmp_path / "p.casadi"))
    got = np.array([float(fn(xi)) for xi in x])[:, None]
    np.testing.assert_allclose(got, pol(x), rtol=1e-12, atol=1e-12)


def test_cli_writes_value_policy_report_and_figure(tmp_path: Path, capsys) -> None:
    out = tmp_path / "dp"
    assert main(["optimal", "--problem", "dc_motor", "--grid", "21", "--levels", "5",
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["policy.npz", "report.json",
                                                     "report.md", "solution.png", "value.npz"]
    report = json.loads((out / "report.json").read_text())
    assert report["grid"] == [21, 21] and report["levels"] == 5
    assert report["report"]["half_grid"] == [11, 11]
    assert "saturated LQR" in capsys.readouterr().out
    value = np.load(out / "value.npz")
    assert value["value"].shape == (21, 21) and value["levels"].shape == (5, 1)
    pol = lqrl.load_policy(out / "policy.npz")
    assert lqrl.score(lqrl.dc_motor_problem(), pol) == pytest.approx(
        report["report"]["dp_tabulated"], abs=1e-9)
    assert main(["optimal", "--problem", "dc_motor", "--grid", "1", "--out",
                 str(tmp_path / "bad")]) == 2


def test_two_inputs_take_the_product_of_their_levels_and_converge_to_riccati() -> None:
    """x' = a x + b1 u1 + b2 u2: the 5 x 201 joint levels, and the value within the grid
    bound plus the level bound λmax(R + γ S BᵀB) Σ_j (Δu_j / 2)² / (1 - γ) of -S x²."""
    a, gamma = 0.95, 0.9
    B = np.array([[0.5, 0.2]])
    sys = control.ss([[a]], B, [[1.0]], [[0.0, 0.0]], dt=0.1)
    problem = lqrl.Problem(sys, [[1.0]], np.diag([1.0, 2.0]), gamma, [-1.0], [1.0],
                           [-1.0, -0.5], [1.0, 0.5],
                           [[-1.0, -0.5], [0.0, 0.0], [1.0, 0.5]], name="two_in")
    S = float(discounted_lqr(problem).S[0, 0])
    res = lqrl.optimal(problem, grid=41, levels=[201, 5], check=False, report=False,
                       progress=False, tol=1e-10)
    assert res.levels.shape == (1005, 2)
    np.testing.assert_array_equal(np.unique(res.levels[:, 1]), np.linspace(-0.5, 0.5, 5))
    hess = np.linalg.eigvalsh(problem.R + gamma * S * B.T @ B).max()
    level_error = hess * ((0.01 / 2) ** 2 + (0.25 / 2) ** 2) / (1 - gamma)
    h = 2.0 / 40
    gap = -S * res.axes[0] ** 2 - res.value
    assert gap.min() > -1e-7
    assert gap.max() <= gamma * S * h * h / (4 * (1 - gamma)) + level_error


_NEEDS_BUILD = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                  reason="CMake or gcc not installed")

#: The DC motor FMUs' interfaces, each with the path its transition table takes.
_FMU_KINDS = {
    "cs2": ("dc_motor.fmu", "", "compiled, FMU state restored per level"),
    "cs2-no-hidden": ("dc_motor.fmu", "hidden=", "compiled, FMU state restored per level"),
    "cs2-inductance": ("dc_motor.fmu", "use_inductance=true",
                       "compiled, FMU state restored per level"),
    "cs3": ("dc_motor3.fmu", "hidden=", "compiled, re-initialised per pair"),
    "me-dopri5": ("dc_motor.fmu", "interface=me&integrator=dopri5",
                  "compiled, continuous states restored per level"),
    "me-cvode": ("dc_motor.fmu", "interface=me", "compiled, continuous states restored per level"),
    "pythonfmu": ("dc_motor_py.fmu", "inputs=voltage&states=theta,omega&hidden=&"
                  "start=theta0,omega0&tau_c=0.005", "compiled, re-initialised per pair"),
}


@pytest.fixture(scope="module")
def motor_fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The DC motor FMUs (FMI 2.0 co-simulation + model exchange, FMI 3.0 co-simulation)."""
    from lqrl.plants.fmu_build import build_fmu

    folder = tmp_path_factory.mktemp("motor_fmus")
    build_fmu(folder / "dc_motor.fmu")
    build_fmu(folder / "dc_motor3.fmu", source=Path(__file__).parent / "fmus" / "dc_motor_fmi3")
    try:                    # an FMU exported by another tool: a Python class, by pythonfmu
        from pythonfmu.builder import FmuBuilder
    except ImportError:
        return folder
    FmuBuilder.build_FMU(Path(__file__).parent / "fmus" / "dc_motor_pythonfmu.py",
                         dest=folder)
    return folder


@pytest.fixture(scope="module")
def motor_model_dp() -> OptimalResult:
    """The DP on the DC motor's linear model, 11² nodes, 3 levels."""
    return lqrl.optimal(lqrl.dc_motor_problem(), grid=11, levels=3, tol=1e-6, check=False,
                        progress=False)


def _fmu_spec(folder: Path, kind: str) -> str:
    name, options, _ = _FMU_KINDS[kind]
    if not (folder / name).is_file():
        pytest.skip(f"{name} not built (pythonfmu not installed)")
    return f"fmu:{folder / name}" + (f"?{options}" if options else "")


@_NEEDS_BUILD
@pytest.mark.parametrize("kind", sorted(_FMU_KINDS))
def test_fmu_transition_table_is_reset_then_step(motor_fmus: Path, kind: str) -> None:
    """Every FMU plant's transition table holds, for every pair, the state that reset at
    the node and one step under the level give, and leaves the plant's own run alone."""
    from lqrl.plants.capabilities import SupportsTransitionTable
    from lqrl.plants.spec import make_plant

    problem = lqrl.dc_motor_problem()
    rng = np.random.default_rng(3)
    x = np.vstack([problem.state_low, problem.state_high,
                   rng.uniform(problem.state_low, problem.state_high, (14, 2))])
    levels = np.array([[-10.0], [-2.5], [0.0], [7.0], [10.0]])
    with make_plant(_fmu_spec(motor_fmus, kind), problem) as plant:
        assert isinstance(plant, SupportsTransitionTable)
        assert _FMU_KINDS[kind][2] in plant.transition_table_source
        assert ("hidden states current" in plant.transition_table_source) == (
            "hidden=" not in _FMU_KINDS[kind][1])
        plant.reset(np.array([1.0, -3.0]))
        first = plant.step(np.array([4.0]))
        table = plant.transition_table(x, levels)
        after = plant.step(np.array([-4.0]))         # the plant's own run goes on
        plant.reset(np.array([1.0, -3.0]))
        np.testing.assert_array_equal(plant.step(np.array([4.0])), first)
        np.testing.assert_array_equal(plant.step(np.array([-4.0])), after)
        expected = np.empty_like(table)
        for r, row in enumerate(x):
            for lv, u in enumerate(levels):
                plant.reset(row)
                expected[r, lv] = plant.step(u)
    assert table.shape == (16, 5, 2)
    np.testing.assert_allclose(table, expected, rtol=1e-12, atol=1e-12)


@_NEEDS_BUILD
def test_fmu_transition_table_refuses_bad_rows(motor_fmus: Path) -> None:
    from lqrl.plants.spec import make_plant

    problem = lqrl.dc_motor_problem()
    with make_plant(_fmu_spec(motor_fmus, "cs2"), problem) as plant:
        with pytest.raises(InvalidParameterError, match="levels: expected input levels inside"):
            plant.transition_table(np.zeros((1, 2)), np.array([[11.0]]))
        with pytest.raises(InvalidParameterError, match=r"x: expected an array of shape"):
            plant.transition_table(np.zeros((1, 3)), np.array([[1.0]]))
        with pytest.raises(InvalidParameterError, match="x: expected states inside"):
            plant.transition_table(np.array([[0.0, np.nan]]), np.array([[1.0]]))


@_NEEDS_BUILD
@pytest.mark.parametrize("kind", ["cs2", "cs3", "me-dopri5", "me-cvode"])
def test_dp_on_an_fmu_is_the_dp_on_its_model(motor_fmus: Path, motor_model_dp: OptimalResult,
                                             kind: str) -> None:
    """The DC motor FMUs integrate the problem's linear motor: the DP on their transition
    tables equals the DP on the model within what the transitions' difference can move
    the value (γ Σ_d Lip_d ε_d / (1 − γ), Lip_d the value's grid slope along d), plus
    the two solves' stopping tolerance."""
    from lqrl.dp.transitions import dynamics_of
    from lqrl.plants.capabilities import SupportsBatchSteps
    from lqrl.plants.spec import make_plant

    problem = lqrl.dc_motor_problem()
    gamma, tol = problem.gamma, 1e-6
    with make_plant(_fmu_spec(motor_fmus, kind), problem) as plant:
        batch = isinstance(plant, SupportsBatchSteps)     # no hidden states: look-ahead too
        res = lqrl.optimal(problem, plant, grid=11, levels=3, tol=tol, check=False,
                           progress=False)
        levels = res.levels
        nodes = res.grid.nodes()
        table = dynamics_of(problem, plant, levels).table(nodes, levels)
    model = motor_model_dp
    assert "transition table" in res.source and (res.lookahead is None) != batch
    exact = problem.constrain_state(nodes[:, None, :] @ problem.A.T
                                    + levels[None, :, :] @ problem.B.T)
    eps = np.abs(table - exact).reshape(-1, 2).max(axis=0)
    assert eps.max() < 1e-6                          # the FMUs integrate the same motor
    slope = [max(np.abs(np.diff(v.value, axis=d)).max() / (a[1] - a[0])
                 for v in (res, model)) for d, a in enumerate(model.axes)]
    bound = gamma * float(np.dot(slope, eps)) / (1 - gamma) + 2 * tol / (1 - gamma)
    assert np.abs(res.value - model.value).max() <= bound
    assert res.report.dp_policy == ("look-ahead" if batch else "tabulated")
    reference = model.report.dp if batch else model.report.dp_tabulated
    assert res.report.dp == pytest.approx(reference, abs=bound + 1e-6)


@_NEEDS_BUILD
def test_fmu_transitions_on_two_workers_are_the_serial_ones(motor_fmus: Path, monkeypatch,
                                                            capsys) -> None:
    """A table of model exchange by CVode spread over 2 worker processes,
    each with its own FMU instance, is the table made in this process; bad counts named."""
    from lqrl.dp import transitions as tr
    from lqrl.evaluation import pool
    from lqrl.plants.spec import make_plant

    calls = []
    real = pool.pooled_transitions
    monkeypatch.setattr(pool, "pooled_transitions",
                        lambda problem, recipe, x, *rest: calls.append(len(x))
                        or real(problem, recipe, x, *rest))
    problem = lqrl.dc_motor_problem()
    grid = StateGrid(problem.state_low, problem.state_high, (11, 11))
    levels = np.linspace(-10.0, 10.0, 3)[:, None]
    monkeypatch.setattr(tr, "_TABLE_ROWS", 16)       # 8 tasks of 16 nodes ...
    monkeypatch.setattr(tr, "_POOL_AFTER_S", 0.0)    # ... sent to workers after the first
    with make_plant(_fmu_spec(motor_fmus, "me-cvode"), problem) as plant:
        dynamics = tr.dynamics_of(problem, plant, levels)
        serial = tr.build_transitions(problem, grid, levels, dynamics)
        pooled = tr.build_transitions(problem, grid, levels, dynamics, workers=2)
        with pytest.raises(InvalidParameterError, match="workers: expected an integer >= 1"):
            lqrl.optimal(problem, plant, grid=11, levels=3, workers=0, progress=False)
    assert calls == [121 - 16]                       # all nodes after the first task
    np.testing.assert_array_equal(pooled.index, serial.index)
    np.testing.assert_array_equal(pooled.weight, serial.weight)
    np.testing.assert_array_equal(pooled.reward, serial.reward)
    assert main(["optimal", "--plant", _fmu_spec(motor_fmus, "me-cvode"), "--grid", "5",
                 "--levels", "3", "--workers", "0", "--out", "unused"]) != 0
    assert "workers: expected an integer >= 1, got 0" in capsys.readouterr().err
