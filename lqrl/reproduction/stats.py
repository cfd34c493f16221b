"""Summary statistics of a reproduction: Student-t confidence intervals of means,
times to convergence, the representative run, and ``summary.json``'s content.

All functions take plain arrays or run records (see
:func:`lqrl.reproduction.runner.run_one`) and compute nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

from lqrl._validation import check_positive

__all__ = [
    "SCORE_TIMES",
    "WALL_CLOCK_KEYS",
    "algorithm_summary",
    "comparable",
    "curve_band",
    "curve_matrix",
    "mean_ci",
    "representative_run",
    "score_at",
    "time_to_within",
]

#: Keys of ``summary.json`` that hold wall-clock times or describe the machine
#: and executor: they differ between otherwise identical reproductions.
#: Per variant: ``wall_time_s`` and the QP times in ``qp``; at the top level
#: ``total_wall_time_s``, ``execution``, ``machine``, ``versions``.
WALL_CLOCK_KEYS: dict[str, tuple[str, ...]] = {
    "top": ("total_wall_time_s", "execution", "machine", "versions"),
    "algorithm": ("wall_time_s",),
    "qp": ("median_ms", "p99_ms", "max_ms"),
}

#: Simulated times (s) of the ``score_at_<t>s`` entries of a variant's summary:
#: the start, early learning, the paper's convergence time, and the paper's
#: comparison of the CI widths.
SCORE_TIMES: tuple[int, ...] = (0, 10, 50, 100)


def mean_ci(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict[str, Any]:
    """Mean and Student-t confidence interval of the mean (as in the paper).

    Parameters
    ----------
    values : array_like
        One value per run.
    confidence : float
        Confidence level of the interval.

    Returns
    -------
    dict
        ``mean``, ``ci95_low``, ``ci95_high`` (the bounds are ``None`` for a
        single value, where no interval exists).
    """
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        return {"mean": None, "ci95_low": None, "ci95_high": None}
    m = float(np.mean(x))
    if x.size < 2:
        return {"mean": m, "ci95_low": None, "ci95_high": None}
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * np.std(x, ddof=1)
                 / math.sqrt(x.size))
    return {"mean": m, "ci95_low": m - half, "ci95_high": m + half}


def curve_matrix(records: Sequence[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """Snapshot times (S,) and scores (runs, S) of records sharing one time grid."""
    times = np.asarray(records[0]["times"], dtype=float)
    scores = np.array([r["scores"] for r in records], dtype=float)
    return times, scores


def curve_band(scores: np.ndarray, confidence: float = 0.95) -> tuple[np.ndarray, ...]:
    """Mean curve and its Student-t band: ``(mean, low, high)``, each (S,).

    With a single run the band collapses onto the mean.
    """
    s = np.atleast_2d(np.asarray(scores, dtype=float))
    mean = s.mean(axis=0)
    n = s.shape[0]
    if n < 2:
        return mean, mean.copy(), mean.copy()
    half = stats.t.ppf(0.5 + confidence / 2, n - 1) * s.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, mean - half, mean + half


def time_to_within(times: np.ndarray, curve: np.ndarray, percent: float) -> float:
    """First snapshot time after which ``curve`` stays within ``percent`` % of its end.

    That is the smallest ``times[i]`` with ``|curve[j] - curve[-1]| <=
    percent / 100 * |curve[-1]|`` for every ``j >= i``.

    Parameters
    ----------
    times : array_like
        Snapshot times (s).
    curve : array_like
        Scores at ``times``.
    percent : float
        Tolerance in percent of the final score.

    """
    percent = check_positive("percent", percent)
    c = np.asarray(curve, dtype=float)
    inside = np.abs(c - c[-1]) <= percent / 100.0 * abs(c[-1])
    # inside[i:] all true  <=>  no False at index >= i
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else int(outside[-1]) + 1
    return float(np.asarray(times, dtype=float)[first])


def score_at(times: np.ndarray, scores: np.ndarray, t: float) -> dict[str, Any] | None:
    """Mean and CI of the scores at the snapshot time nearest to ``t``.

    ``None`` when the curves end more than half a snapshot interval before ``t``.
    """
    times = np.asarray(times, dtype=float)
    i = int(np.argmin(np.abs(times - t)))
    step = float(np.min(np.diff(times))) if times.size > 1 else 0.0
    if abs(times[i] - t) > step / 2:
        return None
    return {"time_s": float(times[i]), **mean_ci(np.asarray(scores)[:, i])}


def representative_run(final_scores: Sequence[float]) -> int:
    """Index of the run with the median final score (the lower median for an
    even count; ties go to the lower run index)."""
    f = np.asarray(final_scores, dtype=float)
    order = sorted(range(f.size), key=lambda i: (f[i], i))
    return order[(f.size - 1) // 2]


def algorithm_summary(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One variant's entry of ``summary.json``.

    Parameters
    ----------
    records : sequence of dict
        The variant's run records, in run order.

    Returns
    -------
    dict
        ``runs``; ``final_score``, ``wall_time_s`` (``mean``, ``ci95_low``,
        ``ci95_high``); ``score_at_<t>s`` for ``t`` in :data:`SCORE_TIMES`
        (``time_s``, mean and CI at the nearest snapshot, or ``None`` when the
        runs are shorter); ``mean_curve_min`` (``time_s`` and ``score`` of the
        lowest point of the mean curve); ``time_to_within_1pct_s`` and
        ``time_to_within_5pct_s`` (``mean_curve``: of the mean curve;
        ``per_run``: mean and CI over the runs' own times);
        ``representative_run``; ``n_improvements`` (mean per run); for the
        variants of the monotone algorithm ``qp`` (``median_ms``, ``p99_ms``,
        ``max_ms``, ``failures``, ``count`` over every QP solve of every run).
    """
    times, scores = curve_matrix(records)
    mean_curve = scores.mean(axis=0)
    out: dict[str, Any] = {
        "runs": len(records),
        "final_score": mean_ci(scores[:, -1]),
    }
    for t in SCORE_TIMES:
        out[f"score_at_{t}s"] = score_at(times, scores, float(t))
    low = int(np.argmin(mean_curve))
    out["mean_curve_min"] = {"time_s": float(times[low]), "score": float(mean_curve[low])}
    for pct in (1, 5):
        per_run = [time_to_within(times, s, pct) for s in scores]
        out[f"time_to_within_{pct}pct_s"] = {
            "mean_curve": time_to_within(times, mean_curve, pct),
            "per_run": mean_ci(per_run),
        }
    if all("scores_plant" in r for r in records):
        plant = np.array([r["scores_plant"] for r in records], dtype=float)
        out["final_score_plant"] = mean_ci(plant[:, -1])
    out["representative_run"] = representative_run(scores[:, -1])
    out["n_improvements"] = float(np.mean([r["n_improvements"] for r in records]))
    out["wall_time_s"] = mean_ci([r["wall_time_s"] for r in records])
    solve = np.concatenate([np.asarray(r["qp_solve_ms"], dtype=float) for r in records])
    if any(len(r["qp_solve_ms"]) or r["qp_failures"] for r in records):   # it solved QPs
        fails = int(sum(r["qp_failures"] for r in records))
        if solve.size:
            out["qp"] = {"median_ms": float(np.median(solve)),
                         "p99_ms": float(np.percentile(solve, 99)),
                         "max_ms": float(solve.max()), "failures": fails,
                         "count": int(solve.size)}
        else:
            out["qp"] = {"median_ms": None, "p99_ms": None, "max_ms": None,
                         "failures": fails, "count": 0}
    return out


def comparable(summary: dict[str, Any]) -> dict[str, Any]:
    """``summary`` without the wall-clock and machine fields (:data:`WALL_CLOCK_KEYS`).

    Two reproductions of the same configuration -- on any executor, with any
    number of workers, interrupted and resumed or not -- have equal
    ``comparable`` summaries.
    """
    out = {k: v for k, v in summary.items() if k not in WALL_CLOCK_KEYS["top"]}
    algos = {}
    for name, entry in summary.get("algorithms", {}).items():
        e = {k: v for k, v in entry.items() if k not in WALL_CLOCK_KEYS["algorithm"]}
        if "qp" in e:
            e["qp"] = {k: v for k, v in e["qp"].items() if k not in WALL_CLOCK_KEYS["qp"]}
        algos[name] = e
    out["algorithms"] = algos
    return out
