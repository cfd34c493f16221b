"""Run callbacks: every event in every executor, early stops that keep the result so
far, checkpoints that resume to the same result, evaluations equal to lqrl.score,
and bad arguments named."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

import lqrl
from lqrl.io.checkpoint import load_state
from lqrl.learning.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    ImprovementInfo,
    ProgressBarCallback,
    StopTrainingOnNoModelImprovement,
    StopTrainingOnRewardThreshold,
)
from lqrl.learning.executors import Asynchronous
from lqrl.plants.linear import LinearPlant
from lqrl.redesign import LQRRedesign, RedesignConfig
from lqrl.watch.callbacks import EvalCallback, WatcherCallback


def heavier_motor(problem: lqrl.Problem) -> LinearPlant:
    """The DC motor with twice the inertia: a plant that is not the model."""
    J, b, K, R = 2 * 3.24e-5, 3.0e-6, 53.6e-3, 9.50
    cont = control.ss([[0, 1], [0, -(b / J + K**2 / (R * J))]], [[0], [K / (R * J)]],
                      np.eye(2), np.zeros((2, 1)))
    return LinearPlant(control.c2d(cont, problem.dt), problem.state_low, problem.state_high,
                       problem.input_low, problem.input_high)


class Recorder(BaseCallback):
    """Every event with its arguments, in order; stops at ``stop_at`` if given."""

    def __init__(self, name: str = "", log: list | None = None,
                 stop_at: int | None = None) -> None:
        super().__init__()
        self.name, self.stop_at = name, stop_at
        self.log = [] if log is None else log
        self.policies: list[lqrl.Policy] = []

    def on_training_start(self, run):
        self.log.append((self.name, "start", run.n_steps))

    def on_snapshot(self, step, policy):
        self.log.append((self.name, "snapshot", step))
        self.policies.append(policy)
        return step != self.stop_at

    def on_improvement(self, step, info):
        assert isinstance(info, ImprovementInfo)
        self.log.append((self.name, "improvement", step, info.qp_ms))

    def on_checkpoint_possible(self, step, capture):
        self.log.append((self.name, "trial", step))

    def on_training_end(self, result):
        self.log.append((self.name, "end", result))

    def kinds(self, kind: str) -> list:
        return [e[2:] if len(e) > 3 else e[2] for e in self.log if e[1] == kind]


# -- every event, in both executors ------------------------------------------------------
@pytest.mark.parametrize("executor", [None, Asynchronous()], ids=["sync", "async"])
@pytest.mark.parametrize("algorithm", [lqrl.OnlineLSPI, lqrl.MonotoneOnlineLSPI])
def test_a_callback_sees_every_snapshot_and_improvement(problem: lqrl.Problem,
                                                        algorithm: type, executor) -> None:
    rec = Recorder()
    result = algorithm(problem).learn(12.0, seed=3, callback=rec, executor=executor)
    assert rec.log[0] == ("", "start", 2400) and rec.log[-1] == ("", "end", result)
    steps = rec.kinds("snapshot")
    assert steps == [round(t / problem.dt) for t in result.times] == [0, 1000, 2000, 2400]
    np.testing.assert_array_equal(np.stack([p.parameters for p in rec.policies]),
                                  result.params)
    improvements = rec.kinds("improvement")
    assert len(improvements) == result.n_improvements > 0
    qp = [ms for _, ms in improvements]
    if algorithm is lqrl.MonotoneOnlineLSPI:
        assert qp == result.qp_solve_ms.tolist()
    else:
        assert qp == [None] * len(qp)
    trials = rec.kinds("trial")
    if executor is None:       # the paper's loop: improvements at multiples of K_theta
        assert [s for s, _ in improvements] == [100 * (i + 1) for i in range(len(qp))]
        assert trials == list(range(0, 2400, 300))
    else:                      # no checkpoints in an asynchronous run
        assert trials == []
        assert all(0 < s <= 2400 for s, _ in improvements)


def test_a_plain_callable_is_called_as_before(problem: lqrl.Problem) -> None:
    calls: list[tuple[int, int]] = []
    result = lqrl.OnlineLSPI(problem).learn(12.0, seed=0,
                                            callback=lambda k, n: calls.append((k, n)))
    assert calls == [(1000, 2400), (2000, 2400), (2400, 2400)]
    assert result.n_steps == 2400


def test_callback_list_tells_each_in_order_and_all_of_a_stop(problem: lqrl.Problem) -> None:
    log: list = []
    first, second = Recorder("a", log, stop_at=1000), Recorder("b", log)
    result = lqrl.OnlineLSPI(problem).learn(12.0, seed=0, callback=[first, second])
    names = [e[0] for e in log]
    assert names == ["a", "b"] * (len(log) // 2)          # every event: a, then b
    assert [e[1:] for e in log[::2]] == [e[1:] for e in log[1::2]]
    # b saw the snapshot a stopped the run at
    assert [e[2] for e in log if e[:2] == ("b", "snapshot")] == [0, 1000]
    assert result.times.tolist() == [0.0, 5.0]
    assert isinstance(CallbackList([first, print]).callbacks[1], BaseCallback)


# -- early stops -------------------------------------------------------------------------
@pytest.mark.parametrize("algorithm", [lqrl.OnlineLSPI, lqrl.MonotoneOnlineLSPI])
def test_an_early_stop_ends_the_result_at_the_stopping_snapshot(problem: lqrl.Problem,
                                                                algorithm: type) -> None:
    full = algorithm(problem).learn(20.0, seed=4)
    rec = Recorder(stop_at=2000)
    stopped = algorithm(problem).learn(20.0, seed=4, callback=rec)
    assert stopped.times.tolist() == [0.0, 5.0, 10.0]
    assert stopped.n_steps == 2000
    # improvement l + 1 follows transition (l + 1) K_theta (K_theta = 100): 19 before 2000
    assert stopped.n_improvements == 19
    np.testing.assert_array_equal(stopped.params, full.params[:3])   # the same run so far
    assert rec.log[-1] == ("", "end", stopped)
    assert rec.kinds("snapshot") == [0, 1000, 2000]


def test_an_asynchronous_run_stops_at_the_snapshot_too(problem: lqrl.Problem) -> None:
    rec = Recorder(stop_at=1000)
    result = lqrl.OnlineLSPI(problem).learn(20.0, seed=4, callback=rec, asynchronous=True)
    assert result.times.tolist() == [0.0, 5.0]
    assert result.n_steps == 1000
    np.testing.assert_array_equal(result.params[-1], rec.policies[-1].parameters)


def test_stop_on_reward_threshold_stops_at_the_first_good_evaluation(
        problem: lqrl.Problem, lqr_score: float, zero_score: float) -> None:
    # between u = 0 and the saturated LQR, which bounds any policy on this linear model
    threshold = zero_score + 0.9 * (lqr_score - zero_score)
    ev = EvalCallback(stop=StopTrainingOnRewardThreshold(threshold))
    result = lqrl.MonotoneOnlineLSPI(problem).learn(60.0, seed=0, callback=ev)
    assert ev.stopped_at is not None and ev.scores[-1] >= threshold
    assert all(s < threshold for s in ev.scores[:-1])
    assert round(result.times[-1] / problem.dt) == ev.stopped_at == ev.steps[-1]
    assert result.n_steps == ev.stopped_at < 12000
    assert ev.best_score == max(ev.scores) and ev.best_step in ev.steps


def test_stop_on_no_model_improvement() -> None:
    rule = StopTrainingOnNoModelImprovement(2, min_evals=3)   # 3 in a row after the 3rd
    assert not rule.should_stop([-300, -250, -260, -255, -251])   # the 3rd does not count
    assert rule.should_stop([-300, -250, -240, -260, -255, -250])
    assert not rule.should_stop([-300, -250, -240, -260, -255, -239])   # a new best
    assert not StopTrainingOnNoModelImprovement(1, min_delta=5).should_stop([-250, -246])
    assert StopTrainingOnNoModelImprovement(1, min_delta=5).should_stop([-250, -246, -247])
    assert StopTrainingOnNoModelImprovement(0).should_stop([-250, -251])
    assert not StopTrainingOnRewardThreshold(-230).should_stop([-231, -230.5])
    assert StopTrainingOnRewardThreshold(-230).should_stop([-231, -230.0])


def test_no_improvement_stop_in_a_run(problem: lqrl.Problem) -> None:
    rule = StopTrainingOnNoModelImprovement(1)
    ev = EvalCallback(callback_after_eval=rule)
    result = lqrl.OnlineLSPI(problem).learn(120.0, seed=1, callback=ev)
    assert ev.stopped_at == ev.steps[-1] and len(ev.scores) >= 3
    assert max(ev.scores[-2:]) <= max(ev.scores[:-2])        # two evaluations, no new best
    assert not any(rule.should_stop(ev.scores[:i]) for i in range(len(ev.scores)))
    assert result.times[-1] == ev.steps[-1] * problem.dt


def test_sb3_style_stop_on_new_best(problem: lqrl.Problem, lqr_score: float,
                                    zero_score: float) -> None:
    threshold = zero_score + 0.9 * (lqr_score - zero_score)
    a = EvalCallback(callback_on_new_best=StopTrainingOnRewardThreshold(threshold))
    b = EvalCallback(stop=StopTrainingOnRewardThreshold(threshold))
    lqrl.MonotoneOnlineLSPI(problem).learn(60.0, seed=0, callback=a)
    lqrl.MonotoneOnlineLSPI(problem).learn(60.0, seed=0, callback=b)
    assert a.stopped_at == b.stopped_at is not None and a.scores == b.scores


# -- checkpoints -------------------------------------------------------------------------
def test_checkpoint_callback_files_resume_to_the_same_result(problem: lqrl.Problem,
                                                             tmp_path: Path) -> None:
    full = lqrl.OnlineLSPI(problem).learn(40.0, seed=4)
    path = tmp_path / "ck.npz"
    seen: list = []
    ck = CheckpointCallback(path, 15.0, meta={"note": "x"})
    also = CheckpointCallback(seen.append, 15.0)
    again = lqrl.OnlineLSPI(problem).learn(40.0, seed=4, callback=[ck, also])
    np.testing.assert_array_equal(again.params, full.params)    # checkpoints change nothing
    assert ck.saved == also.saved == [3000, 6000]     # first trial starts after 15 and 30 s
    state = load_state(path)                          # replaced each time: the last one
    assert state.next_step == 6000 and state.meta == {"note": "x"}
    resumed = lqrl.OnlineLSPI(problem).learn(40.0, resume=state)
    np.testing.assert_array_equal(resumed.times, full.times)
    np.testing.assert_array_equal(resumed.params, full.params)
    first = lqrl.OnlineLSPI(problem).learn(40.0, resume=seen[0])
    np.testing.assert_array_equal(first.params, full.params)


def test_checkpoint_shorthand_equals_the_callback(problem: lqrl.Problem) -> None:
    a: list = []
    b: list = []
    lqrl.OnlineLSPI(problem).learn(8.0, seed=2, checkpoint=a.append, checkpoint_every=2.0)
    lqrl.OnlineLSPI(problem).learn(8.0, seed=2, callback=CheckpointCallback(b.append, 2.0))
    # the first trial start (every 300 steps) after each multiple of 400 steps
    assert [s.next_step for s in a] == [s.next_step for s in b] == [600, 900, 1200]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.gamma_matrix, y.gamma_matrix)


# -- evaluation --------------------------------------------------------------------------
def test_eval_callback_on_a_plant_records_lqrl_score_there(problem: lqrl.Problem) -> None:
    built: list[LinearPlant] = []

    def factory() -> LinearPlant:
        built.append(heavier_motor(problem))
        return built[-1]

    ev = EvalCallback(factory, every=5.0)
    result = lqrl.MonotoneOnlineLSPI(problem, lqrl.LSPIConfig(snapshot_interval=2.5)).learn(
        12.0, seed=5, callback=ev)
    assert len(built) == 1 and ev.plant is None          # its own instance, closed at the end
    assert ev.steps == [0, 1000, 2000]                    # snapshots at 0, 2.5, 5, ... 12 s
    plant = heavier_motor(problem)
    for step, value in zip(ev.steps, ev.scores):
        policy = result.policy(int(np.flatnonzero(np.round(result.times / problem.dt)
                                                  == step)[0]))
        # to rounding: sums of ~1e4 rewards in another order (compiled / numpy batch)
        assert value == pytest.approx(lqrl.score(problem, policy, plant=plant), rel=1e-12)
    on_model = lqrl.score(problem, result.policy(0))
    assert ev.scores[0] != on_model                        # another system indeed


def test_eval_callback_on_the_model_is_the_learning_curve(problem: lqrl.Problem) -> None:
    ev, spec = EvalCallback(), EvalCallback("linear")
    result = lqrl.OnlineLSPI(problem).learn(12.0, seed=6, callback=[ev, spec])
    times, scores = lqrl.learning_curve(problem, result)
    assert ev.steps == [round(t / problem.dt) for t in times]
    np.testing.assert_allclose(ev.scores, scores, rtol=1e-12, atol=0)
    np.testing.assert_allclose(spec.scores, scores, rtol=1e-12, atol=0)


def test_watcher_callback_reports_live(problem: lqrl.Problem) -> None:
    from lqrl.watch import RunWatcher

    class Log(RunWatcher):
        def __init__(self):
            self.events = []

        def on_start(self, *, dt, references=None, description=""):
            self.events.append(("start", dt, references))

        def on_snapshot(self, step, *, epsilon=None, score=None, score_plant=None):
            self.events.append(("snapshot", step, score, score_plant))

        def on_improvement(self, step, qp_ms):
            self.events.append(("improvement", step))

        def on_end(self):
            self.events.append(("end",))

    log = Log()
    cb = WatcherCallback(log, plant=lambda: heavier_motor(problem))
    result = lqrl.MonotoneOnlineLSPI(problem).learn(10.0, seed=0, callback=cb)
    assert log.events[0][0] == "start" and set(log.events[0][2]) == {"lqr_model",
                                                                      "lqr_plant"}
    assert log.events[-1] == ("end",)
    snaps = [e for e in log.events if e[0] == "snapshot"]
    assert [e[1] for e in snaps] == [0, 1000, 2000]
    assert [e[3] for e in snaps] == cb.plant_eval.scores
    assert len([e for e in log.events if e[0] == "improvement"]) == result.n_improvements


# -- the other learners and run_experiment ------------------------------------------------
def test_redesign_reports_every_snapshot_of_its_result(problem: lqrl.Problem) -> None:
    rec = Recorder()
    cfg = lqrl.LSPIConfig(snapshot_interval=1.0)
    learner = LQRRedesign(problem, cfg, RedesignConfig(correction=True,
                                                                      identification_time=1.5))
    result = learner.learn(4.5, seed=0, callback=rec)
    assert rec.kinds("snapshot") == [round(t / problem.dt) for t in result.times]
    assert rec.kinds("snapshot")[0] == 300                 # after the identification
    assert len(rec.kinds("improvement")) == result.n_improvements
    assert rec.log[0][1] == "start" and rec.log[-1] == ("", "end", result)


def test_run_experiment_takes_callbacks_and_stops(problem: lqrl.Problem,
                                                  tmp_path: Path) -> None:
    rec = Recorder(stop_at=1000)
    res = lqrl.run_experiment(lqrl.TrainConfig(algorithm="online", duration=20.0), problem,
                              callback=rec, checkpoint=tmp_path / "ck.npz",
                              checkpoint_every=2.0, meta={"m": 1})
    assert res.times.tolist() == [0.0, 5.0] and len(res.scores) == 2
    state = load_state(tmp_path / "ck.npz")
    assert state.meta["m"] == 1 and state.meta["config"]["duration"] == 20.0


def test_progress_bar_counts_simulated_seconds(problem: lqrl.Problem) -> None:
    class Bar(ProgressBarCallback):
        def on_training_end(self, result):
            self.final = (self.bar.n, self.bar.total, self.bar.disable)
            super().on_training_end(result)

    shown, quiet = Bar(disable=False), Bar()
    lqrl.OnlineLSPI(problem).learn(12.0, seed=0, callback=[shown, quiet])
    assert shown.final == (12, 12, False) and shown.bar is None
    assert quiet.final[2] is True            # not a terminal: quiet


def test_the_end_is_told_when_a_run_fails(problem: lqrl.Problem) -> None:
    class Boom(Recorder):
        def on_snapshot(self, step, policy):
            super().on_snapshot(step, policy)
            if step == 1000:
                raise RuntimeError("boom")
            return True

    rec = Boom()
    with pytest.raises(RuntimeError, match="boom"):
        lqrl.OnlineLSPI(problem).learn(12.0, seed=0, callback=rec)
    assert rec.log[-1] == ("", "end", None)


# -- bad input, named ---------------------------------------------------------------------
@pytest.mark.parametrize("make, name", [
    (lambda p: lqrl.OnlineLSPI(p).learn(2.0, callback=3), "callback"),
    (lambda p: lqrl.OnlineLSPI(p).learn(2.0, callback=[print, 3]), "callbacks"),
    (lambda p: CallbackList(3), "callbacks"),
    (lambda p: CheckpointCallback(None, 1.0), "checkpoint"),
    (lambda p: CheckpointCallback("", 1.0), "checkpoint"),
    (lambda p: CheckpointCallback(print, 0.0), "checkpoint_every"),
    (lambda p: CheckpointCallback(print, None), "checkpoint_every"),
    (lambda p: lqrl.OnlineLSPI(p).learn(2.0, callback=CheckpointCallback(print, 1e-4)),
     "checkpoint_every"),
    (lambda p: lqrl.OnlineLSPI(p).learn(2.0, asynchronous=True,
                                        callback=[CheckpointCallback(print, 1.0)]),
     "asynchronous"),
    (lambda p: LQRRedesign(p).learn(2.0, callback=CheckpointCallback(print, 1.0)), "callback"),
    (lambda p: EvalCallback(p.plant()), "plant"),
    (lambda p: EvalCallback(3), "plant"),
    (lambda p: EvalCallback(every=-1.0), "every"),
    (lambda p: EvalCallback(tol=0.0), "tol"),
    (lambda p: EvalCallback(stop=3), "stop"),
    (lambda p: lqrl.OnlineLSPI(p).learn(2.0, callback=EvalCallback(lambda: "x")), "plant"),
    (lambda p: lqrl.OnlineLSPI(p).learn(2.0, callback=EvalCallback(
        lambda: LinearPlant(control.c2d(control.ss(-1.0, 1.0, 1.0, 0.0), 0.01),
                            p.state_low[:1], p.state_high[:1], p.input_low,
                            p.input_high))), "plant"),
    (lambda p: StopTrainingOnRewardThreshold(float("nan")), "reward_threshold"),
    (lambda p: StopTrainingOnNoModelImprovement(-1), "max_no_improvement_evals"),
    (lambda p: EvalCallback(callback_after_eval=print), "callback_after_eval"),
    (lambda p: StopTrainingOnNoModelImprovement(1, min_delta=-1.0), "min_delta"),
    (lambda p: WatcherCallback(print), "watcher"),
])
def test_bad_arguments_are_named(problem: lqrl.Problem, make, name: str) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=f"^{name}: expected"):
        make(problem)
