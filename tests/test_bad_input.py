"""Bad input gets a clear error from lqrl's hierarchy naming the parameter, the
expected and the received value."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import control
import numpy as np
import pytest

import lqrl
from lqrl import (
    GreedyQPolicy,
    LinearPlant,
    LSPIConfig,
    MonotoneOnlineLSPI,
    MonotoneRBFPolicy,
    OnlineLSPI,
    Problem,
)
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.lstdq import LSTDQ
from lqrl.learning.monotone_fit import MonotonePolicyFit
from lqrl.problems.dc_motor import DCMotorParameters
from lqrl.training import TrainConfig

DT = 0.005
A = np.array([[1.0, 0.0049], [0.0, 0.954]])
B = np.array([[0.0021], [0.8505]])


def _sys(dt: Any = DT, a: np.ndarray = A, b: np.ndarray = B) -> control.StateSpace:
    return control.ss(a, b, np.eye(a.shape[0]), np.zeros((a.shape[0], b.shape[1])), dt)


def _problem(**over: Any) -> Problem:
    kw: dict[str, Any] = dict(system=_sys(), Q=np.diag([5.0, 0.01]), R=[[0.01]], gamma=0.95,
                              state_low=[-np.pi, -50.0], state_high=[np.pi, 50.0],
                              input_low=[-10.0], input_high=[10.0], actions=[-10.0, 0.0, 10.0])
    kw.update(over)
    return Problem(**kw)


def _grid(**over: Any) -> RBFGrid:
    kw: dict[str, Any] = dict(low=[-1.0, -1.0], high=[1.0, 1.0], sizes=(3, 3))
    kw.update(over)
    return RBFGrid(**kw)


def _offline(**over: Any) -> Any:
    rng = np.random.default_rng(0)
    basis = StateActionBasis(_grid(), np.array([[-1.0], [1.0]]))
    kw: dict[str, Any] = dict(x=rng.uniform(-1, 1, (20, 2)), u=np.ones(20), r=np.zeros(20),
                              x_next=rng.uniform(-1, 1, (20, 2)))
    kw.update(over)
    return lqrl.learning.lstdq.offline_lspi(basis, 0.9, **kw)


P = lqrl.dc_motor_problem()
G = _grid()
SAMPLES = np.random.default_rng(1).uniform(-1, 1, (20, 2))

_UNSTABILISABLE = dict(system=_sys(a=np.diag([2.0, 0.5]), b=np.array([[0.0], [1.0]])),
                       Q=np.eye(2), R=np.eye(1), gamma=0.9)

CASES: list[tuple[str, Callable[[], Any], str]] = [
    # Problem: shapes, bounds, gamma, time domain, actions
    ("Q-shape", lambda: _problem(Q=np.eye(3)), "Q"),
    ("Q-not-symmetric", lambda: _problem(Q=[[1.0, 1.0], [0.0, 1.0]]), "Q"),
    ("R-shape", lambda: _problem(R=np.eye(2)), "R"),
    ("R-not-positive", lambda: _problem(R=[[0.0]]), "R"),
    ("state-bounds-inverted", lambda: _problem(state_low=[1.0, -1.0], state_high=[-1.0, 1.0]),
     "state bounds"),
    ("state-bounds-equal", lambda: _problem(state_low=[0.0, 0.0], state_high=[0.0, 1.0]),
     "state bounds"),
    ("state-bounds-size", lambda: _problem(state_low=[-1.0], state_high=[1.0]), "state_low"),
    ("input-bounds-inverted", lambda: _problem(input_low=[10.0], input_high=[-10.0]),
     "input bounds"),
    ("gamma-one", lambda: _problem(gamma=1.0), "gamma"),
    ("gamma-negative", lambda: _problem(gamma=-0.1), "gamma"),
    ("gamma-large", lambda: _problem(gamma=1.5), "gamma"),
    ("gamma-nan", lambda: _problem(gamma=float("nan")), "gamma"),
    ("gamma-text", lambda: _problem(gamma="high"), "gamma"),
    ("continuous-system", lambda: _problem(system=_sys(dt=0)), "system"),
    ("unspecified-dt", lambda: _problem(system=_sys(dt=True)), "system"),
    ("not-statespace", lambda: _problem(system=control.tf([1], [1, 1], DT)), "system"),
    ("action-outside-input-bounds", lambda: _problem(actions=[-10.0, 0.0, 12.0]), "actions"),
    ("duplicate-actions", lambda: _problem(actions=[-10.0, 0.0, 0.0]), "actions"),
    ("single-action", lambda: _problem(actions=[0.0]), "actions"),
    ("eval-states-shape", lambda: _problem(eval_states=np.zeros((4, 3))), "eval_states"),
    ("eval-states-outside", lambda: _problem(eval_states=[[0.0, 99.0]]), "eval_states"),
    # DC motor
    ("motor-negative-inertia", lambda: DCMotorParameters(J=-1.0), "J"),
    ("motor-zero-resistance", lambda: DCMotorParameters(R=0.0), "R"),
    ("motor-dt-zero", lambda: lqrl.problems.dc_motor.dc_motor_system(dt=0.0), "dt"),
    ("motor-gamma", lambda: lqrl.dc_motor_problem(gamma=1.0), "gamma"),
    ("motor-actions", lambda: lqrl.dc_motor_problem(actions=(-20.0, 0.0, 10.0)), "actions"),
    # LQR
    ("lqr-gamma", lambda: lqrl.discounted_lqr(P, gamma=1.0), "gamma"),
    ("lqr-gamma-negative", lambda: lqrl.discounted_lqr(P, gamma=-0.5), "gamma"),
    ("sign-rtol", lambda: lqrl.monotonicity_from_gain([[1.0, 2.0]], rtol=-1.0), "rtol"),
    # RBF grids and bases
    ("grid-size-one", lambda: _grid(sizes=(1, 9)), "sizes"),
    ("grid-size-zero", lambda: _grid(sizes=(0, 9)), "sizes"),
    ("grid-size-float", lambda: _grid(sizes=(2.5, 3)), "sizes"),
    ("grid-sizes-count", lambda: _grid(sizes=(9,)), "sizes"),
    ("grid-bounds-inverted", lambda: _grid(low=[1.0, -1.0], high=[-1.0, 1.0]), "bounds"),
    ("grid-widths-negative", lambda: _grid(widths=[0.5, -0.5]), "widths"),
    ("grid-widths-shape", lambda: _grid(widths=[0.5]), "widths"),
    ("grid-eval-shape", lambda: G(np.zeros((4, 3))), "x"),
    ("basis-actions-shape", lambda: StateActionBasis(G, np.zeros((2, 2, 2))), "actions"),
    # Monotonicity directions and constraints
    ("delta-two", lambda: lqrl.policies.monotonicity_constraints((3, 3), [2, -1]), "delta"),
    ("delta-half", lambda: lqrl.policies.monotonicity_constraints((3, 3), [0.5, -1]), "delta"),
    ("delta-shape", lambda: lqrl.policies.monotonicity_constraints((3, 3), [1, -1, 1]), "delta"),
    ("count-delta", lambda: lqrl.policies.constraint_count((3, 3), [[-1, 3]]), "delta"),
    # QP fit
    ("fit-solver", lambda: MonotonePolicyFit(G, [[-1, -1]], SAMPLES, solver="nope"), "solver"),
    ("fit-samples-few", lambda: MonotonePolicyFit(G, [[-1, -1]], SAMPLES[:5]), "samples"),
    ("fit-samples-dim", lambda: MonotonePolicyFit(G, [[-1, -1]], np.zeros((20, 3))),
     "samples"),
    ("fit-delta", lambda: MonotonePolicyFit(G, [[-1, 5]], SAMPLES), "delta"),
    # Learner configuration
    ("k-theta-zero", lambda: LSPIConfig(k_theta=0), "k_theta"),
    ("k-theta-float", lambda: LSPIConfig(k_theta=1.5), "k_theta"),
    ("config-sizes", lambda: LSPIConfig(sizes=(1, 9)), "sizes"),
    ("config-regularization", lambda: LSPIConfig(regularization=-1e-3), "regularization"),
    ("config-epsilon0", lambda: LSPIConfig(epsilon0=1.5), "epsilon0"),
    ("config-epsilon-final", lambda: LSPIConfig(epsilon_final=-0.1), "epsilon_final"),
    ("config-trial-length", lambda: LSPIConfig(trial_length=0.0), "trial_length"),
    ("config-snapshot", lambda: LSPIConfig(snapshot_interval=-5.0), "snapshot_interval"),
    ("config-n-samples", lambda: LSPIConfig(n_samples=0), "n_samples"),
    ("config-final-time", lambda: LSPIConfig(epsilon_final_time=0.0), "epsilon_final_time"),
    # Learners
    ("learner-problem", lambda: OnlineLSPI("dc motor"), "problem"),  # type: ignore[arg-type]
    ("learner-sizes-dim", lambda: OnlineLSPI(P, LSPIConfig(sizes=(9, 9, 9))), "config.sizes"),
    ("learner-delta-rows", lambda: MonotoneOnlineLSPI(P, delta_mon=[[-1, -1], [1, 1]]),
     "delta_mon"),
    ("learner-delta-entry", lambda: MonotoneOnlineLSPI(P, delta_mon=[[-2, -1]]), "delta"),
    ("learner-n-samples", lambda: MonotoneOnlineLSPI(P, LSPIConfig(n_samples=50)),
     "config.n_samples"),
    ("learner-plant-dt", lambda: OnlineLSPI(P, plant=LinearPlant(
        _sys(dt=0.01), P.state_low, P.state_high, P.input_low, P.input_high)), "plant"),
    ("learn-short", lambda: OnlineLSPI(P).learn(1.0), "duration"),
    ("learn-negative", lambda: OnlineLSPI(P).learn(-10.0), "duration"),
    # Plants
    ("plant-continuous", lambda: LinearPlant(_sys(dt=0), [-1, -1], [1, 1], [-1], [1]),
     "system"),
    ("plant-bounds", lambda: LinearPlant(_sys(), [1, -1], [-1, 1], [-1], [1]), "state bounds"),
    ("plant-input-bounds", lambda: LinearPlant(_sys(), [-1, -1], [1, 1], [1], [-1]),
     "input bounds"),
    # LSTD-Q and offline LSPI
    ("lstdq-gamma", lambda: LSTDQ(StateActionBasis(G, [[0.0], [1.0]]), 1.2), "gamma"),
    ("lstdq-regularization", lambda: LSTDQ(StateActionBasis(G, [[0.0], [1.0]]), 0.9, -1.0),
     "regularization"),
    ("offline-u-outside", lambda: _offline(u=np.full(20, 0.5)), "u"),
    ("offline-x-shape", lambda: _offline(x=np.zeros((20, 3))), "x"),
    ("offline-x-next-rows", lambda: _offline(x_next=np.zeros((19, 2))), "x_next"),
    ("offline-r-rows", lambda: _offline(r=np.zeros(5)), "r"),
    ("offline-iterations", lambda: _offline(max_iterations=0), "max_iterations"),
    ("offline-tol", lambda: _offline(tol=0.0), "tol"),
    # Evaluation
    ("horizon-tol", lambda: lqrl.horizon(P, tol=0.0), "tol"),
    ("score-x0-shape", lambda: lqrl.score(P, lambda x: x[:, :1], x0=np.zeros((3, 3))), "x0"),
    ("score-tol", lambda: lqrl.score(P, lambda x: x[:, :1], tol=-1.0), "tol"),
    ("rollout-duration", lambda: lqrl.rollout(P, lambda x: x[:, :1], [0.0, 0.0], 0.0),
     "duration"),
    ("rollout-x0", lambda: lqrl.rollout(P, lambda x: x[:, :1], [0.0], 1.0), "x0"),
    # Policies
    ("greedy-theta-size", lambda: GreedyQPolicy(StateActionBasis(G, [[0.0], [1.0]]),
                                                np.zeros(17)), "theta"),
    ("greedy-theta-rows", lambda: GreedyQPolicy(StateActionBasis(G, [[0.0], [1.0]]),
                                                np.zeros((2, 8))), "theta"),
    ("monotone-params-shape", lambda: MonotoneRBFPolicy(G, np.zeros((1, 8)), [-1], [1]),
     "params"),
    ("monotone-input-bounds", lambda: MonotoneRBFPolicy(G, np.zeros((1, 9)), [-1, -1], [1]),
     "input_low"),
    # Found by this suite and fixed in the library (commit 458aac3)
    ("monotone-input-bounds-inverted",
     lambda: MonotoneRBFPolicy(G, np.zeros((1, 9)), [1.0], [-1.0]), "input"),
    ("offline-u-shape", lambda: _offline(u=np.ones((20, 2))), "u"),
    ("fit-targets-shape",
     lambda: MonotonePolicyFit(G, [[-1, -1]], SAMPLES).fit(np.zeros((5, 1)), np.zeros((1, 9))),
     "targets"),
    ("score-policy-output-shape",
     lambda: lqrl.score(P, lambda x: np.zeros((x.shape[0], 3))), "policy"),
    ("learn-seed-negative", lambda: OnlineLSPI(P).learn(2.0, seed=-1), "seed"),
    ("learn-seed-text", lambda: OnlineLSPI(P).learn(2.0, seed="a"), "seed"),  # type: ignore
    ("lqr-no-stabilising-solution", lambda: lqrl.discounted_lqr(Problem(
        **_UNSTABILISABLE, state_low=[-1, -1], state_high=[1, 1], input_low=[-1],
        input_high=[1], actions=[-1, 0, 1])), "system"),
    # Experiment configuration
    ("train-algorithm", lambda: TrainConfig(algorithm="sarsa"), "algorithm"),
    ("train-seed", lambda: TrainConfig(seed=-1), "seed"),
    ("train-duration", lambda: TrainConfig(duration=1.0), "duration"),
    ("train-eval-tol", lambda: TrainConfig(eval_tol=0.0), "eval_tol"),
    ("train-pace", lambda: TrainConfig(pace=-1.0), "pace"),
    # found in review
    ("config-epsilon-bool", lambda: LSPIConfig(epsilon0=True), "epsilon0"),
    ("config-epsilon-final-zero", lambda: LSPIConfig(epsilon_final=0.0), "epsilon_final"),
    ("learn-trial-too-short", lambda: OnlineLSPI(P, LSPIConfig(trial_length=1e-4)).learn(2.0),
     "trial_length"),
    ("learn-snapshot-too-short",
     lambda: OnlineLSPI(P, LSPIConfig(snapshot_interval=1e-4)).learn(2.0), "snapshot_interval"),
    ("delta-bool", lambda: lqrl.policies.monotonicity_constraints((3, 3), [True, False]), "delta"),
    ("score-x0-outside", lambda: lqrl.score(P, lambda x: np.zeros((len(x), 1)), x0=[[10.0, 0.0]]),
     "x0"),
    ("grid-nan-state", lambda: G(np.array([np.nan, 0.0])), "x"),
    ("gain-3d", lambda: lqrl.monotonicity_from_gain(np.ones((1, 2, 2))), "L"),
    # found while documenting the errors
    ("checkpoint-every-tiny", lambda: OnlineLSPI(P).learn(
        2.0, checkpoint=lambda s: None, checkpoint_every=0.001), "checkpoint_every"),
    ("checkpoint-every-missing", lambda: OnlineLSPI(P).learn(2.0, checkpoint=lambda s: None),
     "checkpoint_every"),
    ("duration-too-long-for-memory", lambda: OnlineLSPI(P).learn(1e13), "duration"),
    ("resume-type", lambda: OnlineLSPI(P).learn(2.0, resume="dir"), "resume"),  # type: ignore
    ("callback-not-callable", lambda: OnlineLSPI(P).learn(2.0, callback=3), "callback"),  # type: ignore
    ("train-lspi-type", lambda: TrainConfig(lspi=3), "lspi"),  # type: ignore[arg-type]
    ("system-nan", lambda: _problem(system=control.ss([[np.nan, 0.0], [0.0, 1.0]],
                                                      [[0.0], [1.0]], np.eye(2),
                                                      np.zeros((2, 1)), 0.005)), "system"),
    ("score-nan-policy", lambda: lqrl.score(P, lambda x: np.full((len(x), 1), np.nan)),
     "policy"),
]


ALL_CASES = [pytest.param(c[1], c[2], id=c[0]) for c in CASES]


@pytest.mark.parametrize(("make", "name"), ALL_CASES)
def test_bad_input_is_a_clear_lqrl_error(make: Callable[[], Any], name: str) -> None:
    with pytest.raises(lqrl.LqrlError) as info:
        make()
    exc = info.value
    assert isinstance(exc, lqrl.InvalidParameterError)
    assert isinstance(exc, ValueError)  # callers catching the built-in keep working
    msg = str(exc)
    assert ": expected " in msg, msg
    assert name in msg.split(": expected ", 1)[0], msg  # the parameter leads the message
    assert "got" in msg, msg
    assert len(msg) < 400 and "\n" not in msg, msg


def test_error_names_both_shapes() -> None:
    with pytest.raises(lqrl.InvalidParameterError,
                       match=r"^Q: expected shape \(2, 2\), got shape \(3, 3\)$"):
        _problem(Q=np.eye(3))


def test_error_names_received_gamma() -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"^gamma: expected .*\[0, 1\).*1\.5"):
        _problem(gamma=1.5)


def test_error_names_offending_action() -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=r"actions: .*12.* at index 2"):
        _problem(actions=[-10.0, 0.0, 12.0])
