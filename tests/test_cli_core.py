"""The ``lqrl lqr`` and ``lqrl train`` commands, in-process and as ``python -m lqrl``."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.training import TrainConfig, run_experiment

TRAIN_S = 10.0


def _lqr_json(capsys: pytest.CaptureFixture[str], *extra: str) -> dict:
    assert main(["lqr", "--json", *extra]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1, "one JSON object on one line"
    return json.loads(out)


def test_lqr_json_keys_and_values(capsys: pytest.CaptureFixture[str],
                                  problem: lqrl.Problem) -> None:
    data = _lqr_json(capsys)
    assert set(data) == {"A", "B", "dt", "gamma", "L", "delta_mon"}
    np.testing.assert_allclose(data["A"], problem.A, rtol=1e-15)
    np.testing.assert_allclose(data["B"], problem.B, rtol=1e-15)
    assert data["dt"] == 0.005 and data["gamma"] == 0.95
    for key, shape in (("L", (1, 2)), ("delta_mon", (1, 2))):
        assert isinstance(data[key], list) and all(isinstance(r, list) for r in data[key])
        assert np.shape(data[key]) == shape
    np.testing.assert_allclose(data["L"], lqrl.discounted_lqr(problem).L, rtol=1e-12)
    assert data["delta_mon"] == [[-1, -1]]


def test_lqr_gamma_changes_gain(capsys: pytest.CaptureFixture[str],
                                problem: lqrl.Problem) -> None:
    base = _lqr_json(capsys)
    other = _lqr_json(capsys, "--gamma", "0.98")
    assert other["gamma"] == 0.98
    assert not np.allclose(other["L"], base["L"])
    np.testing.assert_allclose(other["L"], lqrl.discounted_lqr(problem, 0.98).L, rtol=1e-12)
    assert np.trunc(np.array(other["L"]) * 100).tolist() == [[-1292.0, -68.0]]


def test_lqr_human_readable(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["lqr"]) == 0
    out = capsys.readouterr().out
    for word in ("A =", "B =", "L", "delta_mon", "0.005", "0.95"):
        assert word in out


def _read_curve(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize(("algorithm", "kind", "params_shape"),
                         [("online", "greedy-q", (3, 81)), ("monotone", "monotone-rbf", (1, 81))])
def test_train_writes_documented_files(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       problem: lqrl.Problem, algorithm: str, kind: str,
                                       params_shape: tuple[int, int]) -> None:
    out = tmp_path / "run"
    assert main(["train", "--algorithm", algorithm, "--duration", str(TRAIN_S),
                 "--seed", "3", "--out", str(out)]) == 0
    assert "final score" in capsys.readouterr().out

    header, curve = _read_curve(out / "curve.csv")
    assert header == ["time_s", "score"]
    np.testing.assert_allclose(curve[:, 0], np.arange(0, TRAIN_S + 1e-9, 5.0))

    with np.load(out / "policy.npz") as f:
        assert set(f.files) == {"kind", "low", "high", "sizes", "widths", "params", "actions",
                                "input_low", "input_high", "format_version"}
        assert str(f["kind"]) == kind
        assert f["params"].shape == params_shape
        np.testing.assert_array_equal(f["actions"], [[-10.0], [0.0], [10.0]])
        np.testing.assert_array_equal(f["sizes"], [9, 9])
        np.testing.assert_allclose(f["low"], problem.state_low)
        np.testing.assert_allclose(f["high"], problem.state_high)
        np.testing.assert_allclose(f["widths"], (problem.state_high - problem.state_low) / 8)
        np.testing.assert_array_equal(f["input_low"], [-10.0])
        np.testing.assert_array_equal(f["input_high"], [10.0])

    info = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert {"config", "seed", "wall_time_s", "n_improvements"} <= set(info)
    assert info["seed"] == 3
    assert info["config"]["algorithm"] == algorithm
    assert info["config"]["duration"] == TRAIN_S
    assert info["config"]["lspi"]["k_theta"] == 100
    assert info["wall_time_s"] > 0
    assert info["n_improvements"] == (round(TRAIN_S / 0.005) - 1) // 100
    if algorithm == "monotone":
        qp = info["qp"]
        assert {"median_ms", "p99_ms", "max_ms", "failures"} <= set(qp)
        assert qp["failures"] == 0
        assert 0 < qp["median_ms"] <= qp["p99_ms"] <= qp["max_ms"]

    # The saved policy is the learned one: it scores what the curve's last row says ...
    policy = lqrl.load_policy(out / "policy.npz")
    assert lqrl.score(problem, policy) == pytest.approx(curve[-1, 1], rel=1e-12)
    # ... and acts like the final policy of the same run made in-process.
    again = run_experiment(TrainConfig(algorithm=algorithm, duration=TRAIN_S, seed=3))
    x = np.random.default_rng(0).uniform(problem.state_low, problem.state_high, (300, 2))
    np.testing.assert_array_equal(policy(x), again.learning.policy(-1)(x))
    np.testing.assert_allclose(curve[:, 1], again.scores, rtol=1e-12)


BAD_ARGS = [
    ["train", "--algorithm", "sarsa"],
    ["train", "--duration", "abc"],
    ["train", "--duration", "-5"],
    ["train", "--duration", "1"],          # shorter than one 1.5-s trial
    ["train", "--seed", "-1"],
    ["train", "--plant", "bogus", "--duration", "3"],
    ["lqr", "--gamma", "1.5"],
    ["lqr", "--gamma", "nan"],
    ["lqr", "--gamma", "x"],
    ["no-such-command"],
    [],
]


@pytest.mark.parametrize("argv", BAD_ARGS, ids=lambda a: " ".join(a) or "<none>")
def test_bad_arguments_give_one_line_and_nonzero_exit(tmp_path: Path, argv: list[str],
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    if argv and argv[0] == "train":
        argv = [*argv, "--out", str(tmp_path / "out")]
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse errors exit
        status = exc.code
    captured = capsys.readouterr()
    assert status not in (0, None)
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "error" in lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert not (tmp_path / "out").exists()


def test_python_m_lqrl_subprocess() -> None:
    ok = subprocess.run([sys.executable, "-m", "lqrl", "lqr", "--json"], capture_output=True,
                        text=True, timeout=120, check=False)
    assert ok.returncode == 0, ok.stderr
    assert set(json.loads(ok.stdout)) == {"A", "B", "dt", "gamma", "L", "delta_mon"}
    bad = subprocess.run([sys.executable, "-m", "lqrl", "lqr", "--gamma", "2"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode != 0
    assert len(bad.stderr.strip().splitlines()) == 1 and "gamma" in bad.stderr
    assert "Traceback" not in bad.stderr
