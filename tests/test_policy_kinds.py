"""Every registered policy kind evaluates the same everywhere it is evaluated.

For each kind of :func:`lqrl.policies.base.registered_kinds` (a new kind fails
:func:`test_every_registered_kind_has_a_case` until it has a builder here) and
two problems -- a 3-state, 2-input one with an asymmetric box, and the
pendulum's linear model with its angle periodic -- a policy with seeded random
parameters is checked against its own ``policy(x)``:

* the compiled steps of the learner (:mod:`lqrl.learning.stepping`): a segment
  on the linear plant, and the features and actions of logged transitions;
* the compiled scorer (:mod:`lqrl.evaluation.batch`): one-step and multi-step
  returns against a Python rollout of ``policy(x)``;
* every export format: C (compiled with ``cc``, called through ctypes), the
  CasADi function and the controller FMU (stepped with fmpy).

States are drawn inside the box, on its faces and corners, outside it, and
for the periodic angle one and two periods round the circle. A kind without a
compiled form must be declined by the compiled paths (Python steps, the numpy
scorer), which then give its own inputs.

Tolerances come from rounding: ``TOL = 64 · N · ε`` relative to the scale of
the policy's output (``N`` RBFs or nodes summed per output), so a figure
computed in another order, on another CPU, still passes.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control
import numpy as np
import pytest

import lqrl
from lqrl.evaluation.batch import compiled_returns
from lqrl.export import export_policy
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.stepping import CompiledSteps, PythonSteps, make_stepper
from lqrl.plants.capabilities import LinearDynamics
from lqrl.plants.linear import LinearPlant
from lqrl.policies.base import Policy, nearest_action, registered_kinds
from lqrl.policies.greedy import GreedyQPolicy
from lqrl.policies.grid import StateGrid
from lqrl.policies.lqr_plus import LQRPlusRBFPolicy
from lqrl.policies.monotone import MonotoneRBFPolicy
from lqrl.policies.tabulated import TabulatedPolicy
from lqrl.problems.problem import Problem
from lqrl.problems.registry import get_problem

EPS = np.finfo(float).eps


def box_problem() -> Problem:
    """3 states, 2 inputs, an asymmetric state box."""
    rng = np.random.default_rng(7)
    A = np.eye(3) + 0.05 * rng.normal(size=(3, 3))
    B = 0.05 * rng.normal(size=(3, 2))
    sys = control.ss(A, B, np.eye(3), np.zeros((3, 2)), dt=0.01)
    return Problem(sys, np.eye(3), 0.1 * np.eye(2), 0.9, [-1.0, -2.0, 0.5], [2.0, 1.0, 3.0],
                   [-1.0, -4.0], [2.0, 4.0], [[-1.0, 0.0, 2.0], [-4.0, 4.0]],
                   name="three_state")


def periodic_problem() -> Problem:
    """The pendulum's linear model, its angle periodic on [-π, π)."""
    p = get_problem("pendulum_swingup")
    return Problem(p.system, p.Q, p.R, p.gamma, p.state_low, p.state_high, p.input_low,
                   p.input_high, p.actions, eval_states=p.eval_states, name="pendulum_linear",
                   periodic=p.periodic)


PROBLEMS: dict[str, Callable[[], Problem]] = {"box": box_problem,
                                              "periodic": periodic_problem}
SIZES = {"box": (4, 5, 3), "periodic": (7, 5)}


def _rbf_grid(problem: Problem, sizes: tuple[int, ...]) -> RBFGrid:
    return RBFGrid(problem.state_low, problem.state_high, sizes, periodic=problem.periodic)


def _span(problem: Problem) -> np.ndarray:
    return problem.input_high - problem.input_low


def _greedy(problem: Problem, sizes: tuple[int, ...], rng: np.random.Generator) -> Policy:
    grid = _rbf_grid(problem, sizes)
    return GreedyQPolicy(StateActionBasis(grid, problem.actions),
                         rng.standard_normal((problem.n_actions, grid.size)),
                         problem.input_low, problem.input_high)


def _monotone(problem: Problem, sizes: tuple[int, ...], rng: np.random.Generator) -> Policy:
    grid = _rbf_grid(problem, sizes)
    span = _span(problem)[:, None]        # twice the input box: some inputs saturate
    return MonotoneRBFPolicy(grid, rng.uniform(-span, span, (problem.ninputs, grid.size)),
                             problem.input_low, problem.input_high, problem.actions)


def _lqr_plus(problem: Problem, sizes: tuple[int, ...], rng: np.random.Generator) -> Policy:
    grid = _rbf_grid(problem, sizes)
    span = _span(problem)[:, None]
    box = (problem.state_high - problem.state_low)[None, :]
    gain = rng.normal(size=(problem.ninputs, problem.nstates)) * span / box
    return LQRPlusRBFPolicy(grid, rng.uniform(-span / 2, span / 2,
                                              (problem.ninputs, grid.size)),
                            gain, problem.input_low, problem.input_high, problem.actions)


def _tabulated(problem: Problem, sizes: tuple[int, ...], rng: np.random.Generator) -> Policy:
    grid = StateGrid(problem.state_low, problem.state_high, [s + 1 for s in sizes],
                     problem.periodic)
    span = _span(problem)[:, None]
    return TabulatedPolicy(grid, rng.uniform(-span, span, (problem.ninputs, grid.size)),
                           problem.input_low, problem.input_high, problem.actions)


#: A builder per registered kind: (problem, grid sizes, rng) -> a policy of that kind.
BUILDERS: dict[str, Callable[[Problem, tuple[int, ...], np.random.Generator], Policy]] = {
    "greedy-q": _greedy, "monotone-rbf": _monotone, "lqr-plus-rbf": _lqr_plus,
    "tabulated": _tabulated}

CASES = [(kind, pname) for kind in BUILDERS for pname in PROBLEMS]


@pytest.fixture(scope="module")
def problems() -> dict[str, Problem]:
    return {name: make() for name, make in PROBLEMS.items()}


@pytest.fixture(scope="module")
def policies(problems: dict[str, Problem]) -> dict[tuple[str, str], Policy]:
    out = {}
    for i, (kind, pname) in enumerate(CASES):
        out[kind, pname] = BUILDERS[kind](problems[pname], SIZES[pname],
                                          np.random.default_rng(100 + i))
    return out


def tolerance(policy: Policy, problem: Problem, x: np.ndarray) -> float:
    """Rounding bound on an output: ``64 N ε`` times the output's scale."""
    n = int(policy.parameters.shape[-1])
    scale = float(np.max(np.abs(policy.parameters)))
    gain = getattr(policy, "gain", None)
    if gain is not None:
        scale += float(np.max(np.abs(gain)) * np.max(np.abs(x)) * problem.nstates)
    scale = max(scale, float(np.max(np.abs(problem.actions))))
    return 64 * n * EPS * scale


def states(problem: Problem, seed: int, count: int = 2000, inside: bool = False
           ) -> np.ndarray:
    """Random states in the box, its corners, points on its faces and, unless ``inside``,
    states up to 3 half-widths outside it and periodic states 1 and 2 periods round."""
    rng = np.random.default_rng(seed)
    lo, hi = problem.state_low, problem.state_high
    per = np.array(problem.periodic)
    top = np.where(per, np.nextafter(hi, -np.inf), hi)   # a periodic state stays below high
    n = problem.nstates
    parts = [rng.uniform(lo, top, (count, n))]
    corners = np.array(np.meshgrid(*zip(lo, top), indexing="ij")).reshape(n, -1).T
    parts.append(corners)
    faces = rng.uniform(lo, top, (40 * n, n))
    for d in range(n):                                   # each face: one state at a bound
        faces[40 * d:40 * d + 20, d] = lo[d]
        faces[40 * d + 20:40 * (d + 1), d] = top[d]
    parts.append(faces)
    if not inside:
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        parts.append(mid + half * rng.uniform(-3.0, 3.0, (count // 4, n)))
        if per.any():
            base = rng.uniform(lo, top, (count // 4, n))
            for turns in (-2, -1, 1, 2):
                parts.append(base + turns * np.where(per, hi - lo, 0.0))
            edge = np.tile((lo + hi) / 2, (2, 1))
            edge[:, per] = np.stack([hi[per], lo[per] + 2 * (hi - lo)[per]])
            parts.append(edge)                           # high is low, round the circle
    return np.vstack(parts)


def reference_actions(policy: Policy, problem: Problem, x: np.ndarray) -> np.ndarray:
    """The discrete action a learner applies: the one nearest ``policy(x)``."""
    return nearest_action(policy(x), np.asarray(problem.actions))


def _assert_close(got: np.ndarray, want: np.ndarray, tol: float, what: str) -> None:
    err = np.abs(np.asarray(got, dtype=float) - want)
    assert np.all(err <= tol), f"{what}: largest error {err.max():.3g} > {tol:.3g}"


# -- the registry ------------------------------------------------------------------------

def test_every_registered_kind_has_a_case() -> None:
    own = {kind: cls for kind, cls in registered_kinds().items()
           if cls.__module__.startswith("lqrl.")}          # not kinds other tests define
    assert set(own) == set(BUILDERS)
    for kind, cls in own.items():
        assert cls.kind == kind


# -- compiled steps ----------------------------------------------------------------------

def _plant(problem: Problem) -> LinearPlant:
    return LinearPlant(problem.system, problem.state_low, problem.state_high,
                       problem.input_low, problem.input_high)


@pytest.mark.parametrize(("kind", "pname"), CASES)
def test_compiled_steps_act_as_the_policy(problems, policies, kind, pname) -> None:
    problem, policy = problems[pname], policies[kind, pname]
    plant = _plant(problem)
    actions = np.asarray(problem.actions, dtype=float)
    stepper = make_stepper(plant, policy, policy.grid, actions, problem.input_low,
                           problem.input_high)
    x0 = states(problem, seed=1, count=1, inside=True)[0]
    plant.reset(x0)
    count = 300
    rng = np.random.default_rng(3)
    explore = rng.uniform(size=count) < 0.2              # some steps explore, as a run's
    random_actions = rng.integers(0, len(actions), count)
    x_last, seg = stepper(policy, x0, explore, random_actions)
    want = np.where(explore, random_actions, reference_actions(policy, problem, seg.x))
    np.testing.assert_array_equal(seg.a, want)
    np.testing.assert_array_equal(x_last, seg.x_next[-1])
    if policy.compiled() is None:
        assert isinstance(stepper, PythonSteps)
        return
    assert isinstance(stepper, CompiledSteps)
    # the transitions' features and the policy's action at x', on states anywhere
    x = states(problem, seed=2)
    xn = states(problem, seed=3)[:len(x)]
    phi, phi_next, a_next = stepper.features(policy, x, xn)
    _assert_close(phi, policy.grid(x), 64 * EPS * policy.grid.ndim, "phi(x)")
    _assert_close(phi_next, policy.grid(xn), 64 * EPS * policy.grid.ndim, "phi(x')")
    np.testing.assert_array_equal(a_next, reference_actions(policy, problem, xn))


# -- compiled scoring --------------------------------------------------------------------

def _python_returns(problem: Problem, policies: list[Policy], x0: np.ndarray,
                    steps: int) -> np.ndarray:
    """Discounted returns of ``policy(x)`` on ``x' = A x + B u`` (clipped, periodic
    states wrapped), one policy after the other."""
    per = np.array(problem.periodic)
    lo, hi = problem.state_low, problem.state_high
    out = np.zeros((len(policies), len(x0)))
    for s, pol in enumerate(policies):
        x, disc = x0.copy(), 1.0
        for _ in range(steps):
            u = problem.saturate_input(pol(x))
            out[s] += disc * np.asarray(problem.reward(x, u))
            xn = x @ problem.A.T + u @ problem.B.T
            wrapped = lo + np.mod(xn - lo, hi - lo)
            x = np.where(per, np.where(wrapped >= hi, lo, wrapped), np.clip(xn, lo, hi))
            disc *= problem.gamma
    return out


@pytest.mark.parametrize("steps", [1, 25])
@pytest.mark.parametrize(("kind", "pname"), CASES)
def test_compiled_scoring_returns_the_policys(problems, policies, kind, pname,
                                              steps) -> None:
    problem, policy = problems[pname], policies[kind, pname]
    rng = np.random.default_rng(5)
    snapshots = [policy, policy.with_parameters(-policy.parameters),
                 policy.with_parameters(rng.permutation(policy.parameters, axis=-1))]
    params = np.stack([p.parameters for p in snapshots])
    x0 = states(problem, seed=4, count=300, inside=True)
    dynamics = LinearDynamics(problem.A, problem.B, problem.state_low, problem.state_high)
    got = compiled_returns(problem, policy, params, np.asarray(problem.actions), x0, steps,
                           dynamics, np.array(problem.periodic))
    want = _python_returns(problem, snapshots, x0, steps)
    if policy.compiled() is None:
        assert got is None                   # declined: learning_curve takes the numpy path
        times = np.arange(len(snapshots), dtype=float)
        result = lqrl.LearningResult(kind, times, params, policy.grid,
                                     np.asarray(problem.actions), problem.input_low,
                                     problem.input_high, 0, 0.0, 0, 0,
                                     lqrl.LSPIConfig(sizes=SIZES[pname]), policy)
        scores = lqrl.learning_curve(problem, result, x0=x0, tol=_tol_for(problem, steps))[1]
        np.testing.assert_allclose(scores, want.mean(axis=1), rtol=1e-9)
        return
    assert got is not None
    # a return sums `steps` rewards of size up to reward_bound; each is rounding-close
    bound = steps * problem.reward_bound() * 1e3 * EPS
    _assert_close(got, want, max(bound, 1e-9 * float(np.max(np.abs(want)))), "returns")


def _tol_for(problem: Problem, steps: int) -> float:
    """The truncation tolerance whose horizon is ``steps`` (so both sides sum as many)."""
    bound = problem.reward_bound() / (1 - problem.gamma)
    return float(bound * problem.gamma ** steps * (1 + 1e-9))


# -- exports -----------------------------------------------------------------------------

def _call_c(lib: ctypes.CDLL, x: np.ndarray, ninputs: int) -> np.ndarray:
    f = lib.lqrl_policy
    f.restype = None
    ptr = ctypes.POINTER(ctypes.c_double)
    f.argtypes = [ptr, ptr]
    x = np.ascontiguousarray(x, dtype=float)
    u = np.empty((x.shape[0], ninputs))
    for i in range(x.shape[0]):
        f(x[i].ctypes.data_as(ptr), u[i].ctypes.data_as(ptr))
    return u


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
@pytest.mark.parametrize(("kind", "pname"), CASES)
def test_c_export_is_the_policy(tmp_path: Path, problems, policies, kind, pname) -> None:
    problem, policy = problems[pname], policies[kind, pname]
    src, _ = export_policy(policy, "c", tmp_path / "c", problem=problem)
    lib = tmp_path / "policy.so"
    done = subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                           "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    x = states(problem, seed=6)
    want = policy(x)
    _assert_close(_call_c(ctypes.CDLL(str(lib)), x, problem.ninputs), want,
                  tolerance(policy, problem, x), "C export")


@pytest.mark.parametrize(("kind", "pname"), CASES)
def test_casadi_export_is_the_policy(tmp_path: Path, problems, policies, kind, pname) -> None:
    import casadi

    problem, policy = problems[pname], policies[kind, pname]
    path, _ = export_policy(policy, "casadi", tmp_path / "p.casadi", problem=problem)
    fn = casadi.Function.load(str(path))
    x = states(problem, seed=7)
    got = np.array(fn.map(len(x))(x.T)).T
    _assert_close(got, policy(x), tolerance(policy, problem, x), "CasADi export")


@pytest.fixture(scope="module")
def controller_fmus(tmp_path_factory: pytest.TempPathFactory, problems, policies
                    ) -> dict[tuple[str, str], Path]:
    if shutil.which("cmake") is None or shutil.which("cc") is None:
        pytest.skip("the FMU export needs CMake and a C compiler")
    root = tmp_path_factory.mktemp("kind_fmus")
    return {case: export_policy(policies[case], "fmu", root / f"{case[0]}_{case[1]}.fmu",
                                problem=problems[case[1]])[0] for case in CASES}


def _step_fmu(path: Path, unzip: Path, x: np.ndarray, dt: float) -> np.ndarray:
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    fmu: Any = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path), str(unzip)),
                         modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        got = np.empty((len(x), len(outs)))
        for k, xk in enumerate(x):
            fmu.setReal(ins, list(xk))
            fmu.doStep(k * dt, dt)
            got[k] = fmu.getReal(outs)
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return got


@pytest.mark.parametrize(("kind", "pname"), CASES)
def test_controller_fmu_is_the_policy(tmp_path: Path, controller_fmus, problems, policies,
                                      kind, pname) -> None:
    problem, policy = problems[pname], policies[kind, pname]
    x = states(problem, seed=8, count=300)
    got = _step_fmu(controller_fmus[kind, pname], tmp_path / "unzip", x, problem.dt)
    _assert_close(got, policy(x), tolerance(policy, problem, x), "controller FMU")


# -- the pieces ----------------------------------------------------------------------------

def test_a_subclass_changing_the_inputs_has_no_pieces_and_is_not_exported(
        tmp_path: Path, problems, policies) -> None:
    """Inherited pieces would describe the parent's inputs: exports must refuse it."""
    parent = policies["monotone-rbf", "box"]

    class Halved(MonotoneRBFPolicy):
        def __call__(self, x: np.ndarray) -> np.ndarray:
            return super().__call__(x) / 2

    child = Halved(parent.grid, parent.params, parent.input_low, parent.input_high,
                   parent.actions)
    assert parent.pieces() is not None and child.pieces() is None
    assert child.compiled() is None
    with pytest.raises(lqrl.InvalidParameterError, match=r"policy: expected an lqrl policy "
                       r"that declares its evaluation.*Halved"):
        export_policy(child, "c", tmp_path / "c")


def test_pieces_outside_the_supported_combinations_are_refused(policies) -> None:
    from lqrl.policies.pieces import PolicyPieces

    tab = policies["tabulated", "box"].pieces()
    assert tab is not None
    with pytest.raises(lqrl.InvalidParameterError, match=r"pieces: expected features and "
                       r"output among .*'table', 'argmax'"):
        PolicyPieces("table", tab.grid, tab.params, "argmax", tab.actions, tab.input_low,
                     tab.input_high)
    with pytest.raises(lqrl.InvalidParameterError, match=r"gain: expected None for "
                       r"tabulated features"):
        PolicyPieces("table", tab.grid, tab.params, "saturate", tab.actions, tab.input_low,
                     tab.input_high, np.zeros((2, 3)))
    greedy = policies["greedy-q", "box"].pieces()
    assert greedy is not None
    with pytest.raises(lqrl.InvalidParameterError, match=r"actions: expected 6 discrete "
                       r"actions \(one per row of params\)"):
        PolicyPieces("rbf", greedy.grid, greedy.params, "argmax", greedy.actions[:2],
                     greedy.input_low, greedy.input_high)
