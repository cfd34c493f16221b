"""Scaling benchmark: learning on the 4-state cart-pole and the 6-state three-mass problem.

For each requested case it runs one learner for ``--duration`` simulated
seconds with the settings of :func:`lqrl.learning.defaults.config_for_problem`
and records the wall time, the LSTD-Q and QP time split, the QP statistics
(median, p99, failures, reused working sets), the peak resident memory, the
run-size estimate and the final score next to the saturated-LQR and zero-input
scores. Results are merged into ``benchmarks/scale.json`` (one entry per case).

    python benchmarks/scale.py --case cart_pole:monotone --duration 600
    python benchmarks/scale.py --case cart_pole:online --case cart_pole:monotone_rbf
    python benchmarks/scale.py --case three_mass:estimate

The record has wall and CPU time (``time.process_time``; the host may be shared).
One core: set ``OMP_NUM_THREADS=1`` (and the BLAS equivalents) before running,
as ``benchmarks/run.py`` does.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import lqrl  # noqa: E402
from lqrl.learning import lstdq  # noqa: E402
from lqrl.learning.algorithms import MonotoneOnlineLSPI, OnlineLSPI  # noqa: E402
from lqrl.learning.defaults import config_for_problem  # noqa: E402
from lqrl.learning.run_size import available_memory, estimate_run_size  # noqa: E402
from lqrl.problems.registry import PROBLEMS  # noqa: E402

OUT = Path(__file__).with_name("scale.json")


def _timed_solves() -> list[float]:
    """Wrap LSTDQ.solve to record its wall times (ms)."""
    times: list[float] = []
    original = lstdq.LSTDQ.solve

    def solve(self: lstdq.LSTDQ) -> np.ndarray:
        t0 = time.perf_counter()
        out = original(self)
        times.append((time.perf_counter() - t0) * 1e3)
        return out

    lstdq.LSTDQ.solve = solve  # type: ignore[method-assign]
    return times


def run_case(case: str, duration: float, seed: int) -> dict[str, Any]:
    """One benchmark case ``problem:kind``.

    ``kind`` is ``online``, ``monotone`` (the problem's default policy),
    ``monotone_lqr`` (LQR-seeded), ``monotone_rbf`` (the paper's RBF policy
    whatever the default) or ``estimate`` (the run-size estimate only)."""
    name, kind = case.split(":")
    entry = PROBLEMS[name]
    prob = entry.problem()
    overrides = {"monotone_lqr": {"init": "lqr"}, "monotone_rbf": {"policy": "rbf"}}
    cfg = config_for_problem(prob, duration=duration, sizes=entry.sizes,
                             algorithm="online" if kind == "online" else "monotone",
                             **overrides.get(kind, {}))
    monotone = kind != "online"
    size = estimate_run_size(cfg.sizes, prob.n_actions, prob.ninputs, cfg.n_samples,
                             int(duration / cfg.snapshot_interval) + 2, monotone)
    design = lqrl.discounted_lqr(prob)
    out: dict[str, Any] = {
        "case": case, "duration_s": duration, "seed": seed, "config": cfg.to_dict(),
        "run_size": size.describe(), "estimated_bytes": size.bytes,
        "available_bytes": available_memory(),
        "lqr_score": lqrl.score(prob, lambda x: design.policy(x, prob)),
        "zero_score": lqrl.score(prob, lambda x: np.zeros((len(x), prob.ninputs))),
    }
    if kind == "estimate":
        return out
    learner = (MonotoneOnlineLSPI if monotone else OnlineLSPI)(prob, cfg)
    solves = _timed_solves()
    t0, c0 = time.perf_counter(), time.process_time()
    result = learner.learn(duration, seed=seed)
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0
    out["lstdq_solve_s"] = float(np.sum(solves)) / 1e3
    out["lstdq_solve_median_ms"] = float(np.median(solves)) if solves else None
    if monotone:
        out["qp"] = result.qp
        out["qp_total_s"] = float(np.sum(result.qp_solve_ms)) / 1e3
    out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out["initial_score"] = lqrl.score(prob, result.policy(0))
    out["final_score"] = lqrl.score(prob, result.policy())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", action="append", required=True,
                        help="problem:kind, kind in online, monotone, monotone_lqr, "
                             "monotone_rbf, estimate")
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    data = json.loads(args.out.read_text()) if args.out.exists() else {}
    for case in args.case:
        res = run_case(case, args.duration, args.seed)
        data[f"{case}@{args.duration:g}s"] = res
        args.out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
        print(json.dumps({k: v for k, v in res.items() if k != "config"}))


if __name__ == "__main__":
    main()
