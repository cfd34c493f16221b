"""``examples/dc_motor.py`` runs headless and writes the figures and scores it promises;
``examples/optimal_reference.py`` prints the references it promises and draws its heat maps."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image

import lqrl

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "dc_motor.py"

#: Simulated seconds per algorithm. The original online LSPI is erratic during
#: its first ~20 s (single snapshots below the u = 0 score); by 60 s it is not.
DURATION_S = 60

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def zero_policy_return(problem: lqrl.Problem, steps: int = 2000) -> float:
    """Mean discounted return of u ≡ 0 over the problem's initial states.

    Computed here from the model, independently of :func:`lqrl.score`: with
    u = 0 the state follows ``x' = sat(A x)`` and the reward is ``-x^T Q x``.
    After 2000 steps ``γ^K max|ρ| / (1 - γ) < 1e-40``: this is the infinite sum.
    """
    x = np.array(problem.eval_states, dtype=float)
    total = np.zeros(len(x))
    for k in range(steps):
        total += problem.gamma**k * -np.einsum("mi,ij,mj->m", x, problem.Q, x)
        x = np.clip(x @ problem.A.T, problem.state_low, problem.state_high)
    return float(total.mean())


@pytest.fixture(scope="module")
def example_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """Run the example once, without a display, into a temporary directory."""
    out = tmp_path_factory.mktemp("dc_motor_example")
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--duration", str(DURATION_S), "--seed", "0",
         "--out", str(out / "figures")],
        cwd=out, env=env, capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return out / "figures", proc.stdout


@pytest.mark.parametrize(("name", "min_aspect"), [("learning_curves.png", 1.2),
                                                  ("policies.png", 2.0)])
def test_writes_non_trivial_pngs(example_run: tuple[Path, str], name: str,
                                 min_aspect: float) -> None:
    out, _ = example_run
    path = out / name
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert path.stat().st_size > 20_000
    pixels = image.imread(path)
    height, width = pixels.shape[:2]
    assert height >= 400 and width / height >= min_aspect  # policies.png: two panels
    assert pixels[..., :3].std() > 0.05  # not a blank canvas


def test_printed_scores_beat_the_zero_policy(example_run: tuple[Path, str]) -> None:
    """Both learned policies must do better than applying no voltage at all.

    A printed score is the return truncated after K steps, at most 0.1 above the
    true return (rewards are <= 0, lqrl.horizon's tolerance), and rounded to 0.01.
    So a printed score above J0 + 0.1 + 0.005 proves a true return above J0.
    """
    _, stdout = example_run
    problem = lqrl.dc_motor_problem()
    j0 = zero_policy_return(problem)
    assert -520.0 < j0 < -480.0  # the paper's grid X0: u ≡ 0 scores about -500
    scores = dict(re.findall(r"^(monotone|online): final score (-?\d+\.\d+)", stdout, re.M))
    assert set(scores) == {"monotone", "online"}, stdout
    for name, value in scores.items():
        assert j0 + 0.1 + 0.005 < float(value) <= 0.0, (name, value, j0)


def test_printed_references_are_the_lqr_design(example_run: tuple[Path, str]) -> None:
    _, stdout = example_run
    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    lqr = float(re.search(r"saturated LQR score = (-?\d+\.\d+)", stdout).group(1))
    zero = float(re.search(r"u = 0 score = (-?\d+\.\d+)", stdout).group(1))
    assert lqr == pytest.approx(lqrl.score(problem, lambda x: design.policy(x, problem)),
                                abs=0.006)
    assert abs(zero - zero_policy_return(problem)) <= 0.1 + 0.005
    assert "delta_mon = [-1 -1]" in stdout


OPTIMAL_EXAMPLE = EXAMPLE.with_name("optimal_reference.py")


@pytest.fixture(scope="module")
def optimal_run() -> tuple[str, list]:
    """Run the optimal-reference example in this process (Agg), keeping its figures."""
    import contextlib
    import io
    import runpy

    import matplotlib.pyplot as plt

    plt.close("all")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        runpy.run_path(str(OPTIMAL_EXAMPLE), run_name="__main__")
    figures = [plt.figure(n) for n in plt.get_fignums()]
    yield out.getvalue(), figures
    plt.close("all")


def _table(stdout: str, problem: str) -> dict[str, float]:
    """``policy -> score`` of the report table printed for ``problem``."""
    block = stdout.split(f"{problem} on ", 1)[1].split("headroom", 1)[0]
    return {name: float(value) for name, value in
            re.findall(r"^\| ([^|]+?) \| (-?\d+\.\d+) \|$", block, re.M)}


def test_optimal_example_prints_the_references(optimal_run: tuple[str, list]) -> None:
    stdout, _ = optimal_run
    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    motor = _table(stdout, "dc_motor")
    # u ≡ 0 from the closed-form independent simulation; the printed score is the
    # return truncated within 0.1 (tol) and rounded to 0.01
    assert abs(motor["u ≡ 0"] - zero_policy_return(problem)) <= 0.1 + 0.005
    assert motor["saturated LQR"] == pytest.approx(
        lqrl.score(problem, lambda x: design.policy(x, problem)), abs=0.006)
    dp = [v for k, v in motor.items() if k.startswith("DP")]
    assert len(dp) == 3                         # look-ahead, tabulated, half grid
    # any DP policy on the motor removes nearly all of u ≡ 0's cost the LQR removes
    gain = motor["saturated LQR"] - motor["u ≡ 0"]
    assert all(v - motor["u ≡ 0"] >= 0.99 * gain for v in dp), motor


def test_optimal_example_finds_the_swing_up(optimal_run: tuple[str, list]) -> None:
    """The pendulum's LQR cannot lift the mass (stall torque below gravity's); the DP
    policy, scored on the plant, must beat it by a margin and swing up."""
    stdout, _ = optimal_run
    pendulum = _table(stdout, "pendulum_swingup")
    lqr = pendulum["saturated LQR"]
    tabulated = pendulum["DP tabulated policy (exportable)"]
    assert tabulated > lqr + 0.05 * abs(lqr), pendulum     # a real policy: real headroom
    assert "saturated LQR from hanging down: does not swing up" in stdout
    assert "DP policy from hanging down: swings up" in stdout
    headroom = float(re.findall(r"headroom over the saturated LQR: ([+-]\d+\.\d+)", stdout)[1])
    look_ahead = next(v for k, v in pendulum.items() if k.startswith("DP look-ahead, 101"))
    assert headroom == pytest.approx(look_ahead - lqr, abs=0.011)


def test_optimal_example_draws_value_and_policy(optimal_run: tuple[str, list]) -> None:
    _, figures = optimal_run
    assert len(figures) == 2                    # the motor's and the pendulum's heat maps
    for fig in figures:
        titles = [ax.get_title() for ax in fig.axes]
        assert "optimal value V*" in titles and "DP policy (greedy input)" in titles
        panels = [ax for ax in fig.axes if ax.get_title()]
        data = [np.asarray(c.get_array(), dtype=float) for ax in panels for c in ax.collections]
        assert len(data) == 2 and all(np.ptp(d) > 0 for d in data)     # not blank panels
