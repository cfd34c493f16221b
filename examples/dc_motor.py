"""
The DC motor: online LSPI with and without monotone policies
============================================================

The paper's DC motor problem, its discounted LQR gain and the monotonicity
directions δ_mon from the gain's signs; one run of online LSPI with monotone
policies (Algorithm 2) and one of the original online LSPI (Algorithm 1); their
learning curves next to the saturated LQR and u = 0, and the learned policies
as heat maps u(x1, x2).

The run here is 60 s of simulated time per algorithm (a few seconds of
computing). The full-length experiment is the paper's 600 s: over 20 seeds
(``lqrl reproduce``, :doc:`/reproduction`) the monotone variant ends at a mean
score of −227.9 [−228.1, −227.7] and is within 1 % of it after about 25 s; the
original online LSPI ends at −240.3 [−248.6, −232.0] and needs about 400 s to
get there. The reference scores these compare with (u ≡ 0, the saturated
LQR, the optimum) are one table of :doc:`/reproduction`.

Usage (``--out`` also writes the figures as PNG files)::

    python examples/dc_motor.py --duration 600 --out dc_motor_figures
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lqrl


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options of the example."""
    parser = argparse.ArgumentParser(description="Online LSPI with and without monotone "
                                     "policies on the paper's DC motor.")
    parser.add_argument("--duration", type=float, default=60.0,
                        help="simulated learning time per algorithm in s (default 60; the "
                        "paper's 600)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--out", type=Path, default=None,
                        help="directory for the PNG files (default: none written)")
    parser.add_argument("--show", action="store_true", help="also open the figures")
    return parser.parse_args(argv)


def has_display() -> bool:
    """Whether figures can be shown on a screen."""
    return sys.platform in ("win32", "darwin") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def plot_learning_curves(curves: dict[str, tuple[np.ndarray, np.ndarray]],
                         references: dict[str, float], path: Path | None) -> None:
    """Score against simulated time for each algorithm, with reference scores as lines."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, (times, scores) in curves.items():
        ax.plot(times, scores, marker=".", label=name)
    for (name, value), style in zip(references.items(), ("--", ":")):
        ax.axhline(value, color="k", linestyle=style, label=name)
    low, high = min(references.values()), max(references.values())
    ax.set_ylim(low - 0.05 * (high - low), high + 0.05 * (high - low))
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("score (mean discounted return over X0)")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)


def plot_policies(problem: lqrl.Problem,
                  policies: dict[str, Callable[[np.ndarray], np.ndarray]],
                  path: Path | None) -> None:
    """Heat maps u(x1, x2) of the policies over the state box."""
    x1 = np.linspace(problem.state_low[0], problem.state_high[0], 201)
    x2 = np.linspace(problem.state_low[1], problem.state_high[1], 201)
    X1, X2 = np.meshgrid(x1, x2)
    states = np.column_stack([X1.ravel(), X2.ravel()])
    fig, axes = plt.subplots(1, len(policies), figsize=(5.0 * len(policies), 4.0),
                             squeeze=False)
    for ax, (name, policy) in zip(axes[0], policies.items()):
        u = policy(states)[:, 0].reshape(X1.shape)
        mesh = ax.pcolormesh(X1, X2, u, shading="auto", cmap="coolwarm",
                             vmin=problem.input_low[0], vmax=problem.input_high[0])
        fig.colorbar(mesh, ax=ax, label="u [V]")
        ax.set_xlabel("x1, angle [rad]")
        ax.set_ylabel("x2, angular velocity [rad/s]")
        ax.set_title(name)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)


def main(argv: list[str] | None = None) -> None:
    """Learn with both algorithms and save the figures."""
    args = parse_args(argv)
    if not has_display():
        plt.switch_backend("Agg")  # no screen: draw into files only

    problem = lqrl.dc_motor_problem()                   # ZOH at 5 ms, γ = 0.95
    design = lqrl.discounted_lqr(problem)               # u = L x, L = -K of python-control
    lqr_score = lqrl.score(problem, lambda x: design.policy(x, problem))
    zero_score = lqrl.score(problem, lambda x: np.zeros((len(x), problem.ninputs)))
    print(f"L = {np.array2string(design.L[0], precision=3)}, delta_mon = {design.delta_mon[0]}")
    print(f"saturated LQR score = {lqr_score:.2f}, u = 0 score = {zero_score:.2f}")

    learners = {
        "monotone": lqrl.MonotoneOnlineLSPI(problem, delta_mon=design.delta_mon),
        "online": lqrl.OnlineLSPI(problem),
    }
    curves, policies = {}, {}
    for name, learner in learners.items():
        result = learner.learn(duration=args.duration, seed=args.seed)
        times, scores = lqrl.learning_curve(problem, result)  # learning and exploration off
        curves[name], policies[name] = (times, scores), result.policy()
        print(f"{name}: final score {scores[-1]:.2f} after {args.duration:g} s simulated "
              f"({result.wall_time_s:.1f} s wall, {result.n_improvements} improvements)")

    references = {"saturated LQR": lqr_score, "u = 0": zero_score}
    out = args.out
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    plot_learning_curves(curves, references, None if out is None else out / "learning_curves.png")
    plot_policies(problem, policies, None if out is None else out / "policies.png")
    if out is not None:
        print(f"wrote {out / 'learning_curves.png'} and {out / 'policies.png'}")
    if args.show:
        plt.show()


if __name__ == "__main__":
    main()
