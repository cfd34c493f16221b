"""Model exchange with events: state, time and step events, termination requests, and
failing FMI calls inside the integrator, on the end-stop FMU of ``tests/fmus/end_stop``.

The FMU is a mass on a line against a hard stop (``tests/fmus/README.md``):
between events the motion is a parabola, so the reference here is exact and
needs no integrator (:class:`EndStop`: each impact time from the quadratic,
the time event split out of its period). :class:`~lqrl.plants.fmu.FMUPlant`
with ``interface="me"`` integrates it with CVode at its default tolerance;
the compiled learning loop, the compiled transition table and the compiled
scorer must make the Python step's numbers.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import control
import numpy as np
import pytest

import lqrl
from lqrl.errors import InvalidParameterError, PlantError
from lqrl.learning.config import LSPIConfig
from lqrl.learning.stepping import CompiledFMUSteps, PythonSteps
from lqrl.plants.fmu import FMUPlant
from lqrl.plants.fmu_abi import M_EVENTS
from lqrl.plants.fmu_build import build_fmu

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("cc") is None,
                                reason="building the test FMU needs CMake and a C compiler")

FMUS = Path(__file__).parent / "fmus"

#: FMUPlant's default relative tolerance of CVode (absolute: this times the nominal 1).
TOL = 1e-11
#: Allowed difference from the exact trajectory, per state, relative to 1 + |state|.
#: CVode bounds the local error of each internal step by TOL (1 + |y|); every period
#: in which the input jumps, and every event, restarts it at order one with steps of
#: about sqrt(TOL / |a|), so a few hundred steps per second of simulated time are
#: made, and the double integrator carries a velocity error into the position for
#: the rest of the run (impacts scale it by the restitution, at most 1). Over the
#: few simulated seconds here: at most 10^3 steps times a growth of 10, i.e.
#: 10^4 TOL. (Measured on these trajectories: 3e3 TOL in the velocity, 3e2 TOL in
#: the position, at tolerances from 1e-8 to 1e-12 alike.)
BOUND = 1e4 * TOL


class EndStop:
    """The exact, event-driven motion of the end-stop FMU (its equations, in Python).

    ``run`` holds each input for one period, as the plant does; ``impacts``
    counts the impacts. A trajectory is a fair test only where no decision hangs
    on the integration error: ``margin`` is the smallest distance between a
    rebound speed and ``v_min`` (the FMU compares them), ``edge`` the smallest
    time between an impact and the end of a period or of the time event's split
    (the sampled state jumps there).
    """

    def __init__(self, mass: float = 1.0, wall: float = 0.0, restitution: float = 0.8,
                 v_min: float = 1e-3, t_switch: float = 0.0, f_switch: float = 0.0,
                 detection: int = 0) -> None:
        self.mass, self.wall, self.e, self.v_min = mass, wall, restitution, v_min
        self.t_switch, self.f_switch, self.detection = t_switch, f_switch, detection
        self.impacts, self.margin, self.edge = 0, math.inf, math.inf

    def _bounce(self, v: float) -> float:
        """The velocity after an impact at the velocity ``v`` (< 0)."""
        self.impacts += 1
        after = -self.e * v
        self.margin = min(self.margin, abs(after - self.v_min))
        return 0.0 if after < self.v_min else after

    def _first_hit(self, d: float, v: float, a: float) -> float | None:
        """The first s > 0 with d + v s + a s^2 / 2 = 0 (d >= 0: the height above the
        stop), reached moving into the stop; None if there is none."""
        if d == 0.0:
            return -2.0 * v / a if v > 0.0 and a < 0.0 else None
        if a == 0.0:
            return -d / v if v < 0.0 else None
        disc = v * v - 2.0 * a * d
        if disc < 0.0:
            return None
        q = -0.5 * (v + math.copysign(math.sqrt(disc), v))   # the stable pair of roots
        roots = [s for s in (q / (0.5 * a), d / q) if s > 0.0]
        return min(roots) if roots else None

    def _segment(self, x: float, v: float, a: float, span: float) -> tuple[float, float]:
        """``span`` seconds under the acceleration ``a``."""
        t = 0.0
        while True:
            d = x - self.wall
            if d <= 0.0 and v == 0.0 and a <= 0.0:            # resting on the stop
                return x, v
            if self.detection == 1:
                s = None                                        # no state event
            elif d <= 0.0 and v < 0.0:
                s = 0.0                                         # an impact now
            elif d < 0.0:
                s = None                                        # behind the stop, leaving
            else:
                s = self._first_hit(d, v, a)
            if s is not None:
                self.edge = min(self.edge, abs(span - t - s))
            if s is None or t + s > span:
                r = span - t
                x, v = x + v * r + 0.5 * a * r * r, v + a * r
                if self.detection == 1:                         # impacts as step events
                    self.edge = min(self.edge, abs(x - self.wall) / max(abs(v), 1e-300))
                    if x <= self.wall and v < 0.0:
                        x, v = self.wall, self._bounce(v)
                return x, v
            t += s
            x, v = self.wall, self._bounce(-math.sqrt(v * v - 2.0 * a * d))

    def run(self, x0: np.ndarray, us: np.ndarray, dt: float) -> np.ndarray:
        """The states at the ends of the periods, ``x0`` first; the clock adds ``dt``
        period by period, as the plant's does."""
        x, v = (float(s) for s in x0)
        out, t0 = [(x, v)], 0.0
        for u in np.asarray(us, dtype=float).reshape(-1):
            t1 = t0 + dt
            ts, a = self.t_switch, u / self.mass
            extra = self.f_switch / self.mass
            if ts > 0.0 and t0 < ts < t1:                      # the time event inside
                x, v = self._segment(x, v, a, ts - t0)
                x, v = self._segment(x, v, a + extra, t1 - ts)
            else:
                x, v = self._segment(x, v, a + (extra if 0.0 < ts <= t0 else 0.0), dt)
            out.append((x, v))
            t0 = t1
        return np.array(out)


@pytest.fixture(scope="module")
def end_stop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(tmp_path_factory.mktemp("end_stop") / "end_stop.fmu",
                     source=FMUS / "end_stop")


def open_plant(fmu: Path, dt: float, low=(-1.0, -30.0), high=(5.0, 30.0), force=20.0,
               **parameters) -> FMUPlant:
    """The FMU as a model-exchange plant (CVode, default tolerance), boxes wide enough
    not to clip the trajectories checked."""
    return FMUPlant(fmu, dt, np.array(low), np.array(high), np.array([-force]),
                    np.array([force]), input_names="force", state_names=("position", "velocity"),
                    hidden_states=(), interface="me", parameters=parameters)


def trajectory(plant: FMUPlant, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
    return np.array([plant.reset(x0)] + [plant.step(np.array([u])) for u in us])


def events(plant: FMUPlant) -> float:
    """The events the plant's integrator has handled so far (time, state and step)."""
    fmu = plant.compiled_fmu(np.zeros((1, 1)))
    assert fmu is not None
    return float(fmu.memory[M_EVENTS])


def assert_matches(got: np.ndarray, reference: EndStop, want: np.ndarray) -> None:
    assert reference.margin > 1e3 * BOUND, "a rebound too close to v_min to decide"
    assert reference.edge > 1e-6, "an impact too close to the end of a period"
    error = np.abs(got - want) / (1.0 + np.abs(want))
    assert error.max() <= BOUND, f"largest relative error {error.max():.3g} > {BOUND:.3g}"


#: (parameters, x0, inputs, dt): a constant push into the stop until the mass rests on
#: it; inputs switching every 7 periods with a time event inside a period; the same
#: with the impacts found by fmi2CompletedIntegratorStep (step events).
_RNG = np.random.default_rng(5)
_SWITCHING = np.repeat(_RNG.uniform(-10.0, 10.0, 40), 7)[:250]
SCENARIOS = {
    "held": ({"restitution": 0.5, "v_min": 1.5e-3}, (0.3137, 1.0), np.full(200, -5.0), 0.01),
    "switching": ({"restitution": 0.9, "t_switch": 0.8437, "f_switch": -8.0}, (0.5, 0.0),
                  _SWITCHING, 0.01),
    "step-events": ({"restitution": 0.9, "t_switch": 0.8437, "f_switch": -8.0,
                     "detection": 1}, (0.5, 0.0), _SWITCHING, 0.01),
}


def test_the_fmu_follows_the_exact_motion_under_fmpy(end_stop) -> None:
    """The FMU itself, simulated by another importer (fmpy's simulate_fmu, CVode):
    a failure of the plant's checks below is then lqrl's, not the FMU's."""
    fmpy = pytest.importorskip("fmpy")
    parameters = {"restitution": 0.9, "t_switch": 0.8437, "f_switch": -8.0}
    out = fmpy.simulate_fmu(str(end_stop), fmi_type="ModelExchange", stop_time=2.0,
                            output_interval=0.01, relative_tolerance=TOL,
                            start_values={**parameters, "position": 0.5, "velocity": 0.0,
                                          "force": -2.0},
                            output=["position", "velocity", "impacts"])
    reference = EndStop(**parameters)
    want = reference.run(np.array([0.5, 0.0]), np.full(200, -2.0), 0.01)
    # the sample at each output time after any event there
    rows = [np.flatnonzero(np.isclose(out["time"], k * 0.01, rtol=0, atol=1e-12))[-1]
            for k in range(201)]
    got = np.column_stack([out["position"][rows], out["velocity"][rows]])
    assert out["impacts"][-1] == reference.impacts >= 3
    assert_matches(got, reference, want)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_trajectories_follow_the_exact_motion_across_events(end_stop, name) -> None:
    parameters, x0, us, dt = SCENARIOS[name]
    reference = EndStop(**parameters)
    want = reference.run(np.array(x0), us, dt)
    with open_plant(end_stop, dt, **parameters) as plant:
        got = trajectory(plant, np.array(x0), us)
        handled = events(plant)
    assert reference.impacts >= 3, "the check must include impacts"
    assert_matches(got, reference, want)
    assert got[:, 0].min() >= -BOUND                     # never behind the stop (wall 0)
    # every impact is one event, and the time event one more: no event lost or made up
    assert handled == reference.impacts + ("t_switch" in parameters)
    if name == "held":                                   # it came to rest on the stop
        np.testing.assert_array_equal(got[-20:], np.zeros((20, 2)))
    else:                                                # the switch is at 84.37 periods
        without = EndStop(**{**parameters, "t_switch": 0.0}).run(np.array(x0), us, dt)
        assert np.abs(without[85:] - want[85:]).max() > 1e6 * BOUND


@pytest.mark.parametrize("dt, t_switch", [
    (0.1, 0.3),         # the clock's 3 dt is one rounding above 0.3
    (0.01, 0.2),        # 20 dt is one rounding above 0.2
    (0.01, 0.1),        # 10 dt is one rounding below 0.1: handled at the period's end,
                        # at the announced time the FMU compares exactly
])
def test_a_time_event_at_a_period_end(end_stop, dt, t_switch) -> None:
    parameters = {"t_switch": t_switch, "f_switch": -6.0}
    us = np.full(round(t_switch / dt) + 5, 2.0)
    reference = EndStop(**parameters)
    want = reference.run(np.array([1.0, 0.0]), us, dt)
    with open_plant(end_stop, dt, **parameters) as plant:
        got = trajectory(plant, np.array([1.0, 0.0]), us)
        assert events(plant) == 1 + reference.impacts
    assert_matches(got, reference, want)


def test_a_time_event_at_any_period_end(end_stop) -> None:
    """Time events at every multiple of dt over 1.5 s (before the push reaches the box),
    whichever side of it the clock's sum of periods falls: each is handled once, and
    the motion follows it."""
    dt, horizon = 0.01, 150
    us = np.full(horizon + 2, 2.0)
    for k in range(1, horizon + 1):
        parameters = {"t_switch": k * dt, "f_switch": -6.0}
        reference = EndStop(**parameters)
        with open_plant(end_stop, dt, **parameters) as plant:
            got = trajectory(plant, np.array([1.0, 0.0]), us[:k + 2])
            assert events(plant) == 1 + reference.impacts, k
        assert_matches(got, reference, reference.run(np.array([1.0, 0.0]), us[:k + 2], dt))


def test_dopri5_is_refused_for_an_fmu_with_event_indicators(end_stop) -> None:
    with pytest.raises(InvalidParameterError, match=r"integrator.*event indicators"):
        FMUPlant(end_stop, 0.01, np.array([-1.0, -5.0]), np.array([1.0, 5.0]),
                 np.array([-1.0]), np.array([1.0]), input_names="force",
                 state_names=("position", "velocity"), hidden_states=(), interface="me",
                 integrator="dopri5")


# -- a learning problem on the FMU ------------------------------------------------------

DT, WALL = 0.02, -0.5
#: The plant's end stop just below the position box (a state on the stop moving into it
#: is an impact, which the FMU makes at initialisation, so reset would refuse it); a
#: constant push toward it from a time event inside the 6th period of every trial.
PARAMETERS = {"wall": WALL, "restitution": 0.7, "t_switch": 0.11, "f_switch": -2.5}


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    """A double integrator (the FMU without its stop) kept near the origin."""
    system = control.ss([[1.0, DT], [0.0, 1.0]], [[DT * DT / 2.0], [DT]], np.eye(2),
                        np.zeros((2, 1)), DT, states=["position", "velocity"],
                        inputs=["force"])
    eval_states = np.array([(p, v) for p in (-0.4, 0.0, 0.4) for v in (-2.0, -1.0, 0.0, 1.0,
                                                                      2.0)])
    return lqrl.Problem(system=system, Q=np.diag([1.0, 0.1]), R=[[0.01]], gamma=0.95,
                        state_low=[WALL + 0.005, -2.0], state_high=[0.5, 2.0], input_low=[-3.0],
                        input_high=[3.0], actions=[-3.0, 0.0, 3.0], eval_states=eval_states,
                        name="end_stop")


def problem_plant(fmu: Path, problem: lqrl.Problem, **extra) -> FMUPlant:
    return FMUPlant.for_problem(fmu, problem, input_names="force",
                                state_names=("position", "velocity"), hidden_states=(),
                                interface="me", parameters={**PARAMETERS, **extra})


CONFIG = {"sizes": (5, 5), "trial_length": 1.0, "n_samples": 100, "snapshot_interval": 2.0}


#: Impacts as state events (the event indicator) and as step events
#: (fmi2CompletedIntegratorStep).
DETECTION = pytest.mark.parametrize("detection", [0, 1], ids=["state-events", "step-events"])


def test_the_plant_follows_the_plant_protocol(end_stop, problem) -> None:
    from lqrl.plants.checks import plant_violations

    with problem_plant(end_stop, problem) as plant:
        assert plant_violations(plant, rng=0) == []     # every rule the plant breaks


def test_states_in_another_order_than_the_fmus(end_stop, problem) -> None:
    # the plant's (velocity, position) against the FMU's continuous states (position,
    # velocity): clipped values are written back into the right components
    us = np.random.default_rng(1).uniform(-3.0, 3.0, 300)
    with problem_plant(end_stop, problem) as plant, FMUPlant(
            end_stop, DT, problem.state_low[::-1], problem.state_high[::-1],
            problem.input_low, problem.input_high, input_names="force",
            state_names=("velocity", "position"), hidden_states=(), interface="me",
            parameters=PARAMETERS) as swapped:
        straight = trajectory(plant, np.array([0.2, 1.0]), us)
        crossed = trajectory(swapped, np.array([1.0, 0.2]), us)
        assert events(plant) == events(swapped) > 10
    clipped = (straight == problem.state_low) | (straight == problem.state_high)
    assert clipped[:, 0].any() and clipped[:, 1].any()
    np.testing.assert_array_equal(crossed, straight[:, ::-1])


@DETECTION
@pytest.mark.parametrize("variant", [{}, {"policy": "lqr+rbf", "init": "lqr"}, {"hold": 2}],
                         ids=["rbf", "lqr+rbf", "hold-2"])
def test_compiled_learning_run_equals_the_python_loop(end_stop, problem, detection,
                                                      variant) -> None:
    results, handled = [], []
    for compiled in (True, False):
        with problem_plant(end_stop, problem, detection=detection) as plant:
            config = LSPIConfig(compiled=compiled, **CONFIG, **variant)
            learner = lqrl.MonotoneOnlineLSPI(problem, plant=plant, config=config)
            results.append(learner.learn(8.0, seed=3))
            handled.append(events(plant))
            steps = learner.stepper(plant)              # what the run stepped with
            assert isinstance(steps, CompiledFMUSteps if compiled else PythonSteps)
    # 8 trials, each with its time event, and impacts on top
    assert handled[0] == handled[1] >= 8 + 3
    np.testing.assert_array_equal(results[0].params, results[1].params)
    # 400 samples (n_steps counts the decisions, one per hold samples)
    assert results[0].n_steps == results[1].n_steps == 400 // variant.get("hold", 1)


def test_compiled_greedy_learning_run_takes_the_python_steps(end_stop, problem) -> None:
    # Algorithm 1: its compiled and Python loops agree to rounding, not bit for bit, on
    # the problem's linear model too (parameters 2e-11 apart at a scale of 80); on the
    # FMU the same, with the same events
    results, handled = [], []
    for compiled in (True, False):
        with problem_plant(end_stop, problem) as plant:
            learner = lqrl.OnlineLSPI(problem, plant=plant,
                                      config=LSPIConfig(compiled=compiled, **CONFIG))
            results.append(learner.learn(8.0, seed=3))
            handled.append(events(plant))
    assert handled[0] == handled[1] >= 8 + 5
    scale = np.abs(results[1].params).max()
    np.testing.assert_allclose(results[0].params, results[1].params, rtol=0,
                               atol=1e-10 * scale)


@DETECTION
def test_transition_table_is_reset_and_step_per_pair(end_stop, problem, detection) -> None:
    levels = np.array([[-3.0], [0.0], [3.0]])
    near = np.array([[WALL + 0.0093, -0.5], [WALL + 0.0129, -0.7], [WALL + 0.0195, -1.0],
                     [WALL + 0.006, 0.1]])          # some levels hit the stop, some not
    x = np.vstack([near, np.random.default_rng(3).uniform(problem.state_low,
                                                          problem.state_high, (12, 2))])
    with problem_plant(end_stop, problem, detection=detection) as plant:
        assert plant.transition_table_source.startswith("transition table: compiled")
        table = plant.transition_table(x, levels)
        pairs = np.array([[(plant.reset(row), plant.step(u))[1] for u in levels]
                          for row in x])
    np.testing.assert_array_equal(table, pairs)
    hits = np.zeros((len(x), len(levels)), dtype=bool)
    for r, row in enumerate(x):
        for lv, u in enumerate(levels):
            reference = EndStop(**PARAMETERS, detection=detection)
            want = reference.run(row, u, DT)[-1]
            hits[r, lv] = reference.impacts > 0
            assert_matches(table[r, lv], reference, np.clip(want, problem.state_low,
                                                            problem.state_high))
    # an event in a level before the last (the row initialised again after it), and a
    # level without one after another without one (the continuous states restored)
    assert hits[:, :-1].any()
    assert any(not a and not b for a, b in zip(hits[:, :-1].ravel(), hits[:, 1:].ravel()))


def test_transition_table_with_a_time_event_in_every_pair(end_stop, problem) -> None:
    levels = np.array([[-3.0], [3.0]])
    x = np.array([[WALL + 0.01, -0.5], [0.0, 1.0], [0.3, -2.0]])
    with problem_plant(end_stop, problem, t_switch=0.013) as plant:
        table = plant.transition_table(x, levels)
        pairs = np.array([[(plant.reset(row), plant.step(u))[1] for u in levels]
                          for row in x])
    np.testing.assert_array_equal(table, pairs)


@DETECTION
def test_compiled_scores_on_the_plant_equal_the_python_path(end_stop, problem, detection,
                                                            monkeypatch) -> None:
    from lqrl.evaluation import fmu_rollouts

    compiled_runs = []
    rollouts = fmu_rollouts.fmu_returns
    monkeypatch.setattr(fmu_rollouts, "fmu_returns",
                        lambda *a, **k: compiled_runs.append(1) or rollouts(*a, **k))
    with problem_plant(end_stop, problem, detection=detection) as plant:
        result = lqrl.MonotoneOnlineLSPI(problem, plant=plant,
                                         config=LSPIConfig(**CONFIG)).learn(6.0, seed=1)
        _, fast = lqrl.learning_curve(problem, result, plant=plant)
        assert compiled_runs == [1]                     # the compiled rollouts scored it
        before = events(plant)
        python = [lqrl.score(problem, result.policy(i), plant=plant)
                  for i in range(len(result.times))]
        assert events(plant) - before > len(result.times)   # impacts while scoring
    assert len(fast) == len(result.times) >= 3
    # the RBF values use the C library's exp rather than numpy's: equal to rounding
    np.testing.assert_allclose(fast, python, rtol=1e-12)


# -- termination requests and failing calls ---------------------------------------------

@pytest.mark.parametrize("parameters, words", [
    ({"terminate_at": 1}, r"requested termination \(fmi2NewDiscreteStates\)"),
    ({"stop_time": 0.33}, r"requested termination \(fmi2CompletedIntegratorStep\)"),
    ({"fault": 1, "fault_time": 0.25}, r"fmi2GetDerivatives returned status 3 \(fmi2Error\)"),
    ({"fault": 2, "fault_time": 0.25},
     r"fmi2GetEventIndicators returned status 3 \(fmi2Error\)"),
    ({"fault": 3, "fault_time": 0.25},
     r"fmi2NewDiscreteStates returned status 3 \(fmi2Error\)"),
])
def test_termination_and_failures_raise_the_same_plant_error(end_stop, problem, parameters,
                                                             words) -> None:
    x0, push = np.array([0.0, -1.0]), np.array([-3.0])
    with problem_plant(end_stop, problem, **parameters) as plant, \
            problem_plant(end_stop, problem, **parameters) as fresh:
        plant.reset(x0)
        with pytest.raises(PlantError, match=words):
            for _ in range(100):
                plant.step(push)
        # after fmi2Error or a termination request the plant resets and starts anew
        again = [plant.reset(x0)] + [plant.step(push) for _ in range(5)]
        first = [fresh.reset(x0)] + [fresh.step(push) for _ in range(5)]
        np.testing.assert_array_equal(again, first)
    messages = []
    for compiled in (True, False):
        with problem_plant(end_stop, problem, **parameters) as plant:
            learner = lqrl.MonotoneOnlineLSPI(problem, plant=plant,
                                              config=LSPIConfig(compiled=compiled, **CONFIG))
            with pytest.raises(PlantError, match=words) as info:
                learner.learn(8.0, seed=2)
            messages.append(str(info.value))
    assert messages[0] == messages[1]
    # scoring: the compiled rollouts and the Python path fail alike
    with problem_plant(end_stop, problem) as plant:
        result = lqrl.MonotoneOnlineLSPI(problem, plant=plant,
                                         config=LSPIConfig(**CONFIG)).learn(2.0, seed=1)
    scored = []
    with problem_plant(end_stop, problem, **parameters) as plant:
        for scorer in (lambda: lqrl.learning_curve(problem, result, plant=plant),
                       lambda: lqrl.score(problem, result.policy(0), plant=plant)):
            with pytest.raises(PlantError, match=words) as info:
                scorer()
            scored.append(str(info.value))
    assert scored[0] == scored[1]


def test_fmu_info_counts_the_event_indicators(end_stop, capsys) -> None:
    from lqrl.cli import main
    from lqrl.plants.fmu_model import describe_fmu

    assert describe_fmu(end_stop)["event_indicators"] == 1
    assert main(["fmu", "info", str(end_stop)]) == 0
    assert "event indicators: 1 (model exchange integrates with CVode" in capsys.readouterr().out
