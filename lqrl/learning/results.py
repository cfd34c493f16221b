"""What a learning run returns, and what it has produced so far."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lqrl.learning.basis import RBFGrid
from lqrl.learning.config import LSPIConfig
from lqrl.policies.base import Policy

__all__ = ["LearningResult", "RunRecord", "TimingReport"]


@dataclass
class TimingReport:
    """Timing of an asynchronous or real-time run.

    Attributes
    ----------
    improvement_lag_steps : ndarray of int
        For each published improvement, the steps between the last transition
        it used and the step at which the control loop first acted with it or
        with a newer policy (``n_steps`` for one published after the last
        step); one entry per improvement counted in ``n_improvements``.
    deadline_misses : int
        Steps whose work finished after the next sampling instant (paced runs only).
    worst_step_latency_ms, p99_step_latency_ms : float
        Time from a sampling instant to the end of that step's work (paced
        runs only; NaN otherwise).
    merged_blocks : int
        Blocks that arrived while the worker was busy and were merged into a
        later improvement.
    """

    improvement_lag_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    deadline_misses: int = 0
    worst_step_latency_ms: float = float("nan")
    p99_step_latency_ms: float = float("nan")
    merged_blocks: int = 0
    paced: bool = False

    def describe(self) -> str:
        """One line for a terminal."""
        d = self.to_dict()
        text = f"{d['improvements_published']} improvements published"
        if d["lag_steps_median"] is not None:
            text += f", lag median {d['lag_steps_median']:g} steps (max {d['lag_steps_max']})"
        if self.paced:
            text += (f"; deadline misses {self.deadline_misses}, worst step latency "
                     f"{self.worst_step_latency_ms:.2f} ms, p99 {self.p99_step_latency_ms:.2f} ms")
        return text

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON summary (None where a figure does not apply)."""
        lag = self.improvement_lag_steps

        def num(v: float) -> float | None:   # strict JSON has no NaN
            return None if np.isnan(v) else float(v)

        return {
            "improvements_published": int(lag.size),
            "lag_steps_median": float(np.median(lag)) if lag.size else None,
            "lag_steps_max": int(lag.max()) if lag.size else None,
            "deadline_misses": self.deadline_misses if self.paced else None,
            "worst_step_latency_ms": num(self.worst_step_latency_ms),
            "p99_step_latency_ms": num(self.p99_step_latency_ms),
            "merged_blocks": self.merged_blocks,
        }


@dataclass
class LearningResult:
    """What a learning run returns.

    Attributes
    ----------
    algorithm : str
        ``"monotone"`` or ``"online"`` (a label; what the policy is and does is
        :attr:`prototype`'s business).
    times : ndarray, shape (S,)
        Simulated times (s) of the snapshots, starting at 0.
    params : ndarray, shape (S, P, N)
        Policy parameters at each snapshot: ϑ (P = ninputs) for ``monotone``,
        θ as (P = n_actions, N) for ``online``.
    grid : RBFGrid
        The RBF grid of the policy / Q-function.
    actions : ndarray
        Discrete actions.
    input_low, input_high : ndarray
        Input bounds.
    seed : int or None
        The seed the run was given (None when a Generator was passed).
    wall_time_s : float
        Wall-clock time of :meth:`learn`.
    n_steps, n_improvements : int
        Transitions simulated and policy improvements made.
    qp : dict
        QP solve-time summary (monotone only; empty for ``online``).
    qp_solve_ms : ndarray
        Every QP solve time in ms, in order (monotone only; empty for ``online``).
    delta_mon : ndarray or None
        The monotonicity directions used (monotone only).
    timing : TimingReport or None
        Improvement lags and step latencies of an asynchronous / real-time run.
    config : LSPIConfig
    prototype : Policy
        A policy of the run's kind and structure; :meth:`policy` gives it the
        parameters of a snapshot.
    """

    algorithm: str
    times: np.ndarray
    params: np.ndarray
    grid: RBFGrid
    actions: np.ndarray
    input_low: np.ndarray
    input_high: np.ndarray
    seed: int | None
    wall_time_s: float
    n_steps: int
    n_improvements: int
    config: LSPIConfig
    prototype: Policy
    qp: dict[str, Any] = field(default_factory=dict)
    qp_solve_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    delta_mon: np.ndarray | None = None
    timing: TimingReport | None = None

    def policy(self, index: int = -1) -> Policy:
        """The policy of snapshot ``index`` (default the last)."""
        return self.prototype.with_parameters(self.params[index])


@dataclass
class RunRecord:
    """What a run has produced so far (kept when a plant fails mid-run)."""

    times: list[float] = field(default_factory=list)
    snaps: list[np.ndarray] = field(default_factory=list)
    n_improvements: int = 0
    steps_done: int = 0

    def snapshot(self, t: float, params: np.ndarray) -> None:
        """Record a copy of the policy parameters at simulated time ``t``."""
        self.times.append(t)
        self.snaps.append(params.copy())
