"""What a run records and an export reads back: the problem actually run, and one
identity per policy."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

import lqrl
from lqrl.export import export_policy, policy_hash, read_policy
from lqrl.learning.basis import RBFGrid
from lqrl.problems.problem import ProblemRecord
from lqrl.training import TrainConfig, run_experiment, write_run


def _custom_problem() -> lqrl.Problem:
    """A problem that is no registry problem: box [-1, 1] x [-2, 2], own units."""
    sys = control.ss([[1.0, 0.01], [0.0, 0.98]], [[0.0], [0.02]], np.eye(2), np.zeros((2, 1)),
                     0.01, states=["position", "speed"], inputs=["force"])
    return lqrl.Problem(system=sys, Q=np.diag([1.0, 0.1]), R=[[0.01]], gamma=0.95,
                        state_low=[-1.0, -2.0], state_high=[1.0, 2.0], input_low=[-1.0],
                        input_high=[1.0], actions=[-1.0, 0.0, 1.0], name="my_plant",
                        state_units=("m", "m/s"), input_units=("N",))


def test_problem_units_and_record_round_trip() -> None:
    p = _custom_problem()
    rec = p.record()
    assert rec.state_units == ("m", "m/s") and rec.input_units == ("N",)
    assert rec.state_names == ("position", "speed") and rec.dt == 0.01
    assert ProblemRecord.from_dict(json.loads(json.dumps(rec.to_dict()))) == rec
    assert lqrl.dc_motor_problem().state_units == ("rad", "rad/s")
    with pytest.raises(lqrl.InvalidParameterError, match="state_units"):
        lqrl.Problem(system=p.system, Q=p.Q, R=p.R, gamma=p.gamma, state_low=p.state_low,
                     state_high=p.state_high, input_low=p.input_low, input_high=p.input_high,
                     actions=p.actions, state_units=("m",))
    with pytest.raises(lqrl.InvalidParameterError, match=r"problem\.state_names"):
        ProblemRecord.from_dict({**rec.to_dict(), "state_names": ["a"]})


def test_custom_problem_run_records_and_exports_its_own_problem(tmp_path) -> None:
    problem = _custom_problem()
    config = TrainConfig(duration=3.0, seed=1, lspi=lqrl.LSPIConfig(sizes=(3, 3),
                                                                     n_samples=50))
    result = run_experiment(config, problem)
    folder = write_run(result, tmp_path / "run")
    info = json.loads((folder / "run.json").read_text())
    assert info["config"]["problem"] == "my_plant"
    assert info["problem"]["state_low"] == [-1.0, -2.0]
    assert info["problem"]["state_units"] == ["m", "m/s"]
    assert info["problem"]["dt"] == 0.01
    policy, recorded = read_policy(folder)
    assert isinstance(recorded, ProblemRecord) and recorded.name == "my_plant"
    source, header = (p.read_text() for p in export_policy(folder, "c", tmp_path / "c"))
    assert "problem: my_plant" in header
    assert "position [m], speed [m/s]" in header and "force [N]" in header
    low = source.split("lqrl_state_low[LQRL_NSTATES] = {", 1)[1].split("}", 1)[0]
    assert [float(v) for v in low.split(",")] == [-1.0, -2.0]
    assert policy_hash(policy) in header


def test_old_run_json_without_a_problem_record_still_exports(tmp_path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    grid = RBFGrid([-np.pi, -16 * np.pi], [np.pi, 16 * np.pi], (3, 3))
    policy = lqrl.MonotoneRBFPolicy(grid, np.zeros((1, 9)), [-10.0], [10.0])
    lqrl.save_policy(policy, run / "policy.npz")
    (run / "run.json").write_text(json.dumps({"config": {"problem": "dc_motor"}}))
    header = export_policy(run, "c", tmp_path / "c")[1].read_text()
    assert "problem: dc_motor" in header and "angle [rad], velocity [rad/s]" in header


def test_policy_identity_covers_the_input_bounds() -> None:
    grid = RBFGrid([-1.0, -1.0], [1.0, 1.0], (3, 3))
    params = np.linspace(-1, 1, 9)[None, :]
    a = lqrl.MonotoneRBFPolicy(grid, params, [-1.0], [1.0])
    b = lqrl.MonotoneRBFPolicy(grid, params, [-0.5], [0.5])
    assert a.parameter_hash() != b.parameter_hash()
    assert a.parameter_hash() == policy_hash(a)
    assert b.parameter_hash() == policy_hash(b)
    assert a.parameter_hash() == a.with_parameters(params.copy()).parameter_hash()
    assert a.parameter_hash()[:12] in a.describe()


def test_policy_parameters_are_read_only() -> None:
    grid = RBFGrid([-1.0, -1.0], [1.0, 1.0], (3, 3))
    given = np.linspace(-1, 1, 9)[None, :]
    policy = lqrl.MonotoneRBFPolicy(grid, given, [-1.0], [1.0], actions=[[-1.0], [0.0], [1.0]])
    before = policy(np.array([0.3, -0.2]))
    act = policy.act(np.array([0.3, -0.2]))
    policy.compiled()
    with pytest.raises(ValueError, match="read-only"):
        policy.params[:] = 10.0
    with pytest.raises(ValueError, match="read-only"):
        policy.parameters[0, 0] = 10.0
    with pytest.raises(AttributeError):
        policy.params = np.full((1, 9), 10.0)
    given[:] = 10.0                       # the caller's array is not the policy's
    np.testing.assert_array_equal(policy(np.array([0.3, -0.2])), before)
    assert policy.act(np.array([0.3, -0.2])) == act
    assert policy.compiled().params is not policy.params
    greedy = lqrl.GreedyQPolicy(lqrl.learning.basis.StateActionBasis(grid, [[-1.0], [1.0]]),
                                np.zeros(18))
    with pytest.raises(ValueError, match="read-only"):
        greedy.theta[0, 0] = 1.0


def test_linear_spec_is_the_linear_model_and_problem_spec_the_own_plant() -> None:
    from lqrl.plants.linear import LinearPlant
    from lqrl.plants.nonlinear import NonlinearPlant
    from lqrl.plants.spec import make_plant, other_plant, same_plant

    pendulum = lqrl.get_problem("pendulum_swingup")
    x0 = np.array([0.5, 0.0])
    own, linear = make_plant("problem", pendulum), make_plant("linear", pendulum)
    try:
        own.reset(x0)
        linear.reset(x0)
        x_own, x_lin = own.step(np.zeros(1)), linear.step(np.zeros(1))
    finally:
        own.close()
        linear.close()
    np.testing.assert_allclose(x_lin, pendulum.constrain_state(pendulum.A @ x0), atol=1e-12)
    assert abs(x_own[1] - x_lin[1]) > 1e-6          # sin(0.5) is not 0.5: nonlinear
    assert other_plant("problem", pendulum) is None
    plant = other_plant("linear", pendulum)        # another system than its own plant
    assert isinstance(plant, NonlinearPlant)
    plant.close()
    motor = lqrl.dc_motor_problem()
    assert isinstance(make_plant("linear", motor), LinearPlant)
    assert other_plant("linear", motor) is None and same_plant("linear", "problem", motor)
    assert not same_plant("linear", "problem", pendulum)
    assert TrainConfig().plant == "problem"


def test_for_problem_budgets_with_the_overrides() -> None:
    from lqrl.learning.defaults import config_for_problem

    p = lqrl.get_problem("two_inertia")          # 5 x 5 x 5: 375 basis functions, LU solves
    assert config_for_problem(p, time_budget=2.5).sizes == (5, 5, 5)
    # ten times the improvements: the budget must count ten times the solves
    tenfold = config_for_problem(p, time_budget=2.5, k_theta=10)
    assert tenfold.k_theta == 10
    assert tenfold.sizes == config_for_problem(p, time_budget=0.25).sizes != (5, 5, 5)
    # snapshots every 0.05 s instead of 5 s: a hundred times the snapshot memory
    small = config_for_problem(p, memory_budget=8_000_000)
    dense = config_for_problem(p, memory_budget=8_000_000, snapshot_interval=0.05)
    assert np.prod(dense.sizes) < np.prod(small.sizes)


def test_regularization_zero_is_eq_6() -> None:
    config = lqrl.LSPIConfig(sizes=(3, 3), regularization=0.0)
    assert config.regularization == 0.0
    with pytest.raises(lqrl.InvalidParameterError, match="regularization"):
        lqrl.LSPIConfig(regularization=-1e-3)
    result = lqrl.OnlineLSPI(lqrl.dc_motor_problem(), config).learn(3.0, seed=0)
    assert np.all(np.isfinite(result.params)) and np.any(result.params != 0)


def test_registry_problems_carry_their_recommended_grid() -> None:
    from lqrl.learning.defaults import config_for_problem
    from lqrl.problems.registry import PROBLEMS

    for name, entry in PROBLEMS.items():
        assert entry.problem().rbf_sizes == entry.sizes, name
    motor = lqrl.dc_motor_problem()
    assert config_for_problem(motor).sizes == (9, 9)
    custom = _custom_problem()                 # no recommended grid: derived (9 per state)
    assert custom.rbf_sizes is None and config_for_problem(custom).sizes == (9, 9)
    with pytest.raises(lqrl.InvalidParameterError, match="rbf_sizes"):
        lqrl.Problem(system=custom.system, Q=custom.Q, R=custom.R, gamma=0.9,
                     state_low=custom.state_low, state_high=custom.state_high,
                     input_low=custom.input_low, input_high=custom.input_high,
                     actions=custom.actions, rbf_sizes=(3,))


def test_policy_export_calls_the_named_exporter(tmp_path) -> None:
    from lqrl.policies.base import set_exporter

    grid = RBFGrid([-1.0, -1.0], [1.0, 1.0], (3, 3))
    policy = lqrl.MonotoneRBFPolicy(grid, np.zeros((1, 9)), [-1.0], [1.0])
    calls = []
    set_exporter(lambda p, fmt, out, **kw: calls.append((p, fmt, out, kw)) or [])
    try:
        assert policy.export("c", tmp_path / "c", problem=None) == []
    finally:
        set_exporter(None)
    assert calls == [(policy, "c", tmp_path / "c", {"problem": None})]
    files = policy.export("c", tmp_path / "c")     # the default: lqrl.export.export_policy
    assert [p.name for p in files] == ["lqrl_policy.c", "lqrl_policy.h"]


def test_policy_file_format_version(tmp_path) -> None:
    from lqrl.policies.base import FORMAT_VERSION

    grid = RBFGrid([-1.0, -1.0], [1.0, 1.0], (3, 3))
    policy = lqrl.MonotoneRBFPolicy(grid, np.linspace(0, 1, 9)[None, :], [-1.0], [1.0])
    path = lqrl.save_policy(policy, tmp_path / "p.npz")
    with np.load(path) as f:
        assert int(f["format_version"]) == FORMAT_VERSION == 1
        arrays = {k: f[k] for k in f.files if k != "format_version"}
    np.savez(tmp_path / "old.npz", **arrays)               # as written before the key
    old = lqrl.load_policy(tmp_path / "old.npz")
    assert old.parameter_hash() == policy.parameter_hash()
    np.savez(tmp_path / "new.npz", **arrays, format_version=np.array(2))
    with pytest.raises(lqrl.ResultsError, match="format_version"):
        lqrl.load_policy(tmp_path / "new.npz")


def test_a_results_folder_of_the_linear_spec_resumes_with_the_problem_spec() -> None:
    from lqrl.reproduction.config import ReproduceConfig

    old = ReproduceConfig(plant="linear").to_dict()          # the DC motor: the same plant
    assert ReproduceConfig().plant == "problem"
    assert ReproduceConfig().differences(old) == []
    swing = ReproduceConfig.for_problem("pendulum_swingup")
    other = ReproduceConfig.for_problem("pendulum_swingup", plant="linear").to_dict()
    assert any(d.startswith("plant:") for d in swing.differences(other))
