"""``examples/dc_motor.py`` runs headless and writes the figures and scores it promises."""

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
