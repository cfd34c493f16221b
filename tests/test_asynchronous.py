"""Asynchronous policy improvement: it learns, and its worker thread always stops."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import lqrl
from lqrl.errors import LqrlError
from lqrl.learning.executors import Asynchronous


def _workers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "lqrl-improvement" and t.is_alive()]


class _FailingPlant:
    """The problem's plant, raising a PlantError at step ``at``."""

    def __init__(self, problem: lqrl.Problem, at: int) -> None:
        self._inner, self._k, self._at = problem.plant(), 0, at
        self.dt = self._inner.dt
        self.state_bounds = self._inner.state_bounds
        self.input_bounds = self._inner.input_bounds

    def reset(self, x0: np.ndarray) -> np.ndarray:
        return self._inner.reset(x0)

    def step(self, u: np.ndarray) -> np.ndarray:
        self._k += 1
        if self._k == self._at:
            raise lqrl.PlantError(f"plant lost at step {self._at}")
        return self._inner.step(u)

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    return lqrl.dc_motor_problem()


def test_asynchronous_run_learns_like_the_synchronous_one(problem: lqrl.Problem) -> None:
    # 100 s simulated at 20x real time. The worker's backlog is bounded (max_lag=0),
    # so on any machine, however loaded, every block of K_theta transitions gives a
    # policy that acts within the next block; only the step at which it first
    # acts depends on thread timing. The monotone learner has converged by 100 s
    # (the paper: ~50 s), so the scores of both modes must agree closely; the
    # original online LSPI has not (its single-run score still moves by several %
    # between snapshots) and is checked below.
    k_theta = lqrl.LSPIConfig().k_theta
    sync = lqrl.MonotoneOnlineLSPI(problem).learn(100.0, seed=3)
    asyn = lqrl.MonotoneOnlineLSPI(problem).learn(
        100.0, seed=3, executor=Asynchronous(pace=20.0, max_lag=0))
    s_sync = lqrl.learning_curve(problem, sync)[1][-1]
    s_async = lqrl.learning_curve(problem, asyn)[1][-1]
    assert abs(s_async - s_sync) <= 0.02 * abs(s_sync), (s_sync, s_async)
    assert asyn.timing is not None and sync.timing is None
    lag = asyn.timing.improvement_lag_steps
    full_blocks = (asyn.n_steps - 1) // k_theta
    assert asyn.timing.merged_blocks == 0
    assert lag.size == asyn.n_improvements == full_blocks
    assert lag.min() >= 0
    assert lag[:-1].max() <= k_theta + 1                # the last acts from the run's end
    assert np.isfinite(asyn.timing.worst_step_latency_ms)
    assert not _workers()


def test_bounded_backlog_is_checked() -> None:
    for bad in (-1, 1.5, True, "1"):
        with pytest.raises(LqrlError, match="max_lag"):
            Asynchronous(max_lag=bad)


def test_asynchronous_online_lspi_learns(problem: lqrl.Problem) -> None:
    res = lqrl.OnlineLSPI(problem).learn(60.0, seed=3, pace=20.0)
    scores = lqrl.learning_curve(problem, res)[1]
    zero = lqrl.score(problem, lambda x: np.zeros((len(x), 1)))
    # from u = -10 everywhere (far worse than u = 0) to better than u = 0. The bound is
    # loose on purpose: an asynchronous run's policies take effect at steps set by
    # thread timing, and single online LSPI runs spread widely anyway (20 seeds: 95 % CI
    # +-39 at 100 s); finals of repeated runs of this one ranged over [-412, -239]
    assert scores[0] < zero
    assert scores[-1] > scores[0] + 0.5 * (zero - scores[0])
    assert max(scores[-3:]) > zero
    assert not _workers()


def test_unpaced_asynchronous_run_keeps_the_sample_stream(problem: lqrl.Problem) -> None:
    # the control loop never waits: it simulates every step, whatever the worker does
    res = lqrl.OnlineLSPI(problem).learn(10.0, seed=1, asynchronous=True)
    assert res.n_steps == 2000
    assert res.times[-1] == pytest.approx(10.0)
    assert 1 <= res.n_improvements <= 19
    assert not _workers()


class _Failing(lqrl.MonotoneOnlineLSPI):
    def improve(self, theta: np.ndarray, policy: lqrl.Policy) -> np.ndarray:
        raise RuntimeError("solver exploded")


def test_worker_error_stops_the_run_and_the_thread(problem: lqrl.Problem) -> None:
    with pytest.raises(LqrlError, match="solver exploded"):
        _Failing(problem).learn(5.0, seed=0, asynchronous=True)
    assert not _workers()


def test_worker_thread_stops_when_the_control_loop_fails(problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.PlantError, match="step 450"):
        lqrl.OnlineLSPI(problem, plant=_FailingPlant(problem, 450)).learn(
            5.0, seed=0, asynchronous=True)
    assert not _workers()


def test_a_worker_failing_to_stop_does_not_replace_the_plant_error(
        problem: lqrl.Problem, monkeypatch: pytest.MonkeyPatch) -> None:
    """The control loop's PlantError, with its partial result, is what the caller gets,
    even when stopping the worker fails too (that failure is noted on it)."""
    from lqrl.learning import asynchronous

    real_close = asynchronous.ImprovementWorker.close

    def close(self, timeout: float = 30.0) -> None:
        real_close(self, timeout)
        raise LqrlError("asynchronous improvement did not stop")

    monkeypatch.setattr(asynchronous.ImprovementWorker, "close", close)
    with pytest.raises(lqrl.PlantError, match="step 300") as info:
        lqrl.OnlineLSPI(problem, plant=_FailingPlant(problem, 300)).learn(
            5.0, seed=0, asynchronous=True)
    partial = info.value.partial_result
    assert partial is not None and partial.n_steps == 299
    assert any("did not stop" in note for note in getattr(info.value, "__notes__", []))
    assert not _workers()


def test_bad_pace_is_refused(problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="pace"):
        lqrl.OnlineLSPI(problem).learn(5.0, pace=0.0)
