"""The QP backends of the monotone improvement compared on recorded runs.

Replays the QP sequence a recording of ``benchmarks/qp_replay.py --record`` holds
(every improvement's targets, the previous parameters and the solution lqrl
accepted, which passed the QP's KKT conditions to 1e-9: the exact active-set
solution) through each backend of :mod:`lqrl.learning.qp_backends`, alone and with
the hand-written working-set method in front
(:class:`lqrl.learning.active_set.WorkingSetBackend`, ``working-set+<backend>``;
:class:`lqrl.learning.active_set.ShortcutBackend`, ``shortcut+<backend>``).
Each backend is made once for the run's ``H`` and ``C``, as in a run, and given each
QP's linear term with the previous solution as its warm start.

Per QP it records the CPU time of the solve (``time.process_time``), and the
accuracy against the recorded solution ``ϑ*``: the constraint violation
``max(Cϑ, 0) / max(1, max|ϑ|)``, the objective of eq. (12) relative to ``ϑ*``'s,
``(f(ϑ) - f(ϑ*)) / f(ϑ*)``, and ``max|ϑ - ϑ*| / max(1, max|ϑ*|)``. A QP is
*accurate* when its violation is ≤ 1e-9 and ``|f(ϑ) - f(ϑ*)| / f(ϑ*)`` ≤ 1e-9.
Times are reported per repeat (median, p99, max over the QPs), their median over
the repeats, and each QP's fastest repeat (``best_of_repeats``), the figure least
disturbed by other work on a shared host. The load average at the start and the end
is recorded with the figures.

    python benchmarks/qp_replay.py --record /tmp/dc_motor_qp.pkl --case dc_motor
    python benchmarks/qp_libraries.py /tmp/dc_motor_qp.pkl --repeats 3
    python benchmarks/qp_libraries.py /tmp/cart_pole_qp.pkl --methods daqp working-set+daqp

Results are merged into ``benchmarks/qp_libraries.json`` under the recording's case
(``--label`` overrides it). One core: the BLAS thread counts are set to 1 before
numpy is imported.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

OUT = Path(__file__).with_name("qp_libraries.json")
ACCURACY = 1e-9
LIBRARIES = ("daqp", "osqp", "proxsuite", "qpoases")
METHODS = (*LIBRARIES, *(f"{wrapper}+{lib}" for wrapper in ("shortcut", "working-set")
                         for lib in LIBRARIES))


def _problem(rec: dict[str, Any]) -> tuple[Any, np.ndarray, int]:
    """The recording's fixed QP part, its RBF values at the samples and its inputs."""
    from lqrl.learning.monotone_fit import MonotonePolicyFit

    fit = MonotonePolicyFit(*rec["args"][:3], solver="daqp", reuse_active_set=False,
                            inside=rec["args"][5] if len(rec["args"]) > 5 else None)
    return fit.qp, np.asarray(fit.phi), fit.ninputs


def _make(method: str, qp: Any) -> Any:
    from lqrl.learning.active_set import ShortcutBackend, WorkingSetBackend
    from lqrl.learning.qp_backends import make_backend

    wrapper, _, library = method.rpartition("+")
    backend = make_backend(library, qp)
    if wrapper == "working-set":
        return WorkingSetBackend(qp, backend)
    if wrapper == "shortcut":
        return ShortcutBackend(qp, backend)
    return backend


def _summary(t: np.ndarray) -> dict[str, float]:
    return {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
            "max_ms": float(t.max())}


def run(path: Path, methods: list[str], repeats: int, limit: int | None,
        budget_s: float | None = None, save: Any = None) -> dict[str, Any]:
    """Every method on the recording's QPs, ``repeats`` times; a repeat stops after
    ``budget_s`` CPU seconds (its figures then cover the QPs it solved, marked
    ``complete: false``). ``save(out)`` is called after each method."""
    with open(path, "rb") as fh:
        rec = pickle.load(fh)
    calls = rec["calls"][:limit]
    qp, phi, m = _problem(rec)
    gs = [-2.0 * (phi.T @ t).T.reshape(-1) for t, _p, _s, _ok in calls]

    def objective(x: np.ndarray, t: np.ndarray) -> float:      # eq. (12)
        return float(np.sum((phi @ x.reshape(m, -1).T - t) ** 2))

    refs = [(s.reshape(-1), objective(s.reshape(-1), t)) for t, _p, s, _ok in calls]
    out: dict[str, Any] = {"case": rec["case"], "policy": rec.get("policy"),
                           "duration_s": rec["duration_s"], "seed": rec["seed"],
                           "qps": len(calls), "n": qp.n, "nc": qp.nc, "repeats": repeats,
                           "load_start": os.getloadavg()[0], "methods": {}}
    for method in methods:
        per_repeat, runs = [], []
        for _ in range(repeats):
            backend = _make(method, qp)
            times, viol, gap, diff = [], [], [], []
            failures = reused = 0
            spent = 0.0
            for (t, prev, _s, _ok), g, (xs, fs) in zip(calls, gs, refs):
                if budget_s is not None and spent > budget_s:
                    break
                x0 = prev.reshape(-1)
                c0 = time.process_time()
                sol = backend.solve(g, x0)
                if not sol.ok:                       # the fit's retry from a cold start
                    backend.reset()
                    sol = backend.solve(g, x0)
                times.append((time.process_time() - c0) * 1e3)
                spent += times[-1] / 1e3
                if not sol.ok:
                    failures += 1
                    continue
                reused += int(sol.reused)
                x = sol.x
                scale = max(1.0, float(np.abs(x).max()))
                viol.append(max(0.0, float((qp.constraints @ x).max(initial=0.0))) / scale)
                gap.append((objective(x, t) - fs) / abs(fs))
                diff.append(float(np.abs(x - xs).max()) / max(1.0, float(np.abs(xs).max())))
            tt = np.asarray(times)
            per_repeat.append(tt)
            v, gp = np.asarray(viol), np.asarray(gap)
            runs.append({**_summary(tt), "total_s": float(tt.sum() / 1e3),
                         "qps_solved": int(tt.size), "complete": tt.size == len(calls),
                         "failures": failures, "reused": reused,
                         "finder_solves": int(getattr(backend, "finder_solves", 0)),
                         "max_violation": float(v.max(initial=0.0)),
                         "max_rel_objective_gap": float(np.abs(gp).max(initial=0.0)),
                         "min_rel_objective_gap": float(gp.min(initial=0.0)),
                         "max_rel_param_diff": float(max(diff, default=0.0)),
                         "inaccurate": int(np.sum((v > ACCURACY) | (np.abs(gp) > ACCURACY)))})
            print(method, json.dumps(runs[-1]), flush=True)
        entry: dict[str, Any] = {"repeats": runs}
        for key in ("median_ms", "p99_ms", "max_ms", "total_s"):
            entry[key] = float(np.median([r[key] for r in runs]))
        for key in ("failures", "inaccurate", "max_violation", "max_rel_objective_gap",
                    "max_rel_param_diff"):
            entry[key] = max(r[key] for r in runs)
        entry["reused"] = runs[0]["reused"]
        entry["finder_solves"] = runs[0]["finder_solves"]
        entry["accurate"] = entry["failures"] == 0 and entry["inaccurate"] == 0
        entry["complete"] = all(r["complete"] for r in runs)
        size = min(t.size for t in per_repeat)
        entry["best_of_repeats"] = _summary(np.min([t[:size] for t in per_repeat], axis=0))
        out["methods"][method] = entry
        out["load_end"] = os.getloadavg()[0]
        if save is not None:
            save(out)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path, help="a qp_replay.py --record file")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--limit", type=int, default=None, help="only the first QPs")
    parser.add_argument("--budget", type=float, default=None,
                        help="CPU seconds per method and repeat (default: no limit)")
    parser.add_argument("--label", default=None, help="key in the JSON (default: the case)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()

    def save(result: dict[str, Any]) -> None:
        data = json.loads(args.out.read_text()) if args.out.exists() else {}
        label = args.label or result["case"]
        data.setdefault(label, {}).update({k: v for k, v in result.items()
                                           if k != "methods"})
        data[label]["cpu_count"] = os.cpu_count()
        data[label].setdefault("methods", {}).update(result["methods"])
        args.out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")

    result = run(args.recording, args.methods, args.repeats, args.limit, args.budget, save)
    print(json.dumps({k: {kk: vv for kk, vv in v.items() if kk not in ("repeats",)}
                      for k, v in result["methods"].items()}, indent=1))


if __name__ == "__main__":
    main()
