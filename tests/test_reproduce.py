"""``lqrl reproduce``: determinism across executors and worker counts, resume,
summary numbers against the curves, figures, report, the learner variants, and
bad input.

Every reproduction here is small (3 runs × 20 s per algorithm, seed 0; the
three-variant one 2 runs × 20 s).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import shutil
import socket
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from lqrl.cli import main
from lqrl.errors import InvalidParameterError
from lqrl.learning.loop import LSPIConfig
from lqrl.reproduction import OUTPUT_FILES, ReproduceConfig, comparable, reproduce, run_seeds
from lqrl.reproduction.config import VARIANTS
from lqrl.reproduction.report import claims
from lqrl.reproduction.stats import representative_run

RUNS, DURATION = 3, 20.0
SMALL = ["--runs", str(RUNS), "--duration", str(DURATION)]
FIGURES = ("fig1.png", "fig1.pdf", "fig2.png", "fig2.pdf")
#: Fields of a run record that are wall-clock measurements.
RUN_CLOCK_FIELDS = ("wall_time_s", "eval_time_s", "qp_solve_ms")
#: The three-variant reproduction: runs per variant, and --variants as typed (not
#: in canonical order, on purpose).
VARIANT_RUNS = 2
ALL_VARIANTS = "monotone-lqr-init,online,monotone"


def _cli(out: Path, *extra: str) -> int:
    return main(["reproduce", *SMALL, "--out", str(out), *extra])


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _run_files(out: Path) -> list[Path]:
    return sorted((out / "runs").glob("*.json"))


def _run_record(path: Path) -> dict:
    """A run file without its wall-clock fields."""
    record = json.loads(path.read_text())
    for key in RUN_CLOCK_FIELDS:
        record.pop(key)
    return record


def _assert_same_results(a: Path, b: Path) -> None:
    """Final files equal: curves and figures byte for byte, summaries but for clocks."""
    assert (a / "curves.csv").read_bytes() == (b / "curves.csv").read_bytes()
    assert comparable(_summary(a)) == comparable(_summary(b))
    for name in FIGURES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert [p.name for p in _run_files(a)] == [p.name for p in _run_files(b)]
    for pa, pb in zip(_run_files(a), _run_files(b)):
        ra, rb = json.loads(pa.read_text()), json.loads(pb.read_text())
        assert len(ra["qp_solve_ms"]) == len(rb["qp_solve_ms"])
        for key in RUN_CLOCK_FIELDS:
            ra.pop(key), rb.pop(key)
        assert ra == rb, pa.name


@pytest.fixture(scope="module")
def pool_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference small reproduction on the local pool with 2 workers."""
    out = tmp_path_factory.mktemp("repro") / "pool"
    assert _cli(out, "--workers", "2") == 0
    return out


@pytest.fixture(scope="module")
def variants_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small reproduction of all three variants on the local pool."""
    out = tmp_path_factory.mktemp("repro") / "variants"
    assert main(["reproduce", "--runs", str(VARIANT_RUNS), "--duration", str(DURATION),
                 "--variants", ALL_VARIANTS, "--workers", "2", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def dask_scheduler() -> str:
    """Address of a Dask LocalCluster (2 worker processes, 1 thread each)."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0")
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


# -- what a reproduction writes ----------------------------------------------------------
def test_writes_every_output_and_one_file_per_run(pool_dir: Path) -> None:
    for name in (*OUTPUT_FILES, "config.json"):
        assert (pool_dir / name).is_file(), name
    assert [p.name for p in _run_files(pool_dir)] == [
        f"{alg}-{i:03d}.json" for alg in ("monotone", "online") for i in range(RUNS)]
    assert not list(pool_dir.rglob("*.tmp")), "temporary files left behind"
    config = json.loads((pool_dir / "config.json").read_text())
    assert config == ReproduceConfig(runs=RUNS, duration=DURATION).to_dict()


def test_summary_agrees_with_curves(pool_dir: Path) -> None:
    rows = list(csv.DictReader((pool_dir / "curves.csv").open()))
    assert list(rows[0]) == ["algorithm", "run", "time_s", "score"]
    curves: dict[str, dict[int, list[tuple[float, float]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        curves[r["algorithm"]][int(r["run"])].append((float(r["time_s"]), float(r["score"])))
    s = _summary(pool_dir)
    assert sorted(curves) == sorted(s["algorithms"]) == ["monotone", "online"]
    assert {"total_wall_time_s", "machine", "versions", "reference"} <= s.keys()
    assert s["machine"]["cpu"] and s["machine"]["cores"] >= 1
    assert {"numpy", "casadi", "lqrl"} <= s["versions"].keys()
    t_crit = stats.t.ppf(0.975, RUNS - 1)

    def within_from(t: list[float], c: np.ndarray, pct: float) -> float:
        for i in range(len(c)):
            if all(abs(v - c[-1]) <= pct / 100 * abs(c[-1]) for v in c[i:]):
                return t[i]
        raise AssertionError("the last point is always within")

    def check_ci(entry: dict, values: np.ndarray) -> None:
        half = t_crit * np.std(values, ddof=1) / math.sqrt(len(values))
        assert entry["mean"] == pytest.approx(np.mean(values), rel=1e-12, abs=1e-12)
        assert entry["ci95_low"] == pytest.approx(np.mean(values) - half, rel=1e-12, abs=1e-9)
        assert entry["ci95_high"] == pytest.approx(np.mean(values) + half, rel=1e-12, abs=1e-9)

    for alg, by_run in curves.items():
        e = s["algorithms"][alg]
        assert sorted(by_run) == list(range(RUNS)) and e["runs"] == RUNS
        times = [t for t, _ in by_run[0]]
        assert times[0] == 0.0 and times[-1] == pytest.approx(DURATION)
        matrix = np.array([[v for _, v in by_run[i]] for i in range(RUNS)])
        check_ci(e["final_score"], matrix[:, -1])
        for pct in (1, 5):
            entry = e[f"time_to_within_{pct}pct_s"]
            assert entry["mean_curve"] == within_from(times, matrix.mean(axis=0), pct)
            check_ci(entry["per_run"], np.array([within_from(times, c, pct) for c in matrix]))
        assert e["score_at_100s"] is None and e["score_at_50s"] is None   # they end at 20 s
        for t, i in ((0, 0), (10, times.index(10.0))):
            check_ci({k: e[f"score_at_{t}s"][k] for k in ("mean", "ci95_low", "ci95_high")},
                     matrix[:, i])
        mean_curve = matrix.mean(axis=0)
        assert e["mean_curve_min"]["score"] == pytest.approx(mean_curve.min(), rel=1e-12)
        assert e["mean_curve_min"]["time_s"] == times[int(np.argmin(mean_curve))]
        final = matrix[:, -1]
        assert final[e["representative_run"]] == sorted(final)[(RUNS - 1) // 2]
        records = [json.loads((pool_dir / "runs" / f"{alg}-{i:03d}.json").read_text())
                   for i in range(RUNS)]
        check_ci(e["wall_time_s"], np.array([r["wall_time_s"] for r in records]))
    qp = s["algorithms"]["monotone"]["qp"]
    solves = np.concatenate([json.loads(p.read_text())["qp_solve_ms"]
                             for p in _run_files(pool_dir) if p.name.startswith("monotone")])
    assert qp["count"] == solves.size > 0
    assert qp["median_ms"] == pytest.approx(np.median(solves))
    assert qp["p99_ms"] == pytest.approx(np.percentile(solves, 99))
    assert qp["max_ms"] == pytest.approx(solves.max())
    assert qp["failures"] >= 0 and "qp" not in s["algorithms"]["online"]
    # the learned policies get close to the saturated LQR reference, never far beyond it
    ref = s["reference"]["saturated_lqr_score"]
    assert -235 < ref < -220
    assert s["algorithms"]["monotone"]["final_score"]["mean"] > 1.1 * ref


def test_figures_are_valid_png_and_pdf(pool_dir: Path) -> None:
    for name in FIGURES:
        data = (pool_dir / name).read_bytes()
        if name.endswith(".png"):
            assert data[:8] == b"\x89PNG\r\n\x1a\n"
            width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
            assert width >= 600 and height >= 400, (name, width, height)
            assert len(data) > 30_000, name
        else:
            assert data[:5] == b"%PDF-" and data.rstrip().endswith(b"%%EOF")
            assert len(data) > 10_000, name


def test_report_sets_the_run_beside_the_paper(pool_dir: Path) -> None:
    report = (pool_dir / "report.md").read_text()
    s = _summary(pool_dir)
    for paper_number in ("≈ 50 s", "> 300 s", "1046.5 s", "87.7 s", "0.75 s", "Core 2 Duo"):
        assert paper_number in report, paper_number
    assert f"{s['algorithms']['monotone']['final_score']['mean']:.2f}" in report
    assert s["machine"]["cpu"] in report
    assert report.count("\n| ") >= 12                       # header + rows of the table


# -- the learner variants ------------------------------------------------------------------
def test_three_variants_reach_every_output(variants_dir: Path) -> None:
    names = list(VARIANTS)                                   # canonical order, not as typed
    assert json.loads((variants_dir / "config.json").read_text())["variants"] == names
    assert [p.name for p in _run_files(variants_dir)] == sorted(
        f"{v}-{i:03d}.json" for v in names for i in range(VARIANT_RUNS))
    rows = list(csv.DictReader((variants_dir / "curves.csv").open()))
    assert list(dict.fromkeys(r["algorithm"] for r in rows)) == names
    s = _summary(variants_dir)
    assert list(s["algorithms"]) == names
    assert "qp" in s["algorithms"]["monotone-lqr-init"] and "qp" in s["algorithms"]["monotone"]
    assert "qp" not in s["algorithms"]["online"]
    assert s["algorithms"]["monotone-lqr-init"]["qp"]["count"] > 0
    assert list(s["fig2"]["runs"]) == ["monotone", "online"]        # Fig. 2 stays the paper's
    assert "spawn(3)" in s["seed_scheme"] and "k = 2 for monotone-lqr-init" in s["seed_scheme"]
    lqr = s["algorithms"]["monotone-lqr-init"]
    scores = np.array([[float(r["score"]) for r in rows if r["algorithm"] == "monotone-lqr-init"
                        and int(r["run"]) == i] for i in range(VARIANT_RUNS)])
    assert lqr["final_score"]["mean"] == pytest.approx(scores[:, -1].mean(), rel=1e-12)
    # the LQR seed starts at the saturated LQR score and stays near it
    ref = s["reference"]["saturated_lqr_score"]
    assert abs(lqr["score_at_0s"]["mean"] - ref) <= 0.01 * abs(ref)
    assert lqr["mean_curve_min"]["score"] >= ref - 0.02 * abs(ref)
    assert s["algorithms"]["monotone"]["score_at_0s"]["mean"] < ref - 0.5 * abs(ref)
    report = (variants_dir / "report.md").read_text()
    assert "| | monotone | original | monotone, LQR-seeded |" in report
    assert "Mean score at 10 s" in report and f"{lqr['score_at_10s']['mean']:.2f}" in report
    assert "Time per constrained policy improvement (QP solve, eq. 12), monotone, LQR-seeded" \
        in report
    assert "- monotone, LQR-seeded starts near the saturated-LQR score" in report
    assert report.rstrip().count("\n- ") == 5                     # 4 paper claims + the seed's
    assert [ok for text, ok in claims(s) if "LQR-seeded" in text] == [True]
    assert f"0 of {3 * VARIANT_RUNS} runs loaded" in report
    for name in FIGURES:
        assert (variants_dir / name).stat().st_size > 10_000, name


def test_monotone_and_online_runs_do_not_depend_on_the_third_variant(
        pool_dir: Path, variants_dir: Path) -> None:
    # run i of a variant does not depend on --runs either, so 2-run files match 3-run ones
    for variant in ("monotone", "online"):
        for i in range(VARIANT_RUNS):
            name = f"{variant}-{i:03d}.json"
            assert _run_record(variants_dir / "runs" / name) == \
                _run_record(pool_dir / "runs" / name), name
    lqr = _run_record(variants_dir / "runs" / "monotone-lqr-init-000.json")
    assert lqr["seed"]["spawn_key"] == [2, 0]
    assert lqr["scores"] != _run_record(pool_dir / "runs" / "monotone-000.json")["scores"]


def test_variants_are_validated_and_put_in_canonical_order() -> None:
    assert ReproduceConfig().variants == ("monotone", "online")
    assert ReproduceConfig(variants="online, monotone").variants == ("monotone", "online")
    assert ReproduceConfig(variants=["monotone-lqr-init"]).variants == ("monotone-lqr-init",)
    with pytest.raises(InvalidParameterError, match="monotone, online, monotone-lqr-init"):
        ReproduceConfig(variants="monotone,plain")
    with pytest.raises(InvalidParameterError, match=r"lspi\.init"):
        ReproduceConfig(lspi=LSPIConfig(init="lqr"))
    lqr = ReproduceConfig(variants=VARIANTS).train_config("monotone-lqr-init")
    assert (lqr.algorithm, lqr.lspi.init) == ("monotone", "lqr")
    assert ReproduceConfig().train_config("monotone").lspi.init == "zero"
    # a config.json from before the variants existed stored them as "algorithms"
    old = ReproduceConfig().to_dict()
    old["algorithms"] = old.pop("variants")
    assert ReproduceConfig().differences(old) == []
    assert ReproduceConfig.from_dict(old) == ReproduceConfig()


def test_the_lqr_claim_fails_on_a_start_or_a_dip_away_from_lqr() -> None:
    def summary(start: float, low: float) -> dict:
        entry = {"score_at_0s": {"mean": start}, "mean_curve_min": {"score": low, "time_s": 5.0}}
        return {"algorithms": {"monotone-lqr-init": entry},
                "reference": {"saturated_lqr_score": -200.0}}

    assert claims(summary(-201.9, -203.9))[0][1] is True       # within 1 % and 2 %
    assert claims(summary(-202.1, -202.1))[0][1] is False      # starts 1.05 % below
    assert claims(summary(-200.0, -204.1))[0][1] is False      # dips 2.05 % below


# -- determinism --------------------------------------------------------------------------
def test_seed_scheme_is_the_spawn_tree() -> None:
    seeds = run_seeds(7, RUNS)
    tree = np.random.SeedSequence(7).spawn(2)
    for a, alg in enumerate(("monotone", "online")):
        children = tree[a].spawn(RUNS)
        for i in range(RUNS):
            assert seeds[(alg, i)].spawn_key == (a, i)
            assert np.array_equal(seeds[(alg, i)].generate_state(4), children[i].generate_state(4))
    # run i's seed does not depend on how many runs there are
    more = run_seeds(7, RUNS + 5)
    assert np.array_equal(more[("online", 1)].generate_state(4),
                          seeds[("online", 1)].generate_state(4))
    assert not np.array_equal(seeds[("online", 1)].generate_state(4),
                              seeds[("monotone", 1)].generate_state(4))
    # child k of the root has spawn key (k,) however many children are spawned, so the
    # third variant's child left the first two as they were with spawn(2)
    for n in (2, 3, 5):
        kids = np.random.SeedSequence(7).spawn(n)
        assert [c.spawn_key for c in kids] == [(k,) for k in range(n)]
        assert np.array_equal(kids[1].generate_state(4), tree[1].generate_state(4))
    every = run_seeds(7, RUNS, VARIANTS)
    assert [every[(v, 1)].spawn_key for v in VARIANTS] == [(0, 1), (1, 1), (2, 1)]
    only = run_seeds(7, RUNS, "monotone-lqr-init")
    assert sorted(only) == [("monotone-lqr-init", i) for i in range(RUNS)]
    built = np.random.SeedSequence(7, spawn_key=(2, 2))          # from the spawn key alone
    assert np.array_equal(only[("monotone-lqr-init", 2)].generate_state(4),
                          built.generate_state(4))
    for key, value in seeds.items():            # the default pair is unchanged by the third
        assert np.array_equal(every[key].generate_state(4), value.generate_state(4))


def _first_scalar_time(folder: Path) -> float:
    """When the first scalar of a TensorBoard run folder (one event file) was written."""
    from tensorboardX.proto.event_pb2 import Event

    from lqrl.watch.tensorboard import _records

    (path,) = folder.glob("events.out.tfevents.*")
    return min(e.wall_time for e in map(Event.FromString, _records(path))
               if len(e.summary.value))


def _check_tensorboard(out: Path, tb: Path, live: bool) -> None:
    """Every run of ``out`` in ``tb`` once, with its snapshots' scores; written while the
    run went on (``live``: before its record) or by the parent from its record."""
    pytest.importorskip("tensorboardX")
    from lqrl.problems.registry import get_problem
    from lqrl.watch.tensorboard import read_scalars, run_folder

    dt = get_problem("dc_motor").dt
    for path in _run_files(out):
        record = json.loads(path.read_text())
        folder = run_folder(tb, record["algorithm"], record["run"])
        logged = dict(read_scalars(folder)["score/model"])
        assert sorted(logged) == [round(t / dt) for t in record["times"]], path.name
        assert np.allclose([logged[round(t / dt)] for t in record["times"]],
                           record["scores"], rtol=2.0**-23, atol=0)      # float32
        assert (_first_scalar_time(folder) < path.stat().st_mtime) == live, path.name


def test_tensorboard_does_not_change_the_results(pool_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("tensorboardX")
    out = tmp_path / "tb-out"
    assert _cli(out, "--workers", "2", "--tensorboard", str(tmp_path / "tb")) == 0
    _assert_same_results(pool_dir, out)
    _check_tensorboard(out, tmp_path / "tb", live=True)


def test_dask_cluster_gives_the_same_files(pool_dir: Path, dask_scheduler: str,
                                           tmp_path: Path) -> None:
    # with --tensorboard: a cluster's workers may not share this file system, so the
    # parent writes each run from its record; the results are the same
    has_tb = importlib.util.find_spec("tensorboardX") is not None
    extra = ["--tensorboard", str(tmp_path / "tb")] if has_tb else []
    assert _cli(tmp_path / "dask", "--scheduler", dask_scheduler, *extra) == 0
    _assert_same_results(pool_dir, tmp_path / "dask")
    ex = _summary(tmp_path / "dask")["execution"]
    assert ex["executor"] == "dask.distributed" and ex["scheduler"] == dask_scheduler
    if has_tb:
        _check_tensorboard(tmp_path / "dask", tmp_path / "tb", live=False)


class _Stop(Exception):
    pass


def test_interrupted_then_resumed_with_one_worker_equals_uninterrupted(
        pool_dir: Path, tmp_path: Path) -> None:
    # one worker here, two in the reference: also shows the worker count does not matter
    out = tmp_path / "interrupted"
    seen = []

    def stop_after_two(record: dict) -> None:
        seen.append(record["run"])
        if len(seen) == 2:
            raise _Stop

    with pytest.raises(_Stop):
        reproduce(ReproduceConfig(runs=RUNS, duration=DURATION), out, workers=1,
                  progress=False, on_run=stop_after_two)
    kept = _run_files(out)
    assert len(kept) == 2                                # finished runs were kept at once
    before = {p.name: p.read_bytes() for p in kept}
    assert not (out / "curves.csv").exists()
    assert _cli(out, "--workers", "1") == 2              # not without --resume
    assert _cli(out, "--workers", "1", "--resume") == 0
    assert {name: (out / "runs" / name).read_bytes() for name in before} == before
    _assert_same_results(pool_dir, out)
    ex = _summary(out)["execution"]
    assert (ex["runs_loaded"], ex["runs_computed"], ex["workers"]) == (2, 2 * RUNS - 2, 1)


def test_resume_of_a_complete_directory_computes_nothing(pool_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "complete"
    shutil.copytree(pool_dir, out)
    # no executor is needed: even an unreachable scheduler is never contacted
    result = reproduce(ReproduceConfig(runs=RUNS, duration=DURATION), out, resume=True,
                       scheduler="tcp://127.0.0.1:1", progress=False)
    assert result.computed == 0 and result.loaded == 2 * RUNS
    _assert_same_results(pool_dir, out)


# -- bad input ----------------------------------------------------------------------------
def _one_line_error(capsys: pytest.CaptureFixture[str], code: int, *words: str) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "\n" not in err and err.startswith("lqrl reproduce: error:"), err
    for word in words:
        assert word in err, (word, err)
    return err


@pytest.mark.parametrize(("args", "words"), [
    (["--runs", "0"], ["runs", "0"]),
    (["--runs", "-3"], ["runs"]),
    (["--duration", "0"], ["duration", "positive"]),
    (["--duration", "-600"], ["duration", "-600"]),
    (["--duration", "1.0"], ["duration", "trial", "1.5"]),
    (["--workers", "0"], ["workers", "0"]),
    (["--seed", "-1"], ["seed"]),
    (["--plant", "simulink"], ["plant", "simulink"]),
    (["--variants", "monotone,lqr"], ["variants", "'lqr'", "monotone, online, monotone-lqr-init"]),
    (["--variants", ""], ["variants", "monotone-lqr-init"]),
    (["--variants", "online,online"], ["variants", "at most once"]),
])
def test_bad_settings_give_one_line_errors(args: list[str], words: list[str], tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bad"
    code = main(["reproduce", *SMALL, *args, "--out", str(out)])
    _one_line_error(capsys, code, *words)
    assert not (out / "config.json").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_fails_fast(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    code = _cli(tmp_path / "out", "--scheduler", address, "--scheduler-timeout", "1")
    assert time.perf_counter() - t0 < 15
    _one_line_error(capsys, code, address, "scheduler")
    assert not (tmp_path / "out" / "config.json").exists()      # a retry needs no --resume


def test_workers_and_scheduler_are_exclusive(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code = _cli(tmp_path / "out", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1")
    _one_line_error(capsys, code, "workers", "scheduler")


def test_missing_dask_names_the_install_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)       # import distributed fails
    code = _cli(tmp_path / "out", "--scheduler", "tcp://127.0.0.1:8786")
    _one_line_error(capsys, code, 'pip install "lqrl[dask]"')


@pytest.mark.parametrize(("args", "names"), [
    (["--seed", "1"], ["seed", "here 1, on disk 0"]),
    (["--runs", "4"], ["runs"]),
    (["--duration", "25"], ["duration", "here 25.0, on disk 20.0"]),
    (["--plant", "fmu:other.fmu"], ["plant"]),
    (["--variants", "monotone,online,monotone-lqr-init"],
     ["variants: here ['monotone', 'online', 'monotone-lqr-init'], on disk ['monotone', 'online']",
      "cannot change on resume", "--out"]),
    (["--variants", "online"], ["variants: here ['online']", "cannot change on resume"]),
])
def test_resume_refuses_another_configuration(args: list[str], names: list[str],
                                              pool_dir: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "other"
    (out / "runs").mkdir(parents=True)
    shutil.copy(pool_dir / "config.json", out / "config.json")
    base = {"--runs": str(RUNS), "--duration": str(DURATION)}
    base.update(dict(zip(args[::2], args[1::2])))
    argv = [x for kv in base.items() for x in kv]
    code = main(["reproduce", *argv, "--out", str(out), "--resume"])
    _one_line_error(capsys, code, "resume", *names)
    assert list((out / "runs").iterdir()) == []


def test_directory_with_results_is_refused_without_resume(pool_dir: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    before = (pool_dir / "config.json").read_bytes()
    code = _cli(pool_dir)
    _one_line_error(capsys, code, "--resume", str(pool_dir))
    assert (pool_dir / "config.json").read_bytes() == before


def test_corrupt_run_file_is_reported(pool_dir: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "corrupt"
    shutil.copytree(pool_dir, out)
    (out / "runs" / "online-002.json").write_text('{"algorithm": "online", "run"')
    code = _cli(out, "--resume")
    _one_line_error(capsys, code, "online-002.json")


def test_representative_run_is_the_lower_median() -> None:
    assert representative_run([3.0, 1.0, 2.0, 4.0]) == 2
    assert representative_run([5.0, -1.0, 7.0]) == 0
    assert representative_run([2.0, 2.0, 2.0]) == 1
