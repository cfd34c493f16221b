"""Policy exports: C99 source, CasADi function, controller FMU; their provenance and errors.

The reference of every comparison is the Python policy ``policy(x)``; states
are drawn inside the state box and up to three box half-widths outside it
(plus a few 100 half-widths out, where unshifted Gaussians underflow).
"""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import control
import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.export import export_policy, policy_hash
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.optimal.grid import StateGrid
from lqrl.policies import TabulatedPolicy

N_STATES = 10_000
RTOL = 1e-12

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


def three_state_problem() -> lqrl.Problem:
    """A 3-state, 2-input problem with an asymmetric state box."""
    rng = np.random.default_rng(7)
    A = np.eye(3) + 0.01 * rng.normal(size=(3, 3))
    B = 0.01 * rng.normal(size=(3, 2))
    sys = control.ss(A, B, np.eye(3), np.zeros((3, 2)), dt=0.01)
    return lqrl.Problem(sys, np.eye(3), 0.1 * np.eye(2), 0.9,
                        [-1.0, -2.0, 0.5], [2.0, 1.0, 3.0], [-1.0, -4.0], [2.0, 4.0],
                        [[-1.0, 0.0, 2.0], [-4.0, 4.0]], name="three_state")


def make_policies(problem: lqrl.Problem, sizes: tuple[int, ...], seed: int) -> dict:
    """A monotone, a greedy and a tabulated policy with random parameters."""
    rng = np.random.default_rng(seed)
    grid = RBFGrid(problem.state_low, problem.state_high, sizes)
    scale = 2.0 * float(np.max(problem.input_high))
    mono = lqrl.MonotoneRBFPolicy(grid, rng.normal(0.0, scale, (problem.ninputs, grid.size)),
                                  problem.input_low, problem.input_high, problem.actions)
    greedy = lqrl.GreedyQPolicy(StateActionBasis(grid, problem.actions),
                                rng.normal(size=(problem.n_actions, grid.size)))
    table = StateGrid(problem.state_low, problem.state_high, [s + 1 for s in sizes],
                      problem.periodic)
    tab = TabulatedPolicy(table, rng.normal(0.0, scale, (problem.ninputs, table.size)),
                               problem.input_low, problem.input_high, problem.actions)
    return {"monotone": mono, "greedy": greedy, "tabulated": tab}


def sample_states(problem: lqrl.Problem, seed: int, count: int = N_STATES) -> np.ndarray:
    """States inside the box and up to 3 half-widths outside it, and a few far away."""
    rng = np.random.default_rng(seed)
    mid = (problem.state_low + problem.state_high) / 2
    half = (problem.state_high - problem.state_low) / 2
    x = mid + half * rng.uniform(-3.0, 3.0, (count, problem.nstates))
    x[:50] = mid + half * rng.uniform(-100.0, 100.0, (50, problem.nstates))
    return x


CASES = [("dc_motor", "monotone"), ("dc_motor", "greedy"), ("dc_motor", "tabulated"),
         ("three_state", "monotone"), ("three_state", "greedy"), ("three_state", "tabulated")]


@pytest.fixture(scope="session")
def problems() -> dict[str, lqrl.Problem]:
    return {"dc_motor": lqrl.dc_motor_problem(), "three_state": three_state_problem()}


@pytest.fixture(scope="session")
def policies(problems: dict) -> dict:
    return {"dc_motor": make_policies(problems["dc_motor"], (9, 9), 1),
            "three_state": make_policies(problems["three_state"], (4, 5, 3), 2)}


@pytest.fixture(scope="session")
def c_libraries(tmp_path_factory: pytest.TempPathFactory, problems: dict, policies: dict) -> dict:
    """Each case exported to C and compiled, strictly, into a shared library."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    root = tmp_path_factory.mktemp("c_export")
    libs = {}
    for pname, kind in CASES:
        folder = root / f"{pname}_{kind}"
        src, hdr = export_policy(policies[pname][kind], "c", folder, problem=problems[pname])
        lib = folder / "policy.so"
        done = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                               "-O2", "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"],
                              capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        libs[pname, kind] = (ctypes.CDLL(str(lib)), hdr)
    return libs


def call_c(lib: ctypes.CDLL, x: np.ndarray, ninputs: int) -> np.ndarray:
    f = lib.lqrl_policy
    f.restype = None
    f.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    x = np.ascontiguousarray(x, dtype=float)
    u = np.empty((x.shape[0], ninputs))
    ptr = ctypes.POINTER(ctypes.c_double)
    for i in range(x.shape[0]):
        f(x[i].ctypes.data_as(ptr), u[i].ctypes.data_as(ptr))
    return u


def assert_policy_equal(got: np.ndarray, want: np.ndarray, policy) -> None:
    scale = float(np.max(np.abs(getattr(policy, "params", getattr(policy, "theta", 1.0)))))
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale)


@needs_gcc
@pytest.mark.parametrize(("pname", "kind"), CASES)
def test_c_export_equals_policy(c_libraries, problems, policies, pname, kind) -> None:
    problem, policy = problems[pname], policies[pname][kind]
    lib, _ = c_libraries[pname, kind]
    x = sample_states(problem, seed=11)
    assert_policy_equal(call_c(lib, x, problem.ninputs), policy(x), policy)


@needs_gcc
@pytest.mark.parametrize(("pname", "kind"), CASES)
def test_c_header_constants(c_libraries, problems, policies, pname, kind) -> None:
    problem, policy = problems[pname], policies[pname][kind]
    lib, hdr = c_libraries[pname, kind]
    text = hdr.read_text()
    assert re.search(rf"#define LQRL_NSTATES {problem.nstates}\b", text)
    assert re.search(rf"#define LQRL_NINPUTS {problem.ninputs}\b", text)
    for name, want in (("state_low", problem.state_low), ("state_high", problem.state_high),
                       ("input_low", problem.input_low), ("input_high", problem.input_high)):
        got = np.array((ctypes.c_double * want.size).in_dll(lib, f"lqrl_{name}"))
        np.testing.assert_array_equal(got, want)
    assert policy_hash(policy) in text
    assert f"lqrl version: {lqrl.__version__}" in text
    assert f"problem: {pname}" in text


def test_greedy_ties_go_to_the_first_action(tmp_path, problems) -> None:
    """θ = 0: every Q-value ties, so C and CasADi return the first action everywhere."""
    import casadi

    problem = problems["three_state"]
    grid = RBFGrid(problem.state_low, problem.state_high, (3, 3, 3))
    policy = lqrl.GreedyQPolicy(StateActionBasis(grid, problem.actions),
                                np.zeros((problem.n_actions, grid.size)))
    x = sample_states(problem, seed=3, count=200)
    fn = casadi.Function.load(str(export_policy(policy, "casadi", tmp_path / "p.casadi")[0]))
    np.testing.assert_array_equal(np.array(fn.map(len(x))(x.T)).T,
                                  np.tile(problem.actions[0], (len(x), 1)))


@pytest.mark.parametrize(("pname", "kind"), CASES)
def test_casadi_export_equals_policy(tmp_path, problems, policies, pname, kind) -> None:
    import casadi

    problem, policy = problems[pname], policies[pname][kind]
    path, info = export_policy(policy, "casadi", tmp_path / "policy.casadi", problem=problem)
    fn = casadi.Function.load(str(path))
    x = sample_states(problem, seed=5, count=2000)
    assert_policy_equal(np.array(fn.map(len(x))(x.T)).T, policy(x), policy)
    assert policy_hash(policy) in info.read_text()


@pytest.mark.parametrize("pname", ["dc_motor", "three_state"])
def test_casadi_jacobian_matches_finite_differences(tmp_path, problems, policies, pname) -> None:
    """Inside the saturation the monotone policy is smooth: central differences of
    the Python policy agree with CasADi's exact Jacobian."""
    import casadi

    problem, policy = problems[pname], policies[pname]["monotone"]
    fn = casadi.Function.load(str(export_policy(policy, "casadi", tmp_path / "p.casadi")[0]))
    x_sym = casadi.SX.sym("x", problem.nstates)
    jac = casadi.Function("jacobian_x", [x_sym], [casadi.jacobian(fn(x_sym), x_sym)])
    rng = np.random.default_rng(9)
    h = 1e-6 * (problem.state_high - problem.state_low)
    checked = 0
    for x in rng.uniform(problem.state_low, problem.state_high, (200, problem.nstates)):
        margin = np.minimum(policy.raw(x)[0] - problem.input_low,
                            problem.input_high - policy.raw(x)[0])
        if np.min(margin) < 0.05 * np.min(problem.input_high - problem.input_low):
            continue
        fd = np.stack([(policy(x + h[d] * e) - policy(x - h[d] * e)) / (2 * h[d])
                       for d, e in enumerate(np.eye(problem.nstates))], axis=1)
        J = np.array(jac(x))
        np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(J)))
        checked += 1
    assert checked >= 10


FMU_CASES = [("dc_motor", "monotone"), ("three_state", "greedy"), ("dc_motor", "tabulated")]


@pytest.fixture(scope="session")
def controller_fmus(tmp_path_factory, problems, policies) -> dict:
    """Controller FMUs of two cases, built once."""
    if shutil.which("cmake") is None or shutil.which("gcc") is None:
        pytest.skip("CMake or gcc not installed")
    root = tmp_path_factory.mktemp("fmu_export")
    return {case: export_policy(policies[case[0]][case[1]], "fmu",
                                root / f"{case[0]}_{case[1]}.fmu",
                                problem=problems[case[0]])[0]
            for case in FMU_CASES}


@pytest.mark.parametrize("case", FMU_CASES)
def test_controller_fmu_equals_policy(tmp_path, controller_fmus, problems, policies,
                                      case) -> None:
    """Stepped with bare fmpy (set inputs, doStep, get outputs)."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    problem, policy = problems[case[0]], policies[case[0]][case[1]]
    path = controller_fmus[case]
    md = fmpy.read_model_description(str(path))
    ins = [v for v in md.modelVariables if v.causality == "input"]
    outs = [v for v in md.modelVariables if v.causality == "output"]
    unzip = fmpy.extract(str(path), str(tmp_path / "unzip"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        x = sample_states(problem, seed=13, count=1000)
        got = np.empty((len(x), problem.ninputs))
        for k, xk in enumerate(x):
            fmu.setReal([v.valueReference for v in ins], list(xk))
            fmu.doStep(k * problem.dt, problem.dt)
            got[k] = fmu.getReal([v.valueReference for v in outs])
        fmu.terminate()
    finally:
        fmu.freeInstance()
    assert_policy_equal(got, policy(x), policy)
    assert policy_hash(policy) in md.description
    assert lqrl.__version__ in md.description and case[0] in md.description
    if case[0] == "dc_motor":
        assert [v.unit for v in ins] == ["rad", "rad/s"] and [v.unit for v in outs] == ["V"]
        assert [v.name for v in outs] == ["voltage"]
    else:
        assert [v.name for v in ins] == ["x1", "x2", "x3"]
        assert [v.name for v in outs] == ["u1", "u2"]
    with zipfile.ZipFile(path) as zf:
        assert "sources/lqrl_policy.c" in zf.namelist()


def test_policy_hash_tracks_the_parameters(tmp_path, policies) -> None:
    mono = policies["dc_motor"]["monotone"]
    lqrl.save_policy(mono, tmp_path / "p.npz")
    assert policy_hash(lqrl.load_policy(tmp_path / "p.npz")) == policy_hash(mono)
    params = mono.params.copy()
    params[0, 40] = np.nextafter(params[0, 40], np.inf)
    other = lqrl.MonotoneRBFPolicy(mono.grid, params, mono.input_low, mono.input_high)
    assert policy_hash(other) != policy_hash(mono)


def test_cli_export_of_a_train_folder_records_its_problem(tmp_path, policies) -> None:
    run = tmp_path / "run"
    run.mkdir()
    policy = policies["dc_motor"]["monotone"]
    lqrl.save_policy(policy, run / "policy.npz")
    (run / "run.json").write_text(json.dumps({"config": {"problem": "dc_motor"}}))
    assert main(["export", str(run), "--format", "c", "--out", str(tmp_path / "c")]) == 0
    header = (tmp_path / "c" / "lqrl_policy.h").read_text()
    assert "problem: dc_motor" in header and "angle [rad], velocity [rad/s]" in header
    assert policy_hash(policy) in header


def test_corrupt_policy_file(tmp_path, capsys) -> None:
    bad = tmp_path / "policy.npz"
    bad.write_bytes(b"not a policy")
    assert main(["export", str(bad), "--format", "c", "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "lqrl export: error:" in err and "policy.npz" in err
    assert not (tmp_path / "c").exists()


def test_unknown_format(tmp_path, policies) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"format: expected one of .*'pdf'"):
        export_policy(policies["dc_motor"]["monotone"], "pdf", tmp_path / "x")


@pytest.mark.parametrize(("fmt", "name"), [("c", "c"), ("casadi", "p.casadi"),
                                           ("fmu", "p.fmu")])
def test_output_in_a_missing_folder(tmp_path, policies, fmt, name) -> None:
    out = tmp_path / "missing" / name
    with pytest.raises(lqrl.InvalidParameterError, match=r"out: expected a path in an "
                       r"existing folder.*missing"):
        export_policy(policies["dc_motor"]["monotone"], fmt, out)


def test_wrong_suffix_and_names(tmp_path, policies, problems) -> None:
    policy = policies["dc_motor"]["monotone"]
    with pytest.raises(lqrl.InvalidParameterError, match=r"out: expected .*\.casadi"):
        export_policy(policy, "casadi", tmp_path / "p.txt")
    with pytest.raises(lqrl.InvalidParameterError, match=r"state_names: expected 2 variable"):
        export_policy(policy, "c", tmp_path / "c", state_names=["a"])
    with pytest.raises(lqrl.InvalidParameterError, match=r"problem: expected a problem with "
                       r"2 states and 1 inputs"):
        export_policy(policy, "c", tmp_path / "c", problem=problems["three_state"])


def test_not_a_policy(tmp_path) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"policy: expected .*policy\.npz"):
        export_policy(Path(tmp_path / "nothing"), "c", tmp_path / "c")
    with pytest.raises(lqrl.InvalidParameterError, match=r"policy: expected an lqrl policy"):
        export_policy(object(), "c", tmp_path / "c")
