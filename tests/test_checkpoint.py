"""Checkpoints: a run saved, restored and continued equals the uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import lqrl
import lqrl.cli
from lqrl.io.checkpoint import LearnerState, load_state, save_state


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    return lqrl.dc_motor_problem()


@pytest.mark.parametrize("algorithm", [lqrl.OnlineLSPI, lqrl.MonotoneOnlineLSPI])
def test_resumed_run_equals_the_uninterrupted_run(problem: lqrl.Problem, algorithm: type,
                                                  tmp_path: Path) -> None:
    full = algorithm(problem).learn(40.0, seed=4)
    saved: list[Path] = []

    def keep(state: LearnerState) -> None:
        saved.append(save_state(state, tmp_path / f"ck{len(saved)}.npz"))

    algorithm(problem).learn(40.0, seed=4, checkpoint=keep, checkpoint_every=15.0)
    steps = [load_state(p).next_step for p in saved]
    assert steps == [3000, 6000]          # first trial starts after 15 s and 30 s
    resumed = algorithm(problem).learn(40.0, seed=12345, resume=load_state(saved[0]))
    np.testing.assert_array_equal(resumed.times, full.times)
    assert resumed.n_improvements == full.n_improvements
    if algorithm is lqrl.OnlineLSPI:      # no QP: bit for bit
        np.testing.assert_array_equal(resumed.params, full.params)
    else:                                 # the QP restarts from the same active set
        np.testing.assert_allclose(resumed.params, full.params, rtol=0, atol=1e-10)
        assert resumed.qp["count"] == full.qp["count"]
    a = lqrl.learning_curve(problem, full)[1]
    b = lqrl.learning_curve(problem, resumed)[1]
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=0)


def test_checkpoints_need_a_synchronous_run(problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="asynchronous"):
        lqrl.OnlineLSPI(problem).learn(5.0, asynchronous=True, checkpoint=lambda s: None,
                                       checkpoint_every=1.0)


def test_a_checkpoint_of_another_algorithm_is_refused(problem: lqrl.Problem,
                                                      tmp_path: Path) -> None:
    saved: list[LearnerState] = []
    lqrl.OnlineLSPI(problem).learn(5.0, seed=0, checkpoint=saved.append, checkpoint_every=2.0)
    with pytest.raises(lqrl.InvalidParameterError, match="resume"):
        lqrl.MonotoneOnlineLSPI(problem).learn(5.0, resume=saved[0])


def test_a_file_that_is_not_a_checkpoint_is_refused(tmp_path: Path) -> None:
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(lqrl.ResultsError, match="checkpoint"):
        load_state(tmp_path / "x.npz")
    with pytest.raises(lqrl.ResultsError, match="checkpoint"):
        load_state(tmp_path / "missing.npz")


def test_a_killed_train_command_resumes_to_the_same_curve(tmp_path: Path) -> None:
    args = ["train", "--algorithm", "online", "--duration", "600", "--seed", "5"]
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "lqrl", *args, "--checkpoint-every", "5",
                             "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoint = killed / "checkpoint.npz"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if checkpoint.exists() and load_state(checkpoint).next_step >= 1200:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "curve.csv").exists()
    assert lqrl.cli.main(["train", "--resume", str(killed)]) == 0
    whole = tmp_path / "whole"
    assert lqrl.cli.main([*args, "--out", str(whole)]) == 0
    assert (killed / "curve.csv").read_text() == (whole / "curve.csv").read_text()
    with np.load(killed / "policy.npz") as a, np.load(whole / "policy.npz") as b:
        np.testing.assert_array_equal(a["params"], b["params"])
