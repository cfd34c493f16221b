"""How long scoring a learning curve takes: the cart-pole 120 x 625 case and the DC motor.

Builds the 4-state cart-pole with a 5⁴ RBF grid (625 state RBFs), a
learning result of 120 seeded random snapshots for each kind of policy (the
monotone RBF policy, 625 parameters per input, and the greedy Q policy,
3 actions x 625), and 625 initial states (a 5⁴ grid over the state box).
Times :func:`lqrl.evaluation.scoring.learning_curve` in CPU seconds
(``time.process_time`` over all threads, and wall seconds, best of ``--repeat``)
on ``NUMBA_NUM_THREADS`` threads (default 1 here; the scorer runs blocks of
rollouts on that many threads), and the same for the DC motor's learning
curve of a reproduce-sized run (its own X0, 45 states). The goal is the
cart-pole case in at most 5 s on this 2-core machine. Records the 1-minute
load average before and after (the machine may be shared).

The scores must not change: ``score_differences`` compares the compiled
scores with the numpy path's (every snapshot's ``stacked_inputs``, step by
step: the scores of the scorer before it was compiled) on every tenth
cart-pole snapshot and on every snapshot of the DC motor, the two-inertia
drive, the three-mass chain and the pendulum's linear model with its angle
wrapped (random monotone, LQR-plus and greedy snapshots), and reports the
largest absolute difference of a score (the goal: at most 1e-9). Prints the
figures and writes them to ``benchmarks/scoring.json``.

Usage::

    python benchmarks/scoring.py [--snapshots 120] [--repeat 3] [--general]
                                 [--before OLD.json] [--route NAME=RUN.json ...]

``--general`` also times the general (numpy, step-by-step) path on the same
data, forced by scoring on a plant without the compiled capability; it takes
minutes on the cart-pole. ``--before`` copies the figures of an earlier run of
this script (e.g. at the commit before the compiled scorer) into the report;
each ``--route NAME=RUN.json`` copies another run (a variant of the scorer, or
another thread count) under ``routes[NAME]``, so one file holds the figures
measured one after the other under the same load.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from lqrl.learning.basis import RBFGrid, StateActionBasis  # noqa: E402
from lqrl.learning.config import LSPIConfig  # noqa: E402
from lqrl.learning.results import LearningResult  # noqa: E402
from lqrl.policies.base import Policy  # noqa: E402
from lqrl.policies.greedy import GreedyQPolicy  # noqa: E402
from lqrl.policies.monotone import MonotoneRBFPolicy  # noqa: E402
from lqrl.problems.problem import Problem, grid_states  # noqa: E402
from lqrl.problems.registry import PROBLEMS  # noqa: E402

HERE = Path(__file__).resolve().parent


def snapshots(problem: Problem, sizes: tuple[int, ...], kind: str, count: int,
              seed: int = 0, periodic: tuple[bool, ...] | None = None) -> LearningResult:
    """A learning result of ``count`` seeded random snapshots of a ``kind`` policy.

    Monotone: ``ϑ`` uniform on twice the input box (so some inputs saturate);
    greedy: ``θ`` standard normal. The first snapshot is all zeros, as a run's is.
    """
    grid = RBFGrid(problem.state_low, problem.state_high, sizes, periodic=periodic)
    rng = np.random.default_rng(seed)
    proto: Policy
    if kind == "monotone":
        proto = MonotoneRBFPolicy(grid, np.zeros((problem.ninputs, grid.size)),
                                  problem.input_low, problem.input_high, problem.actions)
        span = problem.input_high - problem.input_low
        params = rng.uniform(-span, span, (count, grid.size, problem.ninputs))
        params = np.ascontiguousarray(params.transpose(0, 2, 1))
    else:
        proto = GreedyQPolicy(StateActionBasis(grid, problem.actions),
                              np.zeros(problem.n_actions * grid.size),
                              problem.input_low, problem.input_high)
        params = rng.standard_normal((count, problem.n_actions, grid.size))
    params[0] = 0.0
    return LearningResult(kind, np.arange(count, dtype=float), params, grid,
                          np.asarray(problem.actions), problem.input_low, problem.input_high,
                          seed, 0.0, 0, 0, LSPIConfig(sizes=sizes), proto)


class _Opaque:
    """The problem's linear plant behind the bare Plant protocol plus batch steps
    (no compiled capability): scoring on it takes the general path."""

    def __init__(self, problem: Problem) -> None:
        self._p = problem
        self.dt = problem.dt

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        return np.clip(x @ self._p.A.T + u @ self._p.B.T, self._p.state_low,
                       self._p.state_high)

    def reset(self, x0: np.ndarray) -> np.ndarray:  # pragma: no cover - not used
        raise NotImplementedError

    def step(self, u: np.ndarray) -> np.ndarray:  # pragma: no cover - not used
        raise NotImplementedError

    def close(self) -> None:
        pass


def cpu_time(fn: Any, repeat: int) -> tuple[float, Any]:
    """Best CPU time of ``repeat`` calls of ``fn`` and its last value (the best wall
    time of the same calls in :data:`WALL`)."""
    best, out, wall = np.inf, None, np.inf
    for _ in range(repeat):
        t0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        best = min(best, time.process_time() - t0)
        wall = min(wall, time.perf_counter() - w0)
    WALL[0] = wall
    return best, out


#: Wall seconds of the last :func:`cpu_time` (numba's threads share the CPU time).
WALL = [0.0]


def thread_pairs(problem: Problem, x0: np.ndarray, count: int, pairs: int) -> dict[str, Any]:
    """The cart-pole cases on 1 then 2 threads, ``pairs`` times in turn: CPU and wall
    seconds of each call and the median ratio of the wall times (1 thread / 2)."""
    import numba

    from lqrl.evaluation.scoring import learning_curve

    out: dict[str, Any] = {}
    saved = numba.config.NUMBA_NUM_THREADS
    try:
        for kind in ("monotone", "greedy"):
            result = snapshots(problem, (5, 5, 5, 5), kind, count)
            rows = []
            for _ in range(pairs):
                row: dict[str, float] = {}
                for threads in (1, 2):
                    # the scorer reads this setting; setting it launches no threads
                    numba.config.NUMBA_NUM_THREADS = threads
                    row[f"cpu_s_{threads}"] = cpu_time(
                        lambda r=result: learning_curve(problem, r, x0=x0), 1)[0]
                    row[f"wall_s_{threads}"] = WALL[0]
                row["load_average_1min"] = os.getloadavg()[0]
                rows.append(row)
                print(f"cart_pole {kind:8s} 1 thread {row['wall_s_1']:.3f} s wall "
                      f"({row['cpu_s_1']:.3f} s CPU), 2 threads {row['wall_s_2']:.3f} s wall "
                      f"({row['cpu_s_2']:.3f} s CPU), load {row['load_average_1min']:.1f}",
                      flush=True)
            ratios = [r["wall_s_1"] / r["wall_s_2"] for r in rows]
            out[kind] = {"pairs": rows, "median_wall_ratio": float(np.median(ratios))}
    finally:
        numba.config.NUMBA_NUM_THREADS = saved
    return out


def _numpy_scores(problem: Problem, result: LearningResult, x0: np.ndarray | None,
                  plant: Any = None) -> np.ndarray:
    """Scores by the numpy batch: every snapshot's ``stacked_inputs``, step by step."""
    from lqrl.evaluation.scoring import discounted_returns, horizon

    states = problem.eval_states if x0 is None else x0
    params = result.params
    x_init = np.broadcast_to(states, (params.shape[0], *states.shape))

    def act(x: np.ndarray) -> np.ndarray:
        return problem.saturate_input(result.prototype.stacked_inputs(params, x))

    return discounted_returns(problem, x_init, act, horizon(problem), plant).mean(axis=1)


def _lqr_plus(problem: Problem, sizes: tuple[int, ...], count: int, seed: int,
              periodic: tuple[bool, ...] | None = None) -> LearningResult:
    """Seeded random LQR-plus snapshots (the LQR gain plus a correction of a quarter of
    the input span)."""
    import lqrl
    from lqrl.policies.lqr_plus import LQRPlusRBFPolicy

    grid = RBFGrid(problem.state_low, problem.state_high, sizes, periodic=periodic)
    span = (problem.input_high - problem.input_low) / 4
    proto = LQRPlusRBFPolicy(grid, np.zeros((problem.ninputs, grid.size)),
                             lqrl.discounted_lqr(problem).L, problem.input_low,
                             problem.input_high, problem.actions)
    rng = np.random.default_rng(seed)
    params = np.ascontiguousarray(
        rng.uniform(-span, span, (count, grid.size, problem.ninputs)).transpose(0, 2, 1))
    params[0] = 0.0
    return LearningResult("lqr_plus", np.arange(count, dtype=float), params, grid,
                          np.asarray(problem.actions), problem.input_low, problem.input_high,
                          seed, 0.0, 0, 0, LSPIConfig(sizes=sizes), proto)


def _linear_pendulum() -> Problem:
    """The pendulum's linear model with its angle wrapped (no plant factory): an
    unstable model (1.052 per step) whose rollouts amplify any difference of an input."""
    p = PROBLEMS["pendulum_swingup"].problem()
    return Problem(p.system, p.Q, p.R, p.gamma, p.state_low, p.state_high, p.input_low,
                   p.input_high, p.actions, eval_states=p.eval_states, name="pendulum_linear",
                   periodic=p.periodic)


def score_differences(cart_pole: Problem, x0: np.ndarray, count: int) -> dict[str, Any]:
    """Largest absolute score difference, compiled scorer against the numpy path, per
    case and over all (see the module's docstring)."""
    from lqrl.evaluation.scoring import learning_curve

    out: dict[str, Any] = {}
    for kind in ("monotone", "greedy"):
        result = snapshots(cart_pole, (5, 5, 5, 5), kind, count)
        pick = np.arange(0, count, 10)
        sub = LearningResult(kind, result.times[pick], result.params[pick], result.grid,
                             result.actions, result.input_low, result.input_high, 0, 0.0, 0,
                             0, result.config, result.prototype)
        fast = learning_curve(cart_pole, sub, x0=x0)[1]
        out[f"cart_pole/{kind}"] = float(np.max(np.abs(fast - _numpy_scores(cart_pole, sub,
                                                                           x0))))
    pend = _linear_pendulum()
    cases = [(name, PROBLEMS[name].problem(), sizes, None)
             for name, sizes in (("dc_motor", (9, 9)), ("two_inertia", (5, 5, 5)),
                                 ("three_mass", (3, 3, 3, 4, 4, 4)))]
    cases.append(("pendulum_linear", pend, (11, 11), (True, False)))
    for name, problem, sizes, periodic in cases:
        for kind in ("monotone", "greedy", "lqr_plus"):
            if kind == "lqr_plus":
                if periodic:
                    continue
                result = _lqr_plus(problem, sizes, 40, seed=3)
            else:
                result = snapshots(problem, sizes, kind, 40, seed=3, periodic=periodic)
            fast = learning_curve(problem, result)[1]
            plant = problem.plant() if periodic else None   # wraps the angle
            try:
                slow = _numpy_scores(problem, result, None, plant)
            finally:
                if plant is not None:
                    plant.close()
            out[f"{name}/{kind}"] = float(np.max(np.abs(fast - slow)))
    out["max"] = max(out.values())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--snapshots", type=int, default=120)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--general", action="store_true",
                    help="also time the general path (slow on the cart-pole)")
    ap.add_argument("--out", type=Path, default=HERE / "scoring.json")
    ap.add_argument("--before", type=Path, default=None,
                    help="a JSON report of this script from an earlier commit, to include")
    ap.add_argument("--route", action="append", default=[], metavar="NAME=RUN.json",
                    help="include another run of this script under routes[NAME]")
    ap.add_argument("--note", default="", help="what this run measures (kept in the report)")
    ap.add_argument("--pairs", type=int, default=0,
                    help="also time the cart-pole cases on 1 and on 2 threads, alternately, "
                         "this many times (same invocation: the ratio under the same load)")
    ap.add_argument("--no-differences", action="store_true",
                    help="skip the comparison of the scores with the numpy path")
    args = ap.parse_args(argv)
    routes = {}
    for item in args.route:
        name, sep, path = item.partition("=")
        if not sep or not name:
            ap.error(f"--route: expected NAME=RUN.json, got {item!r}")
        routes[name] = json.loads(Path(path).read_text())

    import numba

    from lqrl.evaluation.scoring import horizon, learning_curve

    report: dict[str, Any] = {"snapshots": args.snapshots, "repeat": args.repeat,
                              "clock": "time.process_time (all threads) and perf_counter, "
                                       "best of repeat",
                              "numba_threads": int(numba.config.NUMBA_NUM_THREADS),
                              "note": args.note, "goal": "cart_pole 120 x 625 <= 5 s",
                              "load_average_1min": os.getloadavg()[0], "cases": {}}
    cp = PROBLEMS["cart_pole"].problem()
    x0 = grid_states([np.linspace(lo, hi, 5) for lo, hi in zip(cp.state_low, cp.state_high)])
    dc = PROBLEMS["dc_motor"].problem()
    cases = [("cart_pole", cp, (5, 5, 5, 5), x0), ("dc_motor", dc, (9, 9), None)]
    for name, problem, sizes, states in cases:
        for kind in ("monotone", "greedy"):
            result = snapshots(problem, sizes, kind, args.snapshots)
            learning_curve(problem, result, x0=states[:2] if states is not None else None)
            secs, (_, fast) = cpu_time(
                lambda p=problem, r=result, s=states: learning_curve(p, r, x0=s), args.repeat)
            m = len(problem.eval_states if states is None else states)
            entry: dict[str, Any] = {"states": m, "horizon": horizon(problem),
                                     "rbfs": int(np.prod(sizes)), "cpu_s": secs,
                                     "wall_s": WALL[0],
                                     "mean_score": float(fast.mean())}
            if args.general:
                g_secs, (_, slow) = cpu_time(
                    lambda p=problem, r=result, s=states: learning_curve(p, r, x0=s,
                                                                         plant=_Opaque(p)), 1)
                entry["general_cpu_s"] = g_secs
                entry["max_rel_diff"] = float(np.max(np.abs(fast - slow) / np.abs(slow)))
            report["cases"][f"{name}/{kind}"] = entry
            print(f"{name:9s} {kind:8s} {args.snapshots} snapshots x {m} states, "
                  f"K={entry['horizon']}: {secs:.3f} s CPU, {WALL[0]:.3f} s wall"
                  + (f"  (general path {entry['general_cpu_s']:.3f} s, max rel diff "
                     f"{entry['max_rel_diff']:.1e})" if args.general else ""), flush=True)
    if args.pairs:
        report["threads_1_vs_2"] = thread_pairs(cp, x0, args.snapshots, args.pairs)
    if not args.no_differences:
        from lqrl.evaluation.batch import exp_is_numpys

        report["exp_is_numpys"] = exp_is_numpys()
        report["max_abs_score_difference"] = diffs = score_differences(cp, x0, args.snapshots)
        print("max |score difference|, compiled scorer against the numpy path: "
              + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()), flush=True)
    report["load_average_1min_after"] = os.getloadavg()[0]
    if args.before is not None:
        report["before"] = json.loads(args.before.read_text())
    if routes:
        report["routes"] = routes
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
