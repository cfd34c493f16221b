"""Scoring on every core (lqrl.evaluation.pool): this process and started workers, each on
its own plant, give the serial scores bit for bit; errors, crashes and interrupts in
either are raised clearly and leave no process or thread behind."""

from __future__ import annotations

import functools
import itertools
import multiprocessing
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.errors import InvalidParameterError, PlantError
from lqrl.evaluation import pool
from lqrl.plants.base import BoxedPlant

#: Initial states (a third of the DC motor's grid) and the truncation tolerance: short
#: trajectories keep the tests quick; the pool does not depend on either.
_EVERY, _TOL = 3, 1.0


class SlowMotor(BoxedPlant):
    """The DC motor's model stepped one state at a time in Python (neither batch nor
    compiled steps), with faults that strike only in one kind of process.

    ``home`` is the id of the process the test runs in; ``fault`` is None, or
    ``(where, what, step)``: at the ``step``-th step since construction in ``where``
    ("home" or "worker") raise a PlantError ("error"), a KeyboardInterrupt
    ("interrupt"), end the process ("exit") or fail to build ("build").
    ``meet`` is a folder through which the home plant waits, at its first reset,
    until a worker's plant has reset (each leaves a file named by its process id).
    """

    def __init__(self, problem: lqrl.Problem, home: int,
                 fault: tuple[str, str, int] | None = None, meet: str | None = None) -> None:
        super().__init__(problem.dt, problem.state_low, problem.state_high, problem.input_low,
                         problem.input_high)
        self._args = (problem, home, fault, meet)
        self._A, self._B = np.asarray(problem.A), np.asarray(problem.B)
        self._where = "home" if os.getpid() == home else "worker"
        self._fault = fault if fault is not None and fault[0] == self._where else None
        self._meet = None if meet is None else Path(meet)
        self._steps, self.resets = 0, 0
        self._x = np.zeros(problem.nstates)
        if self._fault is not None and self._fault[1] == "build":
            raise InvalidParameterError("SlowMotor: expected to be built, got a test fault")

    def factory(self) -> functools.partial[SlowMotor]:
        return functools.partial(SlowMotor, *self._args)

    def reset(self, x0: np.ndarray) -> np.ndarray:
        self._x = self._checked_x0(x0).copy()
        self.resets += 1
        if self._meet is not None:
            if self._where == "worker":
                (self._meet / str(os.getpid())).touch()
            elif self.resets == 1:
                deadline = time.monotonic() + 300.0
                while not any(self._meet.iterdir()):
                    assert time.monotonic() < deadline, "no worker process scored anything"
                    time.sleep(0.05)
        return self._x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        u = self._checked_u(u)
        self._steps += 1
        if self._fault is not None and self._steps == self._fault[2]:
            what = self._fault[1]
            if what == "error":
                raise PlantError(f"SlowMotor: test fault at step {self._steps} in the "
                                 f"{self._where} process")
            if what == "interrupt":
                raise KeyboardInterrupt
            if what == "exit":
                os._exit(3)
        self._x = np.clip(self._A @ self._x + self._B @ u, self._slo, self._shi)
        return self._x.copy()


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    return lqrl.dc_motor_problem()


@pytest.fixture(scope="module")
def run(problem: lqrl.Problem) -> lqrl.LearningResult:
    return lqrl.MonotoneOnlineLSPI(problem, lqrl.LSPIConfig(snapshot_interval=1.0)).learn(
        4.0, seed=3)


def _policies(run: lqrl.LearningResult) -> list[lqrl.Policy]:
    return [run.policy(i) for i in range(len(run.times))]


def _serial(problem: lqrl.Problem, policies: list[lqrl.Policy]) -> np.ndarray:
    plant = SlowMotor(problem, os.getpid())
    return np.array([lqrl.score(problem, p, problem.eval_states[::_EVERY], _TOL, plant=plant)
                     for p in policies])


def _nothing_left() -> None:
    """No worker process and no hand-out thread outlive a call."""
    assert multiprocessing.active_children() == []
    assert not [t for t in threading.enumerate() if t.name == "lqrl-pool-hand-out"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("processes", [1, 2, 3, 5])
def test_score_tasks_cover_every_state_of_every_policy_once(processes: int) -> None:
    for policies, states in itertools.product((1, 2, 7, 21), (1, 4, 45)):
        plan = pool.score_tasks(policies, states, processes)
        covered = np.zeros((policies, states), dtype=int)
        for p, lo, hi in plan:
            assert 0 <= lo < hi <= states
            covered[p, lo:hi] += 1
        assert (covered == 1).all()
        # whole policies first, in order; the last `processes` ones cut in slices
        cut = min(policies, processes)
        whole = [p for p, lo, hi in plan if (lo, hi) == (0, states)]
        assert [p for p, *_ in plan] == sorted(p for p, *_ in plan)
        assert whole[:policies - cut] == list(range(policies - cut))
        assert len(plan) == policies - cut + cut * min(states, 5)


def test_this_process_and_a_worker_score_together_and_give_the_serial_scores(
        problem: lqrl.Problem, run: lqrl.LearningResult, tmp_path: Path) -> None:
    policies = _policies(run)
    serial = _serial(problem, policies)
    # the home plant waits at its first reset for a worker's plant to have reset: both
    # processes score, whichever is faster takes the next task
    plant = SlowMotor(problem, os.getpid(), meet=str(tmp_path))
    pool.prepare_workers()                       # the server the workers fork from
    cpu = pool.worker_cpu_seconds()
    pooled = pool.pooled_scores(problem, plant.factory(), policies,
                                problem.eval_states[::_EVERY], _TOL, 2, plant=plant)
    np.testing.assert_array_equal(pooled, serial)
    assert 0 < plant.resets < len(policies) * len(problem.eval_states[::_EVERY])
    workers = [int(f.name) for f in tmp_path.iterdir()]
    assert len(workers) == 1 and workers[0] != os.getpid()   # one worker was started
    assert pool.worker_cpu_seconds() > cpu                    # and its CPU is counted
    _nothing_left()
    deadline = time.monotonic() + 30.0
    while _alive(workers[0]):                                 # and it has exited
        assert time.monotonic() < deadline, f"worker process {workers[0]} still runs"
        time.sleep(0.05)


@pytest.mark.parametrize("workers, here", [(3, True), (2, False)])
def test_pooled_scores_are_the_serial_ones_for_any_count(problem: lqrl.Problem,
                                                         run: lqrl.LearningResult,
                                                         workers: int, here: bool) -> None:
    policies = _policies(run)
    plant = SlowMotor(problem, os.getpid())
    pooled = pool.pooled_scores(problem, plant.factory(), policies,
                                problem.eval_states[::_EVERY], _TOL, workers,
                                plant=plant if here else None)
    np.testing.assert_array_equal(pooled, _serial(problem, policies))
    assert (plant.resets > 0) == here
    _nothing_left()


def test_learning_curve_on_workers_is_the_serial_one_with_a_progress_bar(
        problem: lqrl.Problem, run: lqrl.LearningResult, capsys) -> None:
    plant = SlowMotor(problem, os.getpid())
    x0 = problem.eval_states[::_EVERY]
    serial = lqrl.learning_curve(problem, run, x0=x0, tol=_TOL, plant=plant)
    capsys.readouterr()
    pooled = lqrl.learning_curve(problem, run, x0=x0, tol=_TOL, plant=plant, workers=2,
                                 progress=True)
    np.testing.assert_array_equal(pooled[0], serial[0])
    np.testing.assert_array_equal(pooled[1], serial[1])
    err = capsys.readouterr().err
    assert "scoring on the plant" in err and f"{len(run.times)}/{len(run.times)}" in err
    _nothing_left()


@pytest.mark.parametrize("fault, error, match", [
    (("worker", "error", 40), PlantError, "test fault at step 40 in the worker process"),
    (("worker", "build", 0), InvalidParameterError, "SlowMotor: expected to be built"),
    (("worker", "exit", 40), PlantError, "scoring on the plant: a worker process stopped "
                                         "abruptly"),
])
def test_a_failing_worker_is_raised_here_and_the_workers_stop(
        problem: lqrl.Problem, run: lqrl.LearningResult, fault, error, match) -> None:
    plant = SlowMotor(problem, os.getpid(), fault=fault)
    with pytest.raises(error, match=match):                 # every task on the workers
        pool.pooled_scores(problem, plant.factory(), _policies(run),
                           problem.eval_states[::_EVERY], _TOL, 2)
    _nothing_left()


@pytest.mark.parametrize("what, error", [("error", PlantError),
                                         ("interrupt", KeyboardInterrupt)])
def test_an_error_or_interrupt_here_stops_the_workers(problem: lqrl.Problem,
                                                       run: lqrl.LearningResult, what: str,
                                                       error: type[BaseException]) -> None:
    plant = SlowMotor(problem, os.getpid(), fault=("home", what, 30))
    with pytest.raises(error):
        pool.pooled_scores(problem, plant.factory(), _policies(run),
                           problem.eval_states[::_EVERY], _TOL, 2, plant=plant)
    _nothing_left()


def test_pooled_transitions_here_and_on_a_worker_are_the_plant_s_steps(
        problem: lqrl.Problem) -> None:
    plant = SlowMotor(problem, os.getpid())
    rng = np.random.default_rng(4)
    x = rng.uniform(problem.state_low, problem.state_high, (37, problem.nstates))
    levels = np.array([[-10.0], [0.0], [10.0]])
    serial = np.empty((len(x), len(levels), problem.nstates))
    for r, row in enumerate(x):
        for lv, u in enumerate(levels):
            plant.reset(row)
            serial[r, lv] = plant.step(u)
    table = np.full_like(serial, np.nan)
    starts: list[int] = []

    def done(start: int, nxt: np.ndarray) -> None:
        starts.append(start)
        table[start:start + len(nxt)] = nxt

    pool.pooled_transitions(problem, plant.factory(), x, levels, 2, 5, done, plant)
    assert sorted(starts) == list(range(0, 37, 5))            # each task once
    np.testing.assert_array_equal(table, serial)
    _nothing_left()


def test_nothing_to_score_starts_no_process(problem: lqrl.Problem) -> None:
    plant = SlowMotor(problem, os.getpid())
    cpu = pool.worker_cpu_seconds()
    scores = pool.pooled_scores(problem, plant.factory(), [], problem.eval_states, _TOL, 2,
                                plant=plant)
    assert scores.shape == (0,) and plant.resets == 0
    assert pool.worker_cpu_seconds() == cpu
    _nothing_left()
