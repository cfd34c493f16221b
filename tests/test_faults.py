"""Fault injection: ``lqrl reproduce`` and ``lqrl train --checkpoint-every`` killed at seeded
random moments, then resumed.

After every fault: the resumed results equal an uninterrupted run's, no process of the killed
command survives it (pool workers, multiprocessing's resource tracker), no hidden temporary
file of :mod:`lqrl.io.atomic` is left, and the command ended with one line, not a traceback.
Processes are found through psutil when installed, else through ``/proc`` (Linux).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.io.checkpoint import load_state
from lqrl.reproduction import ReproduceConfig, reproduce

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="process checks read /proc (Linux)")

RUNS, DURATION, VARIANT = 2, 3.0, "online"
REPRO = ["reproduce", "--runs", str(RUNS), "--duration", str(DURATION), "--variants", VARIANT]
#: Fields of a run record that are clocks, not results.
CLOCKS = ("wall_time_s", "eval_time_s", "qp_solve_ms")
#: Upper bound on waiting for a process to appear or to be gone (never reached when it works).
PATIENCE_S = 120.0


# -- processes ----------------------------------------------------------------------------
def _parent(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    return None if fields[0] == "Z" else int(fields[1])


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid``."""
    try:
        import psutil

        return {p.pid for p in psutil.Process(pid).children(recursive=True)}
    except ImportError:
        pass
    except Exception:   # the process is gone
        return set()
    parents = {int(d): _parent(int(d)) for d in os.listdir("/proc") if d.isdigit()}
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    return _parent(pid) is not None


def _wait_until(condition, what: str) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(0.02)


def _assert_all_gone(pids: set[int]) -> None:
    """The processes end by themselves (reaped by init once orphaned)."""
    _wait_until(lambda: not any(_alive(p) for p in pids), f"processes {sorted(pids)} to end")


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _workers(pid: int) -> set[int]:
    return {c for c in _descendants(pid) if "spawn_main" in _cmdline(c)}


def _stray_temporary_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*") if p.name.endswith(".tmp"))


# -- reproduce ------------------------------------------------------------------------------
def _config() -> ReproduceConfig:
    return ReproduceConfig.for_problem("dc_motor", runs=RUNS, duration=DURATION,
                                       variants=VARIANT)


def _in_process(out: Path, resume: bool = False) -> None:
    """The reproduction in this process, with one BLAS thread like the pool's workers (the
    last bits of a run's parameters depend on the BLAS thread count)."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    with threadpoolctl.threadpool_limits(limits=1), ThreadPoolExecutor(2) as ex:
        reproduce(_config(), out, executor=ex, resume=resume, progress=False)


def _records(out: Path) -> dict[str, dict]:
    runs = {}
    for path in sorted((out / "runs").glob("*.json")):
        rec = json.loads(path.read_text())
        for key in CLOCKS:
            rec.pop(key, None)
        runs[path.name] = rec
    return runs


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted reproduction."""
    out = tmp_path_factory.mktemp("faults") / "reference"
    _in_process(out)
    return out


def _start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "lqrl", *REPRO, "--workers", "2",
                             "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _when_computing(proc: subprocess.Popen, rng: np.random.Generator) -> set[int]:
    """Wait until a worker runs, then a seeded random moment more; the processes below."""
    _wait_until(lambda: proc.poll() is not None or _workers(proc.pid), "a pool worker")
    assert proc.poll() is None, proc.stderr.read()
    time.sleep(float(rng.uniform(0.0, 1.0)))
    return _descendants(proc.pid)


def _assert_resumes_to(reference: Path, out: Path) -> None:
    _in_process(out, resume=True)
    assert _stray_temporary_files(out) == []      # those of a killed write are removed too
    mine, theirs = _records(out), _records(reference)
    assert mine.keys() == theirs.keys()
    for name, rec in mine.items():
        differ = sorted(k for k in rec.keys() | theirs[name].keys()
                        if rec.get(k) != theirs[name].get(k))
        assert differ == [], (name, differ)
    assert (out / "curves.csv").read_bytes() == (reference / "curves.csv").read_bytes()


@pytest.mark.parametrize("seed", [11])
def test_reproduce_killed_with_sigkill_leaves_no_orphan_and_resumes(
        reference: Path, tmp_path: Path, seed: int) -> None:
    out = tmp_path / "killed"
    proc = _start(out)
    below = _when_computing(proc, np.random.default_rng(seed))
    assert below, "the pool started no process"
    proc.kill()
    proc.wait()
    _assert_all_gone(below)
    _assert_resumes_to(reference, out)


def test_busy_workers_die_with_a_killed_main_process(tmp_path: Path) -> None:
    """Runs of hours: a worker that outlived its parent would still be computing."""
    proc = subprocess.Popen([sys.executable, "-m", "lqrl", "reproduce", "--runs", "2",
                             "--duration", "20000", "--variants", VARIANT, "--workers", "2",
                             "--out", str(tmp_path / "long")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_until(lambda: proc.poll() is not None or len(_workers(proc.pid)) == 2, "2 workers")
    assert proc.poll() is None
    below = _descendants(proc.pid)
    proc.kill()
    proc.wait()
    _assert_all_gone(below)
    assert list((tmp_path / "long" / "runs").iterdir()) == []


@pytest.mark.parametrize("seed", [12])
def test_reproduce_terminated_exits_143_with_one_line_and_resumes(
        reference: Path, tmp_path: Path, seed: int) -> None:
    out = tmp_path / "terminated"
    proc = _start(out)
    below = _when_computing(proc, np.random.default_rng(seed))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=PATIENCE_S)
    if proc.returncode == 0:      # it finished before the signal: nothing to check
        pytest.skip("the reproduction ended before SIGTERM arrived")
    assert proc.returncode == 143, err
    lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln]
    assert lines[-1].startswith("lqrl reproduce: terminated"), err
    assert "Traceback" not in err, err
    _assert_all_gone(below)
    _assert_resumes_to(reference, out)


@pytest.mark.parametrize("seed", [13])
def test_a_killed_worker_fails_the_command_in_one_line_and_resumes(
        reference: Path, tmp_path: Path, seed: int) -> None:
    out = tmp_path / "worker"
    proc = _start(out)
    below = _when_computing(proc, np.random.default_rng(seed))
    workers = sorted(_workers(proc.pid))
    if not workers:
        pytest.skip("the workers ended before one could be killed")
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=PATIENCE_S)
    if proc.returncode == 0:      # the killed worker had finished its runs
        _assert_all_gone(below)
        _assert_resumes_to(reference, out)
        return
    assert proc.returncode == 1, err
    assert "Traceback" not in err, err
    assert err.splitlines()[-1].startswith("lqrl reproduce: error: workers: a worker process "
                                           "died"), err
    _assert_all_gone(below)
    _assert_resumes_to(reference, out)


# -- train --checkpoint-every -----------------------------------------------------------------
TRAIN = ["train", "--algorithm", "online", "--duration", "30", "--seed", "2"]


@pytest.mark.parametrize("seed", [21])
def test_train_killed_between_checkpoints_resumes_to_the_same_run(
        tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(seed)
    target = 300 * int(rng.integers(1, 7))      # a trial start in the first 10.5 s
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "lqrl", *TRAIN, "--checkpoint-every", "1.5",
                             "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoint = killed / "checkpoint.npz"

    def reached() -> bool:
        if proc.poll() is not None:
            return True
        try:
            return checkpoint.exists() and load_state(checkpoint).next_step >= target
        except lqrl.ResultsError:       # replaced while being read
            return False

    _wait_until(reached, f"a checkpoint at step {target}")
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.kill()
    proc.wait()
    assert not (killed / "run.json").exists()
    assert main(["train", "--resume", str(killed)]) == 0
    whole = tmp_path / "whole"
    assert main([*TRAIN, "--out", str(whole)]) == 0
    assert (killed / "curve.csv").read_bytes() == (whole / "curve.csv").read_bytes()
    with np.load(killed / "policy.npz") as a, np.load(whole / "policy.npz") as b:
        np.testing.assert_array_equal(a["params"], b["params"])
    assert not (killed / "checkpoint.npz").exists() and _stray_temporary_files(killed) == []


# -- Dask -----------------------------------------------------------------------------------
def test_a_cluster_without_workers_fails_after_the_worker_timeout(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None,
                                  protocol="tcp", host="127.0.0.1") as cluster:
        code = main([*REPRO, "--scheduler", cluster.scheduler_address, "--worker-timeout",
                     "0.5", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.splitlines()
    assert code == 1, err
    assert err[0].startswith("reproduce: waiting up to 0.5 s for a Dask worker"), err
    assert err[-1].startswith("lqrl reproduce: error: scheduler: expected at least one Dask "
                              "worker"), err
    assert not any("Traceback" in line or "Exception ignored" in line for line in err), err


def test_a_bad_address_is_one_line_without_a_destructor_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    # in a process of its own: a half-built Client's destructor complained at exit
    done = subprocess.run([sys.executable, "-m", "lqrl", *REPRO, "--scheduler",
                           "nonsense::addr", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=PATIENCE_S)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "lqrl reproduce: error: scheduler: expected an address such as tcp://HOST:PORT, got "
        "'nonsense::addr'"], done.stderr
    code = main([*REPRO, "--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "0.5",
                 "--out", str(tmp_path / "o")])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("lqrl reproduce: error: scheduler: expected a reachable"), lines
    assert not (tmp_path / "o").exists()


def test_a_killed_scheduler_ends_the_command_in_one_line(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    info = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(info)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_until(lambda: info.exists() and info.stat().st_size > 0, "the scheduler")
        address = json.loads(info.read_text())["address"]
        proc = subprocess.Popen([sys.executable, "-m", "lqrl", *REPRO, "--scheduler", address,
                                 "--worker-timeout", "20", "--scheduler-timeout", "1", "--out",
                                 str(tmp_path / "o")],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        first = proc.stderr.readline()            # waiting for a worker: connected
        assert first.startswith("reproduce: waiting"), first
        scheduler.kill()
        scheduler.wait()
        rest = proc.communicate(timeout=PATIENCE_S)[1]
    finally:
        if scheduler.poll() is None:
            scheduler.kill()
            scheduler.wait()
    lines = [ln for ln in rest.splitlines() if not ln.startswith("reproduce: ")]
    assert proc.returncode == 1, rest
    assert len(lines) == 1 and lines[0].startswith("lqrl reproduce: error: scheduler:"), rest
