"""What a learning run returns, and what it has produced so far."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from lqrl.learning.basis import RBFGrid
from lqrl.learning.config import LSPIConfig
from lqrl.policies.base import Policy

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.asynchronous import TimingReport

__all__ = ["LearningResult", "RunRecord"]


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
