"""Replay benchmark of the monotone policy QP (eq. 12) on a recorded learning run.

``--record PATH`` runs one seeded monotone learner (cart-pole 5⁴ grid by default,
the settings of :func:`lqrl.learning.defaults.config_for_problem`, ``--policy rbf``
to force the plain RBF policy) and stores the fit's construction arguments and
every improvement's ``(targets, previous, solution)``. ``--replay PATH`` solves
the same QP sequence again on a fresh
:class:`~lqrl.learning.monotone_fit.MonotonePolicyFit`, ``--repeats`` times, and
records per repeat the CPU time (``time.process_time``) of each ``fit`` call
(median, p99, max), the failures, the QPs solved on a reused working set and the
largest difference from the recorded solutions; ``best_of_repeats`` takes each
QP's fastest repeat, the figure least disturbed by other work on a shared host.
``--exact N`` also solves ``N`` QPs spread over the run with qpOASES alone
(``reuse_active_set=False``) and records the largest difference from it. Results
are merged into ``benchmarks/qp_replay.json`` under ``--label``.

    python benchmarks/qp_replay.py --record /tmp/cart_pole_qp.pkl --policy rbf
    python benchmarks/qp_replay.py --replay /tmp/cart_pole_qp.pkl --repeats 5 --exact 20

One core: ``OMP_NUM_THREADS=1`` (and the BLAS equivalents) are set before numpy
is imported. Run an older lqrl on the same recording by putting its source
first on ``PYTHONPATH``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

OUT = Path(__file__).with_name("qp_replay.json")


def record(path: Path, case: str, duration: float, seed: int,
           policy: str | None) -> dict[str, Any]:
    """Run one learner and pickle the fit's arguments and every improvement QP."""
    from lqrl.learning import monotone_fit
    from lqrl.learning.algorithms import MonotoneOnlineLSPI
    from lqrl.learning.defaults import config_for_problem
    from lqrl.problems.registry import PROBLEMS

    entry = PROBLEMS[case]
    prob = entry.problem()
    cfg = config_for_problem(prob, duration=duration, sizes=entry.sizes)
    if policy is not None:
        cfg = dataclasses.replace(cfg, policy=policy)
    made: dict[str, Any] = {}
    calls: list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]] = []
    cls = monotone_fit.MonotonePolicyFit
    init, fit = cls.__init__, cls.fit

    def recording_init(self: Any, *args: Any, **kwargs: Any) -> None:
        made.update(args=args, kwargs=kwargs)
        init(self, *args, **kwargs)

    def recording_fit(self: Any, targets: np.ndarray,
                      previous: np.ndarray) -> tuple[np.ndarray, bool]:
        x, ok = fit(self, targets, previous)
        calls.append((np.array(targets), np.array(previous), np.array(x), bool(ok)))
        return x, ok

    cls.__init__, cls.fit = recording_init, recording_fit  # type: ignore[method-assign]
    try:
        result = MonotoneOnlineLSPI(prob, cfg).learn(duration, seed=seed)
    finally:
        cls.__init__, cls.fit = init, fit   # type: ignore[method-assign]
    with open(path, "wb") as fh:
        pickle.dump({"case": case, "duration_s": duration, "seed": seed,
                     "policy": cfg.policy, **made,
                     "calls": calls}, fh)
    return {"recorded": str(path), "qps": len(calls), "qp": result.qp,
            "qp_total_s": float(np.sum(result.qp_solve_ms)) / 1e3}


def replay(path: Path, repeats: int, exact: int) -> dict[str, Any]:
    """Solve the recorded QP sequence again ``repeats`` times (and ``exact`` of them
    with qpOASES alone)."""
    from lqrl.learning.monotone_fit import MonotonePolicyFit

    with open(path, "rb") as fh:
        rec = pickle.load(fh)
    calls = rec["calls"]
    runs, per_qp = [], []
    for _ in range(repeats):
        fit = MonotonePolicyFit(*rec["args"], **rec["kwargs"])
        times: list[float] = []
        worst = 0.0
        for targets, previous, solution, _ok in calls:
            c0 = time.process_time()
            x, _ = fit.fit(targets, previous)
            times.append((time.process_time() - c0) * 1e3)
            worst = max(worst, float(np.abs(x - solution).max())
                        / max(1.0, float(np.abs(solution).max())))
        t = np.asarray(times)
        per_qp.append(t)
        runs.append({"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
                     "max_ms": float(t.max()), "total_s": float(t.sum() / 1e3),
                     "failures": fit.stats.failures, "reused": fit.stats.reused,
                     "max_rel_diff_from_recorded": worst})
        print(json.dumps(runs[-1]))
    out: dict[str, Any] = {"case": rec["case"], "duration_s": rec["duration_s"],
                           "seed": rec["seed"], "policy": rec.get("policy"),
                           "qps": len(calls), "repeats": runs}
    for key in ("median_ms", "p99_ms", "max_ms", "total_s"):
        out[key] = float(np.median([r[key] for r in runs]))
    out["failures"] = max(r["failures"] for r in runs)
    # each QP's fastest repeat: what is left of the time when other work on a shared
    # host interferes with some repeats
    best = np.min(per_qp, axis=0)
    out["best_of_repeats"] = {"median_ms": float(np.median(best)),
                              "p99_ms": float(np.percentile(best, 99)),
                              "max_ms": float(best.max())}
    if exact:
        args, kwargs = list(rec["args"]), dict(rec["kwargs"])
        if len(args) > 6:        # (grid, delta, samples, solver, options, inside, reuse)
            args[6] = False
        else:
            kwargs["reuse_active_set"] = False
        plain = MonotonePolicyFit(*args, **kwargs)
        fast = MonotonePolicyFit(*rec["args"], **rec["kwargs"])
        picks = set(np.linspace(0, len(calls) - 1, exact).round().astype(int).tolist())
        worst = 0.0
        for k, (targets, previous, _solution, _ok) in enumerate(calls):
            x, _ = fast.fit(targets, previous)
            if k in picks:
                ref, ok = plain.fit(targets, previous)
                if ok:
                    worst = max(worst, float(np.abs(x - ref).max())
                                / max(1.0, float(np.abs(ref).max())))
        out["exact_checked"] = len(picks)
        out["max_rel_diff_from_qpoases"] = worst
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", type=Path, help="run a learner and record its QPs here")
    parser.add_argument("--replay", type=Path, help="replay the QPs recorded here")
    parser.add_argument("--case", default="cart_pole", help="registry problem to record")
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policy", default=None,
                        help="policy kind to record with (default: the problem's)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--exact", type=int, default=0,
                        help="QPs also solved by qpOASES alone for the accuracy check")
    parser.add_argument("--label", default="current")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    if args.record is None and args.replay is None:
        parser.error("give --record PATH and/or --replay PATH")
    result: dict[str, Any] = {}
    if args.record is not None:
        result["record"] = record(args.record, args.case, args.duration, args.seed,
                                  args.policy)
    if args.replay is not None:
        result["replay"] = replay(args.replay, args.repeats, args.exact)
    data = json.loads(args.out.read_text()) if args.out.exists() else {}
    data[args.label] = result
    args.out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "repeats"}
                      for k, v in result.items()}))


if __name__ == "__main__":
    main()
