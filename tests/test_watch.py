"""Learning runs you can watch: TensorBoard event files read back against curve.csv,
and the Jupyter live curve.

TensorBoard stores scalars as float32, so a logged value equals the file's to
float32 rounding: ``|v - fl32(v)| <= 2^-24 |v|``.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.errors import DependencyError, ResultsError
from lqrl.plants.linear import LinearPlant
from lqrl.training import TrainConfig, run_experiment
from lqrl.watch import RunWatcher, epsilon_at, snapshot_callback
from lqrl.watch.live import LiveCurve

pytest.importorskip("tensorboardX")
from lqrl.watch.tensorboard import TensorBoardWriter, read_scalars

F32 = 2.0**-24


def f32_close(a: float, b: float) -> bool:
    return abs(a - b) <= 2 * F32 * max(abs(a), abs(b))


def read_curve(path: Path) -> dict[str, list[float]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


def as_dict(pairs: list[tuple[int, float]]) -> dict[int, float]:
    steps = [s for s, _ in pairs]
    assert len(steps) == len(set(steps)), f"a step logged twice: {steps}"
    return dict(pairs)


@pytest.fixture(scope="module")
def train_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("tb_train")
    # 12 s: snapshots at 0, 5, 10 s live and a final partial one at 12 s
    code = main(["train", "--duration", "12", "--seed", "3", "--out", str(root / "out"),
                 "--tensorboard", str(root / "tb")])
    assert code == 0
    return root / "out", root / "tb"


def test_train_scores_match_curve_csv(train_run: tuple[Path, Path]) -> None:
    out, tb = train_run
    curve = read_curve(out / "curve.csv")
    logged = as_dict(read_scalars(tb)["score/model"])
    dt = lqrl.dc_motor_problem().dt
    steps = [round(t / dt) for t in curve["time_s"]]
    assert sorted(logged) == steps == [0, 1000, 2000, 2400]
    for step, value in zip(steps, curve["score"]):
        assert f32_close(logged[step], value), (step, logged[step], value)


def test_train_logs_epsilon_lqr_line_and_qp_times(train_run: tuple[Path, Path]) -> None:
    out, tb = train_run
    scalars = read_scalars(tb)
    info = json.loads((out / "run.json").read_text())
    problem = lqrl.dc_motor_problem()
    config = lqrl.LSPIConfig()
    for step, eps in as_dict(scalars["exploration/epsilon"]).items():
        # the paper's schedule: 1 at 0 s, 0.1 at 200 s, exponential per sample
        assert f32_close(eps, 0.1 ** (step * problem.dt / 200.0)), (step, eps)
        assert f32_close(eps, epsilon_at(config, problem.dt, step))
    design = lqrl.discounted_lqr(problem)
    lqr = lqrl.score(problem, lambda x: design.policy(x, problem))
    line = as_dict(scalars["reference/lqr_model"])
    assert sorted(line) == sorted(as_dict(scalars["score/model"]))
    assert all(f32_close(v, lqr) for v in line.values())
    qp = scalars["qp/solve_ms"]
    assert len(qp) == info["n_improvements"]
    assert [s for s, _ in qp] == [100 * (i + 1) for i in range(len(qp))]
    ms = np.array([v for _, v in qp])
    assert np.all(ms > 0)
    assert abs(np.median(ms) - info["qp"]["median_ms"]) <= 2 * F32 * info["qp"]["max_ms"]
    assert f32_close(ms.max(), info["qp"]["max_ms"])


class Recorder(RunWatcher):
    """Every event, in order."""

    def __init__(self) -> None:
        self.events: list[tuple] = []

    def on_start(self, *, dt, references=None, description=""):
        self.events.append(("start", dt, dict(references or {})))

    def on_reference(self, name, value):
        self.events.append(("reference", name, value))

    def on_snapshot(self, step, *, epsilon=None, score=None, score_plant=None):
        self.events.append(("snapshot", step, epsilon, score, score_plant))

    def on_improvement(self, step, qp_ms):
        self.events.append(("improvement", step, qp_ms))

    def on_end(self):
        self.events.append(("end",))


def heavier_motor(problem: lqrl.Problem) -> LinearPlant:
    """The DC motor with twice the inertia: a plant that is not the model."""
    J, b, K, R = 3.24e-5, 3.0e-6, 53.6e-3, 9.50
    import control

    cont = control.ss([[0, 1], [0, -(b / (2 * J) + K**2 / (R * 2 * J))]],
                      [[0], [K / (R * 2 * J)]], np.eye(2), np.zeros((2, 1)))
    return LinearPlant(control.c2d(cont, problem.dt), problem.state_low, problem.state_high,
                       problem.input_low, problem.input_high)


class Both(RunWatcher):
    """One run, several watchers."""

    def __init__(self, *watchers: RunWatcher) -> None:
        self.watchers = watchers

    def __getattribute__(self, name):
        if name.startswith("on_"):
            return lambda *a, **k: [getattr(w, name)(*a, **k)
                                    for w in object.__getattribute__(self, "watchers")]
        return object.__getattribute__(self, name)


def test_plant_scores_come_live_from_a_second_plant_and_match(tmp_path: Path) -> None:
    problem = lqrl.dc_motor_problem()
    recorder = Recorder()
    writer = TensorBoardWriter(tmp_path / "tb")
    result = run_experiment(TrainConfig(duration=10.0, seed=1), problem, heavier_motor(problem),
                            watcher=Both(recorder, writer),
                            eval_plant=lambda: heavier_motor(problem))
    kinds = [e[0] for e in recorder.events]
    assert kinds[0] == "start" and kinds[-1] == "end" and "reference" not in kinds
    snaps = [e for e in recorder.events if e[0] == "snapshot"]
    # every snapshot reported once, live: epsilon, model and plant score in one event
    assert [e[1] for e in snaps] == [0, 1000, 2000]
    assert all(e[2] is not None and e[3] is not None and e[4] is not None for e in snaps)
    design = lqrl.discounted_lqr(problem)
    lqr_plant = lqrl.score(problem, lambda x: design.policy(x, problem),
                           plant=heavier_motor(problem))
    assert recorder.events[0][2]["lqr_plant"] == lqr_plant
    # the improvements' QP times come while the run goes on, before its last snapshot
    last = kinds.index("snapshot", kinds.index("improvement"))
    assert "improvement" in kinds[:last]
    assert [e[2] for e in recorder.events if e[0] == "improvement"] == pytest.approx(
        result.learning.qp_solve_ms.tolist(), rel=0, abs=0)
    scalars = read_scalars(tmp_path / "tb")
    plant_scores = as_dict(scalars["score/plant"])
    assert sorted(plant_scores) == [0, 1000, 2000]
    for i, step in enumerate(sorted(plant_scores)):
        assert f32_close(plant_scores[step], result.scores_plant[i])
        assert f32_close(as_dict(scalars["score/model"])[step], result.scores[i])
    assert not np.allclose(result.scores_plant, result.scores)   # another system indeed
    assert all(f32_close(v, lqr_plant) for _, v in scalars["reference/lqr_plant"])


def test_plant_scores_without_a_second_plant_come_at_the_end(tmp_path: Path) -> None:
    problem = lqrl.dc_motor_problem()
    plant = heavier_motor(problem)
    recorder = Recorder()
    writer = TensorBoardWriter(tmp_path / "tb")
    result = run_experiment(TrainConfig(duration=10.0, seed=1), problem, plant,
                            watcher=Both(recorder, writer))
    kinds = [e[0] for e in recorder.events]
    assert kinds[0] == "start" and kinds[-1] == "end"
    live = [e for e in recorder.events[:kinds.index("reference")] if e[0] == "snapshot"]
    assert [e[1] for e in live] == [0, 1000, 2000] and all(e[4] is None for e in live)
    design = lqrl.discounted_lqr(problem)
    lqr_plant = lqrl.score(problem, lambda x: design.policy(x, problem), plant=plant)
    assert ("reference", "lqr_plant", lqr_plant) in recorder.events
    scalars = read_scalars(tmp_path / "tb")
    plant_scores = as_dict(scalars["score/plant"])
    assert sorted(plant_scores) == [0, 1000, 2000]
    for i, step in enumerate(sorted(plant_scores)):
        assert f32_close(plant_scores[step], result.scores_plant[i])


@pytest.fixture(scope="module")
def dc_motor_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import shutil

    if shutil.which("cmake") is None:
        pytest.skip("building the FMU needs CMake")
    pytest.importorskip("fmpy")
    from lqrl.plants.fmu_build import build_fmu

    return build_fmu(tmp_path_factory.mktemp("fmu") / "dc_motor.fmu")


def test_train_on_an_fmu_logs_plant_scores_live(tmp_path: Path, dc_motor_fmu: Path) -> None:
    fmu = dc_motor_fmu
    recorder = Recorder()
    problem = lqrl.dc_motor_problem()
    config = TrainConfig(duration=6.0, seed=2, plant=f"fmu:{fmu}",
                         lspi=lqrl.LSPIConfig(snapshot_interval=2.0))
    from lqrl.plants.spec import make_plant

    with make_plant(config.plant, problem) as plant:
        result = run_experiment(config, problem, plant, watcher=recorder)
    snaps = [e for e in recorder.events if e[0] == "snapshot"]
    assert [e[1] for e in snaps] == [0, 400, 800, 1200]
    assert all(e[2] is not None and e[4] is not None for e in snaps)      # live, with ε
    for e, value in zip(snaps, result.scores_plant):
        assert e[4] == pytest.approx(value, rel=1e-12)
    # the CLI writes the same live: curve.csv's plant column equals the event files'
    code = main(["train", "--duration", "6", "--seed", "2", "--plant", f"fmu:{fmu}",
                 "--out", str(tmp_path / "out"), "--tensorboard", str(tmp_path / "tb")])
    assert code == 0
    curve = read_curve(tmp_path / "out" / "curve.csv")
    logged = as_dict(read_scalars(tmp_path / "tb")["score/plant"])
    steps = [round(t / problem.dt) for t in curve["time_s"]]
    assert sorted(logged) == steps
    for step, value in zip(steps, curve["score_plant"]):
        assert f32_close(logged[step], value), (step, logged[step], value)


def first_scalar_time(folder: Path) -> float:
    """Wall-clock time at which the first scalar of ``folder`` was written."""
    from tensorboardX.proto.event_pb2 import Event

    from lqrl.watch.tensorboard import _records

    (path,) = folder.glob("events.out.tfevents.*")       # one file: written once
    events = (Event.FromString(p) for p in _records(path))
    return min(e.wall_time for e in events if len(e.summary.value))


def replayed(record: dict, tmp: Path, config: lqrl.LSPIConfig) -> dict:
    """What the end-of-run path (the record replayed by the parent) writes for ``record``."""
    from lqrl.watch.tensorboard import write_record

    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    lqr = lqrl.score(problem, lambda x: design.policy(x, problem))
    return read_scalars(write_record(record, tmp, dt=problem.dt, config=config,
                                     references={"lqr_model": lqr}))


@pytest.fixture(scope="module")
def reproduce_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tb_reproduce")
    code = main(["reproduce", "--runs", "2", "--duration", "6", "--workers", "2",
                 "--variants", "monotone,online,monotone-lqr-init", "--out", str(root / "out"),
                 "--tensorboard", str(root / "tb")])
    assert code == 0
    return root


def test_reproduce_writes_each_run_live_in_its_worker(reproduce_run: Path) -> None:
    tb, out = reproduce_run / "tb", reproduce_run / "out"
    folders = sorted(p.relative_to(tb).as_posix() for p in tb.glob("*/*"))
    assert folders == sorted(f"{v}/run-00{i}" for v in ("monotone", "monotone-lqr-init",
                                                          "online") for i in (0, 1))
    dt = lqrl.dc_motor_problem().dt
    for folder in folders:
        variant, run = folder.split("/")
        path = out / "runs" / f"{variant}-{run[4:]}.json"
        record = json.loads(path.read_text())
        # written while the run went on: its first scalar before the run's record, which
        # the parent writes when the run has ended (and never a second event file)
        assert first_scalar_time(tb / folder) < path.stat().st_mtime, folder
        scalars = read_scalars(tb / folder)
        steps = [round(t / dt) for t in record["times"]]
        assert steps == [0, 1000, 1200]
        for tag in ("score/model", "reference/lqr_model", "exploration/epsilon"):
            assert sorted(as_dict(scalars[tag])) == steps, (folder, tag)
        logged = as_dict(scalars["score/model"])
        for t, value in zip(record["times"], record["scores"]):
            assert f32_close(logged[round(t / dt)], value)
        qp = as_dict(scalars.get("qp/solve_ms", []))
        assert sorted(qp.values()) == sorted(np.float32(record["qp_solve_ms"]).tolist())
        assert len(qp) == len(record["qp_solve_ms"]) == (
            0 if variant == "online" else record["n_improvements"] + (variant != "monotone"))


def test_live_reproduce_events_equal_the_end_of_run_path(reproduce_run: Path,
                                                         tmp_path: Path) -> None:
    tb, out = reproduce_run / "tb", reproduce_run / "out"
    config = lqrl.LSPIConfig()
    for path in sorted((out / "runs").glob("*.json")):
        record = json.loads(path.read_text())
        live = read_scalars(tb / record["algorithm"] / f"run-{record['run']:03d}")
        end = replayed(record, tmp_path, config)
        assert sorted(live) == sorted(end), path.name      # the same tags
        for tag in live:
            a, b = as_dict(live[tag]), as_dict(end[tag])
            assert sorted(a) == sorted(b), (path.name, tag)  # at the same steps
            for step, value in a.items():
                assert f32_close(value, b[step]), (path.name, tag, step)
        if record["algorithm"] == "monotone-lqr-init":      # the seed's fit, at step 0
            assert as_dict(live["qp/solve_ms"])[0] == np.float32(record["qp_solve_ms"][0])


def test_live_and_end_of_run_steps_agree_for_a_learner_that_holds_its_actions(
        tmp_path: Path) -> None:
    # hold = 2: a learner step is two samples; both paths count learner steps
    from dataclasses import replace

    from lqrl.reproduction import ReproduceConfig
    from lqrl.reproduction.runner import run_one

    lspi = replace(lqrl.LSPIConfig(), hold=2)
    config = ReproduceConfig(runs=1, duration=6.0, lspi=lspi)
    record = run_one(config.to_dict(), "monotone", 0, 5, (0, 0), tensorboard=str(tmp_path / "live"))
    live = read_scalars(tmp_path / "live" / "monotone" / "run-000")
    end = replayed(record, tmp_path / "end", lspi)
    dt = 2 * lqrl.dc_motor_problem().dt
    assert sorted(as_dict(live["score/model"])) == [round(t / dt) for t in record["times"]]
    assert sorted(live) == sorted(end)
    for tag in live:
        assert as_dict(live[tag]).keys() == as_dict(end[tag]).keys(), tag


def test_resumed_reproduce_writes_kept_runs_once(tmp_path: Path) -> None:
    from lqrl.reproduction import ReproduceConfig, reproduce

    class Stop(Exception):
        pass

    def stop(record: dict) -> None:
        raise Stop

    config, out, tb = ReproduceConfig(runs=2, duration=6.0), tmp_path / "out", tmp_path / "tb"
    with pytest.raises(Stop):
        reproduce(config, out, workers=1, progress=False, tensorboard=tb, on_run=stop)
    (first,) = [p.stem for p in (out / "runs").glob("*.json")]
    variant, run = first.rsplit("-", 1)
    kept = tb / variant / f"run-{run}"
    before = {p.name: p.read_bytes() for p in kept.iterdir()}
    assert len(before) == 1
    result = reproduce(config, out, workers=1, progress=False, tensorboard=tb, resume=True)
    assert (result.loaded, result.computed) == (1, 3)
    assert {p.name: p.read_bytes() for p in kept.iterdir()} == before  # not written again
    dt = lqrl.dc_motor_problem().dt
    again = tmp_path / "tb-again"                        # the kept runs, from their records
    result = reproduce(config, out, progress=False, tensorboard=again, resume=True)
    assert (result.loaded, result.computed) == (4, 0)
    for path in sorted((out / "runs").glob("*.json")):
        record = json.loads(path.read_text())
        folder = Path(record["algorithm"]) / f"run-{record['run']:03d}"
        live, end = read_scalars(tb / folder), read_scalars(again / folder)
        assert sorted(as_dict(live["score/model"])) == [round(t / dt) for t in record["times"]]
        assert sorted(live) == sorted(end)
        for tag in live:                       # a run computed again shows its last curve
            assert as_dict(live[tag]).keys() == as_dict(end[tag]).keys(), (folder, tag)


def test_a_restarted_writer_hides_the_earlier_curve(tmp_path: Path) -> None:
    first = TensorBoardWriter(tmp_path)
    for step in (0, 5, 10):
        first.on_snapshot(step, epsilon=1.0 / (step + 1))
    first.on_end()
    (path,) = tmp_path.iterdir()     # an earlier second's file (names hold the second)
    path.rename(tmp_path / "events.out.tfevents.1000000000.earlier")
    again = TensorBoardWriter(tmp_path, restart=True)
    again.on_snapshot(0, epsilon=0.5)
    again.on_end()
    assert len(list(tmp_path.iterdir())) == 2                  # kept on disk, hidden
    assert read_scalars(tmp_path) == {"exploration/epsilon": [(0, 0.5)]}


def test_reproduce_on_an_fmu_logs_plant_scores_live(tmp_path: Path, dc_motor_fmu: Path) -> None:
    from lqrl.reproduction import ReproduceConfig, reproduce

    config = ReproduceConfig(runs=1, duration=4.0, plant=f"fmu:{dc_motor_fmu}")
    tb, out = tmp_path / "tb", tmp_path / "out"
    reproduce(config, out, workers=2, progress=False, tensorboard=tb)
    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    from lqrl.plants.spec import make_plant

    with make_plant(config.plant, problem) as plant:
        lqr_plant = lqrl.score(problem, lambda x: design.policy(x, problem), plant=plant)
    # the parent's path, for comparison: the kept runs written from their records
    assert reproduce(config, out, resume=True, progress=False,
                     tensorboard=tmp_path / "end").computed == 0
    for path in sorted((out / "runs").glob("*.json")):
        record = json.loads(path.read_text())
        folder = Path(record["algorithm"]) / f"run-{record['run']:03d}"
        assert first_scalar_time(tb / folder) < path.stat().st_mtime        # live
        live = read_scalars(tb / folder)
        steps = [round(t / problem.dt) for t in record["times"]]
        plant_scores = as_dict(live["score/plant"])
        assert sorted(plant_scores) == steps
        for step, value in zip(steps, record["scores_plant"]):
            assert f32_close(plant_scores[step], value)
        assert all(f32_close(v, lqr_plant) for _, v in live["reference/lqr_plant"])
        end = read_scalars(tmp_path / "end" / folder)
        assert sorted(end) == sorted(live)
        for tag in live:
            a, b = as_dict(live[tag]), as_dict(end[tag])
            assert a.keys() == b.keys() and all(f32_close(a[k], b[k]) for k in a), tag


@pytest.mark.parametrize("value", ["  ", 3])
def test_reproduce_refuses_a_bad_tensorboard_folder(value: object, tmp_path: Path) -> None:
    from lqrl.reproduction import ReproduceConfig, reproduce

    with pytest.raises(lqrl.InvalidParameterError, match="tensorboard: expected a folder"):
        reproduce(ReproduceConfig(runs=1, duration=2.0), tmp_path / "out", tensorboard=value)
    assert not (tmp_path / "out" / "config.json").exists()


def test_reproduce_without_tensorboardx_fails_before_any_run(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    code = main(["reproduce", "--runs", "1", "--duration", "2", "--out", str(tmp_path / "out"),
                 "--tensorboard", str(tmp_path / "tb")])
    assert code != 0
    assert 'pip install "lqrl[tensorboard]"' in capsys.readouterr().err
    assert not (tmp_path / "out" / "config.json").exists() and not (tmp_path / "tb").exists()


def test_reader_refuses_a_folder_without_events(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match="expected event files"):
        read_scalars(tmp_path)


def test_missing_tensorboardx_names_the_extra(monkeypatch: pytest.MonkeyPatch,
                                               tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    with pytest.raises(DependencyError, match=r'pip install "lqrl\[tensorboard\]"'):
        TensorBoardWriter(tmp_path)


def test_live_curve_redraws_in_place(monkeypatch: pytest.MonkeyPatch) -> None:
    shown: list[tuple[str, object]] = []

    class Handle:
        def update(self, obj: object) -> None:
            shown.append(("update", obj))

    def display(obj: object, display_id: bool = False) -> Handle:
        assert display_id is True
        shown.append(("display", obj))
        return Handle()

    import IPython.display

    monkeypatch.setattr(IPython.display, "display", display)
    problem = lqrl.dc_motor_problem()
    live = LiveCurve(problem.dt, reference=-226.8, display=True)
    learner = lqrl.MonotoneOnlineLSPI(problem)
    result = learner.learn(15.0, seed=0, callback=snapshot_callback(learner, live))
    # one output area, created once and then updated, each time with the figure's PNG
    assert [kind for kind, _ in shown] == ["display", "update", "update", "update"]
    assert all(isinstance(obj, IPython.display.Image) and obj.data[:8] == b"\x89PNG\r\n\x1a\n"
               for _, obj in shown)
    assert shown[-1][1].data == live.png()
    times, scores = lqrl.learning_curve(problem, result)
    assert live.times == pytest.approx(times.tolist())        # every snapshot, 0 included
    assert live.scores == pytest.approx(scores.tolist(), rel=1e-12)
    line = live.axes.get_lines()[0]
    assert np.allclose(line.get_ydata(), scores)


def test_snapshot_callback_refuses_a_non_watcher() -> None:
    learner = lqrl.OnlineLSPI(lqrl.dc_motor_problem())
    with pytest.raises(lqrl.InvalidParameterError, match="watcher"):
        snapshot_callback(learner, print)
