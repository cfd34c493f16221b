"""What :func:`lqrl.optimal` returns: the solution and the headroom report."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from lqrl.optimal.grid import StateGrid
from lqrl.optimal.policy import LookAheadPolicy
from lqrl.policies.tabulated import TabulatedPolicy

__all__ = ["OptimalReport", "OptimalResult"]


@dataclass(frozen=True)
class OptimalReport:
    """The DP reference beside the baselines, scored on the plant the DP solved.

    Scores are :func:`lqrl.score` (the problem's score states and horizon).

    Attributes
    ----------
    problem : str
    plant : str
        What the transitions were computed on.
    grid : tuple of int
        Nodes per state.
    levels : int
        Joint input levels of the DP.
    zero : float
        Score of ``u ≡ 0`` (saturated to the input box).
    saturated_lqr : float
        Score of the problem's saturated discounted LQR, ``sat(L x)``.
    dp : float
        Score of the DP's greedy policy: the one-step look-ahead where the
        dynamics batch-step, else the tabulated policy.
    dp_tabulated : float
        Score of the tabulated policy (:attr:`OptimalResult.policy`).
    dp_half : float or None
        ``dp`` of the same solve on the grid of half the resolution (the
        convergence check; None if not run).
    half_grid : tuple of int or None
        That grid's nodes per state.
    headroom : float
        ``dp - saturated_lqr``: what a learner can gain over the saturated LQR.
    headroom_percent : float
        ``100 headroom / |saturated_lqr|``.
    dp_policy : str
        ``"look-ahead"`` or ``"tabulated"``: the policy behind ``dp``.
    """

    problem: str
    plant: str
    grid: tuple[int, ...]
    levels: int
    zero: float
    saturated_lqr: float
    dp: float
    dp_tabulated: float
    dp_half: float | None
    half_grid: tuple[int, ...] | None
    headroom: float
    headroom_percent: float
    dp_policy: str

    @property
    def converged_change(self) -> float | None:
        """``dp - dp_half``: how much halving the resolution changes the DP score."""
        return None if self.dp_half is None else self.dp - self.dp_half

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON-ready values (plus ``converged_change``)."""
        out = asdict(self)
        out["grid"] = list(self.grid)
        out["half_grid"] = None if self.half_grid is None else list(self.half_grid)
        out["converged_change"] = self.converged_change
        return out

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON."""
        return json.dumps(self.to_dict(), indent=2)

    def table(self) -> str:
        """A short markdown table of the scores and the headroom."""
        grid = " × ".join(map(str, self.grid))
        rows = [("u ≡ 0", self.zero), ("saturated LQR", self.saturated_lqr),
                (f"DP {self.dp_policy}, {grid} grid, {self.levels} levels", self.dp),
                ("DP tabulated policy (exportable)", self.dp_tabulated)]
        if self.dp_half is not None and self.half_grid is not None:
            rows.append((f"DP {self.dp_policy}, half grid {' × '.join(map(str, self.half_grid))}",
                         self.dp_half))
        lines = [f"{self.problem} on {self.plant}", "", "| policy | score |", "|---|---|"]
        lines += [f"| {name} | {value:.2f} |" for name, value in rows]
        lines += ["", f"headroom over the saturated LQR: {self.headroom:+.2f} "
                  f"({self.headroom_percent:+.2f} %)"]
        if self.converged_change is not None:
            lines.append(f"convergence check: the half-resolution grid changes the DP score by "
                         f"{self.converged_change:+.2f}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def headroom(dp: float, lqr: float) -> tuple[float, float]:
    """``(dp - lqr, 100 (dp - lqr) / |lqr|)`` (the percentage nan for a zero LQR score)."""
    gain = dp - lqr
    return gain, (100.0 * gain / abs(lqr)) if lqr != 0 else math.nan


@dataclass(frozen=True)
class OptimalResult:
    """The optimal-control reference of a problem on a grid.

    Attributes
    ----------
    value : ndarray, shape grid.sizes
        The optimal value at the nodes (axis ``d`` along state ``d``).
    axes : list of ndarray
        The node coordinates per state.
    grid : StateGrid
    levels : ndarray, shape (L, m)
        The joint input levels.
    policy : TabulatedPolicy
        The greedy input at each node, interpolated: an lqrl policy (score,
        save, export).
    lookahead : LookAheadPolicy or None
        The one-step look-ahead greedy policy (None if the dynamics do not
        batch-step).
    iterations : int
        Greedy backups made.
    evaluation_sweeps : int
        Policy-evaluation sweeps made between them.
    residual : float
        ``‖T V - V‖∞`` of the last backup (below ``tol``).
    tol : float
    source : str
        What computed the transitions.
    table_bytes : int
        Memory of the transition table.
    transition_seconds, solve_seconds : float
        CPU time of the table and of the iteration.
    report : OptimalReport or None
        The scores and the headroom (None with ``report=False``).
    """

    value: np.ndarray
    axes: list[np.ndarray]
    grid: StateGrid
    levels: np.ndarray
    policy: TabulatedPolicy
    lookahead: LookAheadPolicy | None
    iterations: int
    evaluation_sweeps: int
    residual: float
    tol: float
    source: str
    table_bytes: int
    transition_seconds: float
    solve_seconds: float
    report: OptimalReport | None = None

    def value_at(self, x: np.ndarray) -> np.ndarray:
        """The interpolated value at states ``x`` (M, n): shape (M,)."""
        return self.grid.interpolate(self.value.ravel(), np.atleast_2d(x))

    def summary(self) -> dict[str, Any]:
        """Sizes, convergence and costs (and the report's fields), JSON-ready."""
        out: dict[str, Any] = {
            "grid": list(self.grid.sizes), "levels": int(self.levels.shape[0]),
            "iterations": self.iterations, "evaluation_sweeps": self.evaluation_sweeps,
            "residual": self.residual, "tol": self.tol, "source": self.source,
            "table_bytes": self.table_bytes,
            "transition_cpu_s": self.transition_seconds, "solve_cpu_s": self.solve_seconds}
        if self.report is not None:
            out["report"] = self.report.to_dict()
        return out
