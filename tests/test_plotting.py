"""Figures from data: learning curves with bands, policy maps, trajectories, files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.evaluation.plotting import (
    PolicyPanel,
    learning_curves_figure,
    policy_map,
    policy_trajectories_figure,
    save_figure,
)
from lqrl.reproduction.stats import curve_band, mean_ci, time_to_within


def test_policy_map_evaluates_the_policy_on_the_grid() -> None:
    x1, x2, u = policy_map(lambda x: 2.0 * x[:, :1] - x[:, 1:], (-1.0, -2.0), (1.0, 2.0),
                           resolution=5)
    assert x1.tolist() == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert x2.tolist() == [-2.0, -1.0, 0.0, 1.0, 2.0]
    assert u.shape == (5, 5)
    assert u[3, 4] == pytest.approx(2.0 * x1[4] - x2[3])          # u[j, i] at (x1[i], x2[j])
    with pytest.raises(lqrl.InvalidParameterError, match="resolution"):
        policy_map(lambda x: x[:, :1], (0.0, 0.0), (1.0, 1.0), resolution=1)


def test_figures_render_and_save_deterministically(tmp_path: Path,
                                                   problem: lqrl.Problem,
                                                   design: lqrl.LQRDesign) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 30.1, 5.0)
    runs = -230.0 - 300.0 * np.exp(-t / 8.0) + rng.normal(0.0, 5.0, (4, t.size))
    fig1 = learning_curves_figure(t, {"monotone": curve_band(runs),
                                      "online": curve_band(runs - 20.0),
                                      "monotone-lqr-init": curve_band(runs + 5.0)},
                                  reference=-226.8)
    ax = fig1.axes[0]
    assert "[s]" in ax.get_xlabel() and ax.get_ylabel()
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    # one entry per curve (mean over band), then the reference
    assert len(legend) == 4 and "LQR" in legend[-1]
    assert legend[2].startswith("monotone, LQR-seeded") and "CI" in legend[2]
    assert len(ax.collections) == 3                    # a band per curve

    def policy(x: np.ndarray) -> np.ndarray:
        return design.policy(x, problem)

    x1, x2, u = policy_map(policy, problem.state_low, problem.state_high, resolution=41)
    traj = lqrl.rollout(problem, policy, np.array([-np.pi, 0.0]), 0.5)
    panel = PolicyPanel("saturated LQR", x1, x2, u, traj)
    fig2 = policy_trajectories_figure([panel, panel], (-10.0, 10.0))
    assert len(fig2.axes) == 2 * 5 + 2                 # 5 rows per column + 2 colour bars
    first = save_figure(fig2, tmp_path / "a")
    # the same data drawn again gives the same bytes (no timestamps in the files)
    second = save_figure(policy_trajectories_figure([panel, panel], (-10.0, 10.0)),
                         tmp_path / "b")
    assert [p.suffix for p in first] == [".png", ".pdf"]
    for p, q in zip(first, second):
        assert p.read_bytes() == q.read_bytes()
    save_figure(fig1, tmp_path / "fig1", formats=("png",))
    assert (tmp_path / "fig1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_band_and_ci_use_student_t() -> None:
    # t_{0.975, 2} = 4.302653 (statistics tables); mean 2, s = 1, n = 3
    ci = mean_ci([1.0, 2.0, 3.0])
    assert ci["mean"] == 2.0
    assert ci["ci95_high"] - 2.0 == pytest.approx(4.302653 / np.sqrt(3), rel=1e-6)
    assert mean_ci([5.0]) == {"mean": 5.0, "ci95_low": None, "ci95_high": None}
    mean, low, high = curve_band(np.array([[1.0, 4.0], [2.0, 4.0], [3.0, 4.0]]))
    assert mean.tolist() == [2.0, 4.0] and low[1] == high[1] == 4.0
    assert low[0] == pytest.approx(ci["ci95_low"]) and high[0] == pytest.approx(ci["ci95_high"])


def test_time_to_within_is_the_start_of_the_final_stretch() -> None:
    t = np.array([0.0, 5.0, 10.0, 15.0, 20.0, 25.0])
    curve = np.array([-500.0, -240.0, -280.0, -231.0, -229.0, -230.0])
    assert time_to_within(t, curve, 1) == 15.0       # |−231 + 230| = 1 <= 2.3
    assert time_to_within(t, curve, 5) == 15.0       # −280 leaves the 11.5 band at 10 s
    assert time_to_within(t, curve, 30) == 5.0
    assert time_to_within(t, np.full(6, -3.0), 1) == 0.0
    with pytest.raises(lqrl.InvalidParameterError, match="percent"):
        time_to_within(t, curve, 0)
