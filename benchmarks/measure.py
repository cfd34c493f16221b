"""Measurements that ``benchmarks/run.py`` runs in child processes, one core each.

Every measurement runs in its own Python process started by ``run.py`` with
the BLAS/OpenMP thread counts pinned to 1 in its environment (see
:data:`SINGLE_THREAD_ENV`), so numpy, scipy and CasADi's solvers see one
thread from the moment they are imported. This module imports only the
standard library at the top and sets the same variables again before it
imports numpy, so running it by hand is single-threaded too.

Usage (internal; ``run.py`` builds these command lines)::

    python benchmarks/measure.py learn  SPEC_JSON RESULT_JSON
    python benchmarks/measure.py replay SPEC_JSON RESULT_JSON

``learn`` times one learning run (:meth:`lqrl.learning.loop.OnlineLSPI.learn` or
:meth:`lqrl.learning.loop.MonotoneOnlineLSPI.learn`) and, if asked, records every
policy-improvement QP of the run. ``replay`` solves a recorded sequence of QPs
again with several CasADi conic plugins. Results are written as JSON to
``RESULT_JSON``; ``replay`` rewrites it after every plugin, so a plugin that
crashes the process leaves the results of the others behind.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

#: Environment that limits every threading runtime numpy/scipy may load to one thread.
SINGLE_THREAD_ENV: dict[str, str] = {
    name: "1"
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                 "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS")
}


#: Replay entries beyond the plain plugin names (which use lqrl's default options and
#: call the solver for every QP): label -> (plugin, CasADi options or None for lqrl's
#: defaults, whether the fit re-solves on the previous active set first).
VARIANTS: dict[str, tuple[str, dict[str, Any] | None, bool]] = {
    "qpoases+reuse": ("qpoases", None, True),          # lqrl's default configuration
    "qpoases:sparse+reuse": ("qpoases", {"printLevel": "none", "numRefinementSteps": 0,
                                         "enableNZCTests": False, "sparse": True}, True),
    "qpoases:sparse": ("qpoases", {"printLevel": "none", "numRefinementSteps": 0,
                                   "enableNZCTests": False, "sparse": True}, False),
    "qpoases:refined": ("qpoases", {"printLevel": "none"}, False),   # qpOASES' defaults
    "osqp:eps1e-6": ("osqp", {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                                       "max_iter": 20000}}, False),
}


def resolve(label: str) -> tuple[str, dict[str, Any] | None, bool]:
    """``(plugin, options, reuse_active_set)`` of a replay entry: a plugin name (the
    solver alone, lqrl's options) or a :data:`VARIANTS` label."""
    if label in VARIANTS:
        plugin, options, reuse = VARIANTS[label]
        return plugin, (None if options is None else dict(options)), reuse
    return label, None, False


def pin_threads() -> bool:
    """Set :data:`SINGLE_THREAD_ENV` in this process.

    Returns
    -------
    bool
        Whether numpy was still unimported, i.e. whether the setting is
        guaranteed to reach the BLAS library.
    """
    os.environ.update(SINGLE_THREAD_ENV)
    return "numpy" not in sys.modules


def warm_up(learner_cls: Any, problem: Any, seed: int = 0) -> float:
    """Run one 1.5-s trial in this process; returns its wall time (s).

    It loads numba's cached compiled loop (or compiles it): the per-process
    cost that a 20-run ``lqrl reproduce`` pays once per worker, kept out of
    the timed runs. The seed is offset so the warm-up shares no draws with
    the timed run of ``seed``.
    """
    t0 = time.perf_counter()
    learner_cls(problem).learn(1.5, seed=seed + 1000)
    return time.perf_counter() - t0


def write_json(path: str | os.PathLike, data: dict[str, Any]) -> None:
    """Write ``data`` to ``path`` as indented JSON, atomically."""
    tmp = Path(f"{path}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


# -- learn ------------------------------------------------------------------------------


class _QPRecorder:
    """Records the arguments and results of every ``MonotonePolicyFit.fit`` call.

    The class method is wrapped for the lifetime of this process only; no
    library file is touched. The recording keeps the fit object of the first
    call (its grid, monotonicity directions and state samples define the QP).
    """

    def __init__(self) -> None:
        from lqrl.learning.monotone_fit import MonotonePolicyFit

        self.fit_object: Any = None
        self.targets: list[Any] = []
        self.previous: list[Any] = []
        self.params: list[Any] = []
        self.ok: list[bool] = []
        self.others = 0          # calls from a second fit object (not expected)
        original = MonotonePolicyFit.fit
        recorder = self

        def recording_fit(fit_self: Any, targets: Any, previous: Any) -> Any:
            import numpy as np

            t_copy, p_copy = np.array(targets, dtype=float), np.array(previous, dtype=float)
            params, ok = original(fit_self, targets, previous)
            if recorder.fit_object is None:
                recorder.fit_object = fit_self
            if fit_self is recorder.fit_object:
                recorder.targets.append(t_copy)
                recorder.previous.append(p_copy)
                recorder.params.append(np.array(params, dtype=float))
                recorder.ok.append(bool(ok))
            else:
                recorder.others += 1
            return params, ok

        MonotonePolicyFit.fit = recording_fit  # type: ignore[method-assign]

    def save(self, path: str) -> dict[str, Any]:
        """Write the recording as ``.npz``; returns its description."""
        import numpy as np

        fit = self.fit_object
        if fit is None:
            raise RuntimeError("no MonotonePolicyFit.fit call was recorded: the learner no "
                               "longer calls it, so benchmarks/measure.py must be updated")
        grid = fit.grid
        np.savez(path, low=grid.low, high=grid.high, sizes=np.asarray(grid.sizes),
                 widths=grid.widths, delta=fit.delta, samples=fit.samples,
                 targets=np.stack(self.targets), previous=np.stack(self.previous),
                 params=np.stack(self.params), ok=np.asarray(self.ok),
                 solver=np.asarray(fit.solver))
        return {"n_qps": len(self.targets), "n_samples": int(fit.samples.shape[0]),
                "n_vars": int(np.prod(self.previous[0].shape)),
                "n_constraints": int(fit.constraints.shape[0]), "solver": str(fit.solver),
                "failures_in_run": int(len(self.ok) - sum(self.ok)),
                "calls_from_other_fit_objects": self.others}


def learn(spec: dict[str, Any]) -> dict[str, Any]:
    """Time one learning run of ``spec["algorithm"]`` for ``spec["duration"]`` seconds.

    Parameters
    ----------
    spec : dict
        ``algorithm`` ("monotone" or "online"), ``duration`` (s), ``seed``,
        ``record`` (path of a ``.npz`` to record the QPs into, or None),
        ``evaluate`` (also time :func:`lqrl.evaluation.scoring.learning_curve`) and
        ``warmup`` (default True: run one 1.5-s trial in the same process first
        and report its wall time as ``warmup_wall_s``).

    Returns
    -------
    dict
        ``wall_time_s`` (the learner's own figure), ``outer_wall_s`` and
        ``cpu_s`` around :meth:`learn`, step and improvement counts, the QP
        summary and every QP solve time (monotone), the evaluation time and
        final score, and the recording's description if one was made.
    """
    from lqrl import MonotoneOnlineLSPI, OnlineLSPI, dc_motor_problem, learning_curve

    problem = dc_motor_problem()
    cls = {"monotone": MonotoneOnlineLSPI, "online": OnlineLSPI}[spec["algorithm"]]
    warmup = warm_up(cls, problem, int(spec["seed"])) if spec.get("warmup", True) else None
    recorder = _QPRecorder() if spec.get("record") else None   # the timed run's QPs only
    learner = cls(problem)
    c0, t0 = time.process_time(), time.perf_counter()
    result = learner.learn(float(spec["duration"]), seed=int(spec["seed"]))
    outer, cpu = time.perf_counter() - t0, time.process_time() - c0
    out: dict[str, Any] = {
        "algorithm": result.algorithm, "duration_s": float(spec["duration"]),
        "seed": int(spec["seed"]), "wall_time_s": float(result.wall_time_s),
        "warmup_wall_s": warmup,
        "outer_wall_s": outer, "cpu_s": cpu, "n_steps": int(result.n_steps),
        "n_improvements": int(result.n_improvements),
        "qp": {k: (float(v) if isinstance(v, float) else v) for k, v in result.qp.items()},
        "qp_solve_ms": [float(v) for v in result.qp_solve_ms],
        "qp_solver": (getattr(getattr(result, "config", None), "qp_solver", None)
                      if result.algorithm == "monotone" else None),
    }
    if spec.get("evaluate", True):
        t0 = time.perf_counter()
        _, scores = learning_curve(problem, result)
        out["eval_time_s"] = time.perf_counter() - t0
        out["final_score"] = float(scores[-1])
    if recorder is not None:
        out["recording"] = recorder.save(spec["record"])
    out["blas_threads"] = _blas_threads()
    return out


def _blas_threads() -> list[list[Any]] | None:
    """``[library, threads]`` of every BLAS/OpenMP runtime loaded (None without threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    return [[i.get("internal_api"), i.get("num_threads")] for i in threadpool_info()]


# -- replay -----------------------------------------------------------------------------


def _find_conic(fit: Any) -> Any:
    """The CasADi function a fit object calls (found by type, not by attribute name)."""
    import casadi

    for value in vars(getattr(fit, "backend", fit)).values():
        if isinstance(value, casadi.Function):
            return value
    return None


def _percentile(values: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(values, q)) if values else float("nan")


def _summary(values: list[float]) -> dict[str, float]:
    import numpy as np

    if not values:
        nan = float("nan")
        return {"median": nan, "p99": nan, "max": nan, "mean": nan}
    return {"median": float(np.median(values)), "p99": _percentile(values, 99),
            "max": float(np.max(values)), "mean": float(np.mean(values))}


def _replay_one(plugin: str, rec: Any, grid: Any, reference: dict[str, Any] | None,
                time_limit_s: float, options: dict[str, Any] | None = None,
                reuse: bool = False) -> tuple[dict[str, Any], dict[str, Any]]:
    """Solve the recorded QPs with ``plugin`` (``options``: None for lqrl's defaults;
    ``reuse``: re-solve on the previous active set first, as lqrl's runs do).

    Returns
    -------
    report, solutions : dict
    """
    import numpy as np

    from lqrl.learning.monotone_fit import MonotonePolicyFit

    t0 = time.perf_counter()
    # a CasADi plugin by name: lqrl's own "osqp" and "daqp" are the libraries' native APIs
    solver = plugin if plugin == "qpoases" else f"casadi:{plugin}"
    fit = MonotonePolicyFit(grid, rec["delta"], rec["samples"], solver, options,
                            reuse_active_set=reuse)
    build_ms = (time.perf_counter() - t0) * 1e3
    phi = grid(rec["samples"])
    constraints = fit.constraints
    targets, previous = rec["targets"], rec["previous"]
    n = targets.shape[0]
    call_ms: list[float] = []
    lib_ms: list[float] = []
    solver_ms: list[float] = []
    prepost_ms: list[float] = []
    iters: list[float] = []
    solver_flags: list[bool] = []
    objectives, params_all, oks = [], [], []
    violation = 0.0
    messages: list[str] = []
    started = time.perf_counter()
    for i in range(n):
        if time.perf_counter() - started > time_limit_s:
            break
        reused_before = fit.stats.reused
        t = time.perf_counter()
        params, ok = fit.fit(targets[i], previous[i])
        call_ms.append((time.perf_counter() - t) * 1e3)
        solver_flags.append(fit.stats.reused == reused_before)
        solve_ms = getattr(getattr(fit, "stats", None), "solve_ms", None)
        if solve_ms:
            lib_ms.append(float(solve_ms[-1]))
        conic = _find_conic(fit)      # looked up each time: a fit may rebuild its conic
        # a QP solved on the previous active set did not call the conic: no solver stats
        stats = conic.stats() if conic is not None and fit.stats.reused == reused_before \
            else {}
        if stats.get("n_call_solver", 0) and "t_wall_solver" in stats:
            solver_ms.append(float(stats["t_wall_solver"]) * 1e3)
            prepost_ms.append((float(stats.get("t_wall_preprocessing", 0.0))
                               + float(stats.get("t_wall_postprocessing", 0.0))) * 1e3)
        if "iter_count" in stats:
            iters.append(float(stats["iter_count"]))
        if not ok and len(messages) < 5:
            messages.append(f"QP {i}: {stats.get('return_status', 'failed')}")
        params = np.asarray(params, dtype=float)
        tgt = np.reshape(targets[i], (phi.shape[0], -1))
        objectives.append(float(np.sum((phi @ params.reshape(tgt.shape[1], -1).T - tgt) ** 2)))
        if constraints.shape[0]:
            violation = max(violation, float(np.max(constraints @ params.reshape(-1))))
        params_all.append(params)
        oks.append(bool(ok))
    done = len(call_ms)
    report: dict[str, Any] = {
        "n_qps": done, "complete": done == n, "build_ms": build_ms,
        "call_ms": _summary(call_ms), "failures": int(done - sum(oks)),
        "max_constraint_violation": violation,
        "iterations": _summary(iters),
        "failure_messages": messages,
        "cold_restarts": int(getattr(getattr(fit, "stats", None), "cold_restarts", 0)),
        "reuse_active_set": reuse, "reused": int(fit.stats.reused),
    }
    if reuse:
        report["solver_calls_ms"] = _summary([c for c, it in zip(call_ms, solver_flags)
                                              if it])
    if lib_ms:
        report["lib_solve_ms"] = _summary(lib_ms)
    if iters and len(iters) == len(call_ms) and not reuse:
        zero = [c for c, it in zip(call_ms, iters) if it == 0]
        report["zero_iteration_calls"] = {"count": len(zero), "call_ms": _summary(zero)}
    if solver_ms:
        report["solver_wall_ms"] = _summary(solver_ms)
        report["casadi_prepost_ms"] = _summary(prepost_ms)
        outer = lib_ms or call_ms
        report["casadi_overhead_ms"] = _summary([c - s for c, s in zip(outer, solver_ms)])
    if lib_ms:
        report["fit_overhead_ms"] = _summary([c - s for c, s in zip(call_ms, lib_ms)])
    if done < n:
        report["note"] = f"stopped after {time_limit_s:.0f} s ({done} of {n} QPs)"
    # deviations from the reference (qpOASES), over the QPs both solved successfully
    if reference is not None:
        both = [i for i in range(min(done, len(reference["ok"])))
                if oks[i] and reference["ok"][i]]
        if both:
            obj_ref = np.asarray(reference["objective"])[both]
            obj = np.asarray(objectives)[both]
            par_ref = np.stack([reference["params"][i] for i in both])
            par = np.stack([params_all[i] for i in both])
            report["vs_qpoases"] = {
                "compared": len(both),
                "max_abs_objective_diff": float(np.max(np.abs(obj - obj_ref))),
                "max_rel_objective_diff": float(np.max(np.abs(obj - obj_ref)
                                                       / np.maximum(np.abs(obj_ref), 1e-12))),
                "min_objective_diff": float(np.min(obj - obj_ref)),
                "max_abs_param_diff": float(np.max(np.abs(par - par_ref))),
            }
    # faithfulness of the replay: the same plugin as in the run gives the run's solutions
    if plugin == str(rec["solver"]) and options is None and reuse:
        m = min(done, rec["params"].shape[0])
        report["max_abs_param_diff_vs_run"] = float(
            np.max(np.abs(np.stack(params_all[:m]) - rec["params"][:m]))) if m else float("nan")
    return report, {"objective": objectives, "params": params_all, "ok": oks}


def replay(spec: dict[str, Any], result_path: str) -> dict[str, Any]:
    """Solve a recorded QP sequence with each plugin of ``spec["plugins"]`` in turn.

    Parameters
    ----------
    spec : dict
        ``recording`` (the ``.npz`` written by :func:`learn`), ``plugins``
        (plugin names or :data:`VARIANTS` labels, ``"qpoases"`` first: with
        lqrl's default options it is the reference of the deviations),
        ``reference`` (``.npz`` path where the qpOASES solutions are kept, so
        a restarted replay can still compare against them), ``time_limit_s``
        (per plugin) and ``done`` (results of plugins replayed before a crash).
    result_path : str
        Rewritten after every plugin with ``{"plugins": ..., "in_progress": name}``.
    """
    import casadi
    import numpy as np

    from lqrl.learning.basis import RBFGrid

    with np.load(spec["recording"]) as f:
        rec = {k: f[k] for k in f.files}
    grid = RBFGrid(rec["low"], rec["high"], [int(s) for s in rec["sizes"]], rec["widths"])
    reference = None
    ref_path = spec["reference"]
    if Path(ref_path).exists():
        with np.load(ref_path) as f:
            reference = {"objective": f["objective"], "params": list(f["params"]),
                         "ok": list(f["ok"])}
    out: dict[str, Any] = {"plugins": dict(spec.get("done", {})), "in_progress": None}
    for label in spec["plugins"]:
        out["in_progress"] = label
        write_json(result_path, out)
        plugin, options, reuse = resolve(label)
        if not casadi.has_conic(plugin):
            out["plugins"][label] = {"error": "plugin not available in this CasADi build"}
            continue
        try:
            report, sol = _replay_one(plugin, rec, grid, reference, spec["time_limit_s"],
                                      options, reuse)
        except Exception as exc:  # a plugin that cannot build or solve is a result too
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
            out["plugins"][label] = {"error": f"{type(exc).__name__}: " + " | ".join(lines)}
            continue
        report["plugin"] = plugin
        report["options"] = options if options is not None else "lqrl defaults"
        out["plugins"][label] = report
        if label == "qpoases" and reference is None:
            reference = sol
            np.savez(ref_path, objective=np.asarray(sol["objective"]),
                     params=np.stack(sol["params"]), ok=np.asarray(sol["ok"]))
    out["in_progress"] = None
    write_json(result_path, out)
    return out


def calibrate(spec: dict[str, Any]) -> dict[str, Any]:
    """How fast this core is right now, on two fixed pieces of work.

    ``dgetrf_243_ms``: one LU of a fixed 243 × 243 matrix (LAPACK through
    scipy, one thread; the size of the LSTD-Q solve), the minimum over 5 × 300
    calls. ``python_loop_ms``: a fixed pure-Python loop of 10^6 additions,
    the minimum over 5 runs. A shared or throttled host shows up as larger
    values, even when the load average inside the machine is low.
    """
    import timeit

    import numpy as np
    from scipy.linalg import lapack

    rng = np.random.default_rng(0)
    gamma = rng.standard_normal((243, 243)) + 243 * np.eye(243)
    lu = min(timeit.repeat(lambda: lapack.dgetrf(gamma.T), number=300, repeat=5)) / 300

    def loop() -> int:
        total = 0
        for i in range(1_000_000):
            total += i
        return total

    py = min(timeit.repeat(loop, number=1, repeat=5))
    return {"dgetrf_243_ms": lu * 1e3, "python_loop_ms": py * 1e3}


def main(argv: list[str]) -> int:
    """Entry point: ``measure.py {learn,replay,calibrate} SPEC_JSON RESULT_JSON``."""
    clean = pin_threads()
    kind, spec_json, result_path = argv
    spec = json.loads(spec_json)
    if kind == "learn":
        out = learn(spec)
    elif kind == "replay":
        out = replay(spec, result_path)
    elif kind == "calibrate":
        out = calibrate(spec)
    else:
        raise SystemExit(f"unknown measurement {kind!r}")
    out["threads_pinned_before_numpy"] = clean
    write_json(result_path, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
