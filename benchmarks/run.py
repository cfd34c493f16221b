"""Benchmark lqrl against its speed targets for the paper's experiment.

Usage::

    python benchmarks/run.py [--quick] [--out FILE.json] [--repeats N]
                             [--reproduce-repeats N] [--rows ROWS] [--plugins NAMES]

Rows (one JSON key each):

``monotone_600s``
    One 600-s run of online LSPI with monotone policies (Algorithm 2), the
    learner's own ``LearningResult.wall_time_s``; repeated with seeds 0, 1, ...
``online_600s``
    The same for the original online LSPI (Algorithm 1).
``qp_in_run``
    The constrained policy improvements inside the monotone runs above
    (``LearningResult.qp_solve_ms``): per-run median, p99 and max.
``reproduce``
    The wall time of ``lqrl reproduce --runs 20 --duration 600 --workers 2``
    in a subprocess, if the command exists.
``qp_plugins``
    The QPs of the first monotone run, recorded and solved again with each
    CasADi conic plugin: time per call, failures, deviation from qpOASES.

Every learning measurement runs in a fresh child process
(``benchmarks/measure.py``) whose environment pins OpenMP/OpenBLAS/MKL/BLIS
threads to 1 before numpy is imported, so a run uses one core. ``--quick``
shrinks durations and repeats so that the script ends in about a minute; its
600-s figures are then scaled estimates and are labelled so.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from measure import SINGLE_THREAD_ENV, VARIANTS

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
MEASURE = HERE / "measure.py"

#: Rows that can be selected with ``--rows``.
ROWS = ("monotone", "online", "plugins", "reproduce")
#: CasADi conic plugins tried by the replay, the reference (qpOASES) first.
PLUGINS = ("qpoases", "osqp", "proxqp", "qrqp", "hpipm", "highs", "daqp", *VARIANTS)

#: Paper figure, target and description of every row.
FIGURES: dict[str, dict[str, Any]] = {
    "monotone_600s": {
        "figure": "one 600-s monotone run (120,000 steps, 1,200 improvements, one core)",
        "label": "600-s monotone run, 1 core", "paper": 1046.5, "paper_text": "1046.5 s",
        "baseline_text": "≈ 12.7 s", "target": 2.0, "unit": "s"},
    "online_600s": {
        "figure": "one 600-s original online LSPI run (one core)",
        "label": "600-s online run, 1 core", "paper": 87.7, "paper_text": "87.7 s",
        "baseline_text": "≈ 8.3 s", "target": 1.0, "unit": "s"},
    "qp_in_run": {
        "figure": "constrained policy improvement (CasADi + qpOASES) inside a run",
        "label": "QP inside a run", "paper": 750.0, "paper_text": "≈ 750 ms",
        "baseline_text": "median ≈ 1.5 ms, max ≈ 27 ms",
        "target": {"median": 0.5, "p99": 5.0}, "unit": "ms"},
    "reproduce": {
        "figure": "full `lqrl reproduce` (20 runs × 2 algorithms × 600 s, with evaluation) "
                  "on 2 cores",
        "label": "lqrl reproduce 20×2×600 s, 2 workers", "paper": 6.3 * 3600,
        "paper_text": "≈ 6.3 h", "baseline_text": "≈ 3.5 min", "target": 60.0, "unit": "s"},
}


@dataclass(frozen=True)
class Plan:
    """What one invocation measures."""

    quick: bool
    duration: float          # simulated seconds of each learning run
    repeats: int             # learning runs per algorithm
    reproduce_runs: int
    reproduce_duration: float
    reproduce_repeats: int
    plugin_time_limit_s: float
    child_timeout_s: float
    rows: tuple[str, ...]
    plugins: tuple[str, ...]

    @property
    def scale(self) -> float:
        """Factor from a measured run to the 600-s figure."""
        return 600.0 / self.duration


def make_plan(args: argparse.Namespace) -> Plan:
    """The :class:`Plan` for the command-line arguments."""
    rows = tuple(r.strip() for r in args.rows.split(",") if r.strip())
    bad = [r for r in rows if r not in ROWS]
    if bad:
        raise SystemExit(f"run.py: error: unknown row(s) {bad}; choose from {list(ROWS)}")
    plugins = tuple(p.strip() for p in args.plugins.split(",") if p.strip())
    if "qpoases" in plugins:          # the reference goes first
        plugins = ("qpoases", *[p for p in plugins if p != "qpoases"])
    if args.quick:
        return Plan(True, 30.0, args.repeats or 1, 1, 10.0, args.reproduce_repeats or 1,
                    3.0, 300.0, rows, plugins)
    return Plan(False, 600.0, args.repeats or 5, 20, 600.0, args.reproduce_repeats or 3,
                60.0, 3600.0, rows, plugins)


# -- helpers ----------------------------------------------------------------------------


def log(message: str) -> None:
    """Progress on stderr (the table goes to stdout)."""
    print(message, file=sys.stderr, flush=True)


def spread(values: list[float]) -> dict[str, float]:
    """``median``, ``min`` and ``max`` of ``values`` (NaN if empty)."""
    if not values:
        nan = float("nan")
        return {"median": nan, "min": nan, "max": nan}
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def percentile(values: list[float], q: float) -> float:
    """Linear-interpolation percentile (numpy's default method)."""
    if not values:
        return float("nan")
    s = sorted(values)
    pos = (len(s) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def child_env() -> dict[str, str]:
    """The environment of a one-core child: ours with every thread count set to 1."""
    env = dict(os.environ)
    env.update(SINGLE_THREAD_ENV)
    return env


def run_child(kind: str, spec: dict[str, Any], timeout: float,
              workdir: Path) -> tuple[dict[str, Any], str]:
    """Run ``measure.py kind`` in a one-core child; returns (result, error message)."""
    result = workdir / f"{kind}-{time.monotonic_ns()}.json"
    cmd = [sys.executable, str(MEASURE), kind, json.dumps(spec), str(result)]
    try:
        proc = subprocess.run(cmd, env=child_env(), cwd=REPO, capture_output=True, text=True,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        data = json.loads(result.read_text()) if result.exists() else {}
        return data, f"timed out after {timeout:.0f} s"
    data = json.loads(result.read_text()) if result.exists() else {}
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return data, f"exit status {proc.returncode}: {tail}"
    return data, ""


def machine() -> dict[str, Any]:
    """CPU model, core counts, memory and OS of this machine."""
    cpu = platform.processor() or "unknown"
    mem = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 2**20, 1)
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {"cpu_model": cpu, "logical_cores": os.cpu_count(), "usable_cores": usable,
            "memory_gib": mem, "platform": platform.platform(),
            "python": platform.python_version(), "machine": platform.machine()}


def host_speed(workdir: Path) -> dict[str, Any]:
    """:func:`measure.calibrate` in a one-core child: how fast the host is right now."""
    data, err = run_child("calibrate", {}, 120.0, workdir)
    return {"error": err} if err else {k: data[k] for k in ("dgetrf_243_ms", "python_loop_ms")}


def loadavg() -> list[float] | None:
    """1-, 5- and 15-minute load averages (None where unsupported)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def git_state() -> dict[str, Any]:
    """The commit measured and whether ``lqrl/`` differs from it."""
    def git(*a: str) -> str:
        try:
            return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True,
                                  check=False, timeout=30).stdout.rstrip()
        except (OSError, subprocess.TimeoutExpired):
            return ""
    changed = [ln[3:] for ln in git("status", "--porcelain", "--", "lqrl").splitlines()]
    return {"commit": git("rev-parse", "--short", "HEAD").strip() or "unknown",
            "lqrl_uncommitted_changes": changed, "lqrl_source_hash": source_hash()}


def source_hash() -> str:
    """SHA-256 (first 12 hex digits) of every ``lqrl/**/*.py`` file, to detect edits
    made while the benchmark runs (each child imports the code afresh)."""
    digest = hashlib.sha256()
    for path in sorted((REPO / "lqrl").rglob("*.py")):
        digest.update(str(path.relative_to(REPO)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def versions() -> dict[str, str]:
    """:func:`lqrl.training.package_versions`, or the core packages' versions if it moved."""
    try:
        from lqrl.training import package_versions

        return dict(package_versions())
    except ImportError:
        from importlib.metadata import PackageNotFoundError, version

        out = {"python": platform.python_version()}
        for name in ("lqrl", "numpy", "scipy", "control", "casadi"):
            try:
                out[name] = version(name)
            except PackageNotFoundError:
                out[name] = "not installed"
        return out


def verdict(value: float, target: float, unit: str, estimate: bool,
            label: str = "est.") -> tuple[bool, str]:
    """Whether ``value <= target`` and a short text saying by how much.

    ``label`` marks a quick-mode figure (``estimate`` true) in the text.
    """
    if not math.isfinite(value):
        return False, "not measured"
    est = f" ({label})" if estimate else ""
    if value <= target:
        return True, f"yes{est}"
    return False, f"no{est}: {value / target:.1f}× target (+{value - target:.3g} {unit})"


# -- rows -------------------------------------------------------------------------------


def learning_row(key: str, algorithm: str, plan: Plan, workdir: Path,
                 record: Path | None) -> dict[str, Any]:
    """Repeated one-core learning runs of ``algorithm``; the first may record its QPs."""
    fig = FIGURES[key]
    runs, errors = [], []
    for i in range(plan.repeats):
        spec = {"algorithm": algorithm, "duration": plan.duration, "seed": i,
                "record": str(record) if (record is not None and i == 0) else None}
        data, err = run_child("learn", spec, plan.child_timeout_s, workdir)
        if err:
            errors.append(f"seed {i}: {err}")
            log(f"[{algorithm} {i + 1}/{plan.repeats}] failed: {err}")
            continue
        runs.append(data)
        log(f"[{algorithm} {i + 1}/{plan.repeats}] {data['wall_time_s']:.2f} s wall for "
            f"{plan.duration:g} s simulated (cpu/wall {data['cpu_s'] / data['outer_wall_s']:.2f})")
    measured = [r["wall_time_s"] * plan.scale for r in runs]
    row: dict[str, Any] = {
        **{k: fig[k] for k in ("figure", "paper", "target", "unit")},
        "how": (f"LearningResult.wall_time_s of {algorithm} learn({plan.duration:g} s), seeds "
                f"0..{plan.repeats - 1}, each in a fresh child process with "
                "OMP/OPENBLAS/MKL/BLIS threads = 1, after a 1.5-s warm-up run in that "
                "process (its wall time, mostly loading the compiled loop, is cold_start_s)"
                + (f"; scaled ×{plan.scale:g} to 600 s" if plan.quick else "")),
        "estimate": plan.quick, "duration_s": plan.duration, "scale": plan.scale,
        "repeats": plan.repeats, "samples": measured, "measured": spread(measured),
        "cold_start_s": spread([r["warmup_wall_s"] for r in runs
                                if r.get("warmup_wall_s") is not None]),
        "cpu_over_wall": spread([r["cpu_s"] / r["outer_wall_s"] for r in runs]),
        "cpu_time_s": spread([r["cpu_s"] * plan.scale for r in runs]),
        "eval_time_s": spread([r["eval_time_s"] * plan.scale for r in runs
                               if "eval_time_s" in r]),
        "runs": [{k: v for k, v in r.items() if k != "qp_solve_ms"} for r in runs],
        "errors": errors,
    }
    row["met"], row["verdict"] = verdict(row["measured"]["median"], fig["target"], "s",
                                         plan.quick)
    row["_qp_solve_ms"] = [r.get("qp_solve_ms", []) for r in runs]
    row["_runs_wall"] = [r["wall_time_s"] for r in runs]
    return row


def qp_row(mono: dict[str, Any], plan: Plan) -> dict[str, Any]:
    """The QP figures of the monotone runs."""
    fig = FIGURES["qp_in_run"]
    per_run = [t for t in mono.pop("_qp_solve_ms") if t]
    walls = mono.pop("_runs_wall")
    med = [statistics.median(t) for t in per_run]
    p99 = [percentile(t, 99) for t in per_run]
    mx = [max(t) for t in per_run]
    pooled = [v for t in per_run for v in t]
    share = [sum(t) / 1e3 / w for t, w in zip(per_run, walls)]
    failures = [r["qp"].get("failures", 0) for r in mono["runs"]]
    row: dict[str, Any] = {
        **{k: fig[k] for k in ("figure", "paper", "target", "unit")},
        "how": (f"LearningResult.qp_solve_ms of the {len(per_run)} monotone run(s) of "
                f"{plan.duration:g} s above: median, p99 and max per run; spread over runs; "
                "every fit() call counts, whether it was solved on the previous active set "
                "(share: reused_active_set) or by the solver"
                + ("; not scaled (early QPs of short runs)" if plan.quick else "")),
        "estimate": plan.quick, "solver": (mono["runs"][0].get("qp_solver")
                                           if mono["runs"] else None),
        "median": spread(med), "p99": spread(p99), "max": spread(mx),
        "pooled": {"median": statistics.median(pooled) if pooled else float("nan"),
                   "p99": percentile(pooled, 99), "max": max(pooled, default=float("nan")),
                   "count": len(pooled)},
        "failures": sum(failures), "qp_share_of_run_time": spread(share),
        "reused_active_set": spread([r["qp"].get("reused", 0) / max(r["qp"].get("count", 1), 1)
                                     for r in mono["runs"]]),
    }
    ok_m, txt_m = verdict(row["median"]["median"], fig["target"]["median"], "ms", plan.quick,
                          "short runs")
    ok_p, txt_p = verdict(row["p99"]["median"], fig["target"]["p99"], "ms", plan.quick,
                          "short runs")
    row["met"] = ok_m and ok_p
    row["verdict"] = {"median": txt_m, "p99": txt_p}
    return row


def record_only(plan: Plan, workdir: Path, record: Path) -> str:
    """Record a QP sequence without timing a row (when ``monotone`` is not selected)."""
    spec = {"algorithm": "monotone", "duration": plan.duration, "seed": 0,
            "record": str(record), "evaluate": False}
    _, err = run_child("learn", spec, plan.child_timeout_s, workdir)
    return err


def plugins_row(plan: Plan, workdir: Path, record: Path) -> dict[str, Any]:
    """Replay the recorded QPs with every plugin, restarting after a crash."""
    import numpy as np

    with np.load(record) as f:
        info = {"n_qps": int(f["targets"].shape[0]), "n_samples": int(f["samples"].shape[0]),
                "n_vars": int(np.prod(f["previous"].shape[1:])),
                "recorded_with": str(f["solver"]), "failures_in_run": int((~f["ok"]).sum())}
    info.update({"duration_s": plan.duration, "seed": 0})
    remaining = list(plan.plugins)
    done: dict[str, Any] = {}
    reference = workdir / "qpoases-reference.npz"
    while remaining:
        spec = {"recording": str(record), "plugins": remaining, "reference": str(reference),
                "time_limit_s": plan.plugin_time_limit_s, "done": done}
        timeout = plan.plugin_time_limit_s * len(remaining) + 120.0
        data, err = run_child("replay", spec, timeout, workdir)
        done = dict(data.get("plugins", done))
        if not err:
            break
        culprit = data.get("in_progress") or remaining[0]
        done[culprit] = {"error": f"the replay process died on this plugin ({err})"}
        log(f"[plugins] {culprit}: {err}")
        remaining = [p for p in remaining if p not in done]
    for name, rep in done.items():
        if "call_ms" in rep:
            log(f"[plugins] {name}: median {rep['call_ms']['median']:.3f} ms, "
                f"max {rep['call_ms']['max']:.2f} ms, {rep['failures']} failures")
        else:
            log(f"[plugins] {name}: {rep.get('error')}")
    timed = {n: r for n, r in done.items() if "call_ms" in r and r["complete"]
             and r["failures"] == 0}
    ranking = sorted(timed, key=lambda n: timed[n]["call_ms"]["median"])
    row: dict[str, Any] = {
        "figure": "the same sequence of policy-improvement QPs solved by each CasADi plugin",
        "how": ("every MonotonePolicyFit.fit call of the first monotone run (seed 0) recorded "
                "by wrapping the method in the child process, then replayed in order through a "
                "fresh MonotonePolicyFit per plugin (same samples, lqrl's default options per "
                "plugin, the recorded warm start); call time = wall time of fit(); solver time "
                "= conic.stats()['t_wall_solver']; deviations over QPs both solved"),
        "estimate": plan.quick, "sequence": info, "plugins": done,
        "ranking_by_median": ranking,
    }
    q = done.get("qpoases", {})
    if "solver_wall_ms" in q:
        row["qpoases_breakdown_ms"] = {
            "fit_call_median": q["call_ms"]["median"],
            "conic_call_median": q.get("lib_solve_ms", q["call_ms"])["median"],
            "solver_median": q["solver_wall_ms"]["median"],
            "casadi_overhead_median": q["casadi_overhead_ms"]["median"],
            "casadi_prepost_median": q["casadi_prepost_ms"]["median"],
            "fit_overhead_median": q.get("fit_overhead_ms", {}).get("median", float("nan")),
            "zero_iteration_calls": q.get("zero_iteration_calls", {}).get("count", 0),
            "zero_iteration_call_median": q.get("zero_iteration_calls", {}).get(
                "call_ms", {}).get("median", float("nan")),
            "calls": q["n_qps"],
        }
    return row


def reproduce_available() -> tuple[bool, str, list[str]]:
    """Whether ``lqrl reproduce`` exists and takes the flags this benchmark passes.

    Returns
    -------
    ok, reason, extra : bool, str, list of str
        ``extra`` pins the two algorithms of the paper (``--variants
        monotone,online``) where the command offers other variants.
    """
    try:
        proc = subprocess.run([sys.executable, "-m", "lqrl", "reproduce", "--help"],
                              capture_output=True, text=True, timeout=120, check=False, cwd=REPO)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"could not run `lqrl reproduce --help`: {exc}", []
    if proc.returncode != 0:
        return False, "`lqrl reproduce` is not available", []
    missing = [f for f in ("--runs", "--duration", "--workers", "--out") if f not in proc.stdout]
    if missing:
        return False, f"`lqrl reproduce` lacks the option(s) {missing}", []
    extra = ["--variants", "monotone,online"] if "--variants" in proc.stdout else []
    return True, "", extra


def reproduce_row(plan: Plan, workdir: Path, per_sim_s: float | None) -> dict[str, Any]:
    """Wall time of the full reproduction in a subprocess (or why it was not measured)."""
    fig = FIGURES["reproduce"]
    row: dict[str, Any] = {**{k: fig[k] for k in ("figure", "paper", "target", "unit")},
                           "estimate": plan.quick}
    ok, reason, extra = reproduce_available()
    if not ok:
        log(f"[reproduce] not measured: {reason}")
        row.update({"available": False, "reason": reason, "met": False,
                    "verdict": "not measured", "measured": spread([])})
        return row
    times, cpu, errors = [], [], []
    cmd_shown = ""
    for i in range(plan.reproduce_repeats):
        out = Path(tempfile.mkdtemp(prefix="reproduce-", dir=workdir))
        cmd = [sys.executable, "-m", "lqrl", "reproduce", "--runs", str(plan.reproduce_runs),
               "--duration", f"{plan.reproduce_duration:g}", "--workers", "2", *extra,
               "--out", str(out)]
        cmd_shown = " ".join(["lqrl", *cmd[3:-1], "DIR"])
        before = os.times()
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False,
                                  timeout=max(plan.child_timeout_s * 4, 600.0))
            wall = time.perf_counter() - t0
            rc, tail = proc.returncode, (proc.stderr.strip().splitlines() or [""])[-1]
        except subprocess.TimeoutExpired:
            wall, rc, tail = time.perf_counter() - t0, -1, "timed out"
        after = os.times()
        shutil.rmtree(out, ignore_errors=True)
        if rc != 0:
            errors.append(f"repeat {i}: exit status {rc}: {tail}")
            log(f"[reproduce {i + 1}/{plan.reproduce_repeats}] failed: {tail}")
            continue
        times.append(wall)
        cpu.append((after.children_user - before.children_user)
                   + (after.children_system - before.children_system))
        log(f"[reproduce {i + 1}/{plan.reproduce_repeats}] {wall:.1f} s")
    row.update({"available": True, "command": cmd_shown, "raw_wall_s": times,
                "cpu_s": cpu, "errors": errors,
                "environment": "inherited, as a user runs it (threads not pinned)"})
    if plan.quick and per_sim_s is not None and times:
        # the measured command plus the work it did not do, at the one-core cost per
        # simulated second of the learning rows, shared by 2 workers
        missing = (20 * 600.0 - plan.reproduce_runs * plan.reproduce_duration) * per_sim_s / 2
        measured = [t + missing for t in times]
        row["how"] = (f"wall time of `{cmd_shown}`, plus the work left out (runs × duration up "
                      f"to 20 × 600 s, at {per_sim_s * 1e3:.2f} ms of one core per simulated "
                      "second of both algorithms with evaluation, from the learning rows) / 2 "
                      "workers")
    elif plan.quick:
        measured = []
        row["how"] = (f"wall time of `{cmd_shown}` (raw_wall_s); no 600-s estimate without "
                      "the learning rows' cost per simulated second")
    else:
        measured = list(times)
        row["how"] = (f"wall time of `{cmd_shown}` in a subprocess, "
                      f"{plan.reproduce_repeats} repeat(s)")
    row["measured"] = spread(measured)
    row["samples"] = measured
    row["met"], row["verdict"] = verdict(row["measured"]["median"], fig["target"], "s",
                                         plan.quick)
    return row


# -- report -----------------------------------------------------------------------------


def fmt(s: dict[str, float], unit: str, digits: int = 3) -> str:
    """``median [min, max] unit``."""
    if not math.isfinite(s.get("median", float("nan"))):
        return "—"
    def f(v: float) -> str:
        return f"{v:.{digits}g}"

    return f"{f(s['median'])} {unit} [{f(s['min'])}, {f(s['max'])}]"


def table(results: dict[str, Any]) -> str:
    """The figure table as GitHub markdown."""
    rows = [("paper figure", "paper (MATLAB)", "numpy loop", "target",
             "measured median [min, max]", "met?")]
    for key in ("monotone_600s", "online_600s"):
        if key in results:
            r, fig = results[key], FIGURES[key]
            rows.append((fig["label"], fig["paper_text"], fig["baseline_text"],
                         f"≤ {fig['target']:g} s", fmt(r["measured"], "s"), r["verdict"]))
    if "qp_in_run" in results:
        r, fig = results["qp_in_run"], FIGURES["qp_in_run"]
        rows.append((f"{fig['label']}, median", fig["paper_text"], "≈ 1.5 ms", "≤ 0.5 ms",
                     fmt(r["median"], "ms"), r["verdict"]["median"]))
        rows.append((f"{fig['label']}, p99", "—", "—", "≤ 5 ms", fmt(r["p99"], "ms"),
                     r["verdict"]["p99"]))
        rows.append((f"{fig['label']}, max", "—", "≈ 27 ms", "—", fmt(r["max"], "ms"), "—"))
    if "reproduce" in results:
        r, fig = results["reproduce"], FIGURES["reproduce"]
        got = fmt(r["measured"], "s") if r.get("available") else r["reason"]
        rows.append((fig["label"], fig["paper_text"], fig["baseline_text"], "≤ 60 s", got,
                     r["verdict"]))
    return _markdown(rows)


def plugin_table(row: dict[str, Any]) -> str:
    """Per-plugin replay figures as GitHub markdown."""
    head = ("plugin", "median ms", "p99 ms", "max ms", "solver median ms", "QPs to solver",
            "failures", "max |Δobj| rel.", "max |Δϑ|", "max violation")
    rows = [head]
    for name, r in row["plugins"].items():
        if "call_ms" not in r:
            rows.append((name, _short(r.get("error", "?")), *[""] * (len(head) - 2)))
            continue
        c, v = r["call_ms"], r.get("vs_qpoases", {})
        ref = "(ref.)" if name == "qpoases" else "—"
        partial = "" if r["complete"] else f" ({r['n_qps']} QPs)"
        rows.append((f"{name}{partial}", f"{c['median']:.3f}", f"{c['p99']:.3f}",
                     f"{c['max']:.2f}",
                     f"{r['solver_wall_ms']['median']:.3f}" if "solver_wall_ms" in r else "—",
                     f"{r['n_qps'] - r.get('reused', 0)} of {r['n_qps']}",
                     str(r["failures"]),
                     f"{v['max_rel_objective_diff']:.1e}" if v else ref,
                     f"{v['max_abs_param_diff']:.1e}" if v else ref,
                     f"{r['max_constraint_violation']:.1e}"))
    return _markdown(rows)


def _short(message: str, width: int = 60) -> str:
    """The most informative part of an error message (its last segment), shortened."""
    text = message.split(" | ")[-1]
    return text if len(text) <= width else text[: width - 1] + "…"


def _markdown(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |" for r in rows]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)


def _clean(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf become None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


# -- main -------------------------------------------------------------------------------


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description="Measure lqrl against its speed targets "
                                "and print a table (details on stderr).")
    p.add_argument("--quick", action="store_true",
                   help="30-s runs, one repeat, a 1×2×10-s reproduction: about a minute; 600-s "
                        "figures are scaled estimates")
    p.add_argument("--out", default=None,
                   help="JSON file (default benchmarks/results.json, or "
                        "results/benchmark-quick.json with --quick)")
    p.add_argument("--repeats", type=int, default=None,
                   help="learning runs per algorithm (default 5, quick 1)")
    p.add_argument("--reproduce-repeats", type=int, default=None,
                   help="timed `lqrl reproduce` runs (default 3, quick 1)")
    p.add_argument("--rows", default=",".join(ROWS),
                   help=f"comma-separated subset of {','.join(ROWS)} (default all)")
    p.add_argument("--plugins", default=",".join(PLUGINS),
                   help="CasADi conic plugins of the QP replay, with lqrl's default options, "
                        "or variants defined in measure.VARIANTS (default %(default)s)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns the exit status (1 if a measurement failed, else 0:
    a target that is not met is a result, not a failure)."""
    args = parse_args(argv)
    plan = make_plan(args)
    out = Path(args.out) if args.out else (
        REPO / "results" / "benchmark-quick.json" if plan.quick else HERE / "results.json")
    t_start = time.perf_counter()
    mode = ("QUICK: 30-s runs, 1 repeat; the 600-s figures are scaled ESTIMATES, not "
            "measurements" if plan.quick else "full: 600-s runs")
    log(f"lqrl benchmark ({mode}); one core per learning run (threads pinned to 1)")
    results: dict[str, Any] = {
        "quick": plan.quick,
        "note": ("quick mode: figures are scaled estimates from short runs, labelled "
                 "'estimate': true" if plan.quick else "full run: every figure measured"),
        "started_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "git": git_state(), "machine": machine(), "loadavg_start": loadavg(),
        "one_core_env": SINGLE_THREAD_ENV,
        "command": " ".join(["benchmarks/run.py", *(sys.argv[1:] if argv is None else argv)]),
    }
    with tempfile.TemporaryDirectory(prefix="lqrl-bench-") as tmp:
        workdir = Path(tmp)
        results["host_speed_start"] = host_speed(workdir)
        record = workdir / "qps.npz" if "plugins" in plan.rows else None
        per_sim = []
        if "monotone" in plan.rows:
            mono = learning_row("monotone_600s", "monotone", plan, workdir, record)
            results["qp_in_run"] = qp_row(mono, plan)
            results["monotone_600s"] = mono
            per_sim.append(mono)
        if "online" in plan.rows:
            onl = learning_row("online_600s", "online", plan, workdir, None)
            onl.pop("_qp_solve_ms")
            onl.pop("_runs_wall")
            results["online_600s"] = onl
            per_sim.append(onl)
        if record is not None:
            err = "" if record.exists() else record_only(plan, workdir, record)
            if record.exists():
                results["qp_plugins"] = plugins_row(plan, workdir, record)
            else:
                results["qp_plugins"] = {"error": f"no QP recording: {err}"}
        if "reproduce" in plan.rows:
            cost = None
            if len(per_sim) == 2 and all(r["runs"] for r in per_sim):
                # one-core seconds per simulated second, learning + evaluation, both algorithms
                cost = sum(statistics.median((r["wall_time_s"] + r.get("eval_time_s", 0.0))
                                             / r["duration_s"] for r in row["runs"])
                           for row in per_sim)
            results["reproduce"] = reproduce_row(plan, workdir, cost)
        results["host_speed_end"] = host_speed(workdir)
    results["versions"] = versions()
    results["loadavg_end"] = loadavg()
    results["lqrl_changed_during_run"] = source_hash() != results["git"]["lqrl_source_hash"]
    results["total_time_s"] = time.perf_counter() - t_start
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_clean(results), indent=1, ensure_ascii=False) + "\n",
                   encoding="utf-8")

    m = results["machine"]
    print(f"\nlqrl {results['versions'].get('lqrl')} at commit {results['git']['commit']}"
          + (" + uncommitted changes in " + ", ".join(results["git"]["lqrl_uncommitted_changes"])
             if results["git"]["lqrl_uncommitted_changes"] else "")
          + f"; {m['cpu_model']}, {m['logical_cores']} cores; load {results['loadavg_start']}"
          f" -> {results['loadavg_end']}")
    speeds = [results.get("host_speed_start") or {}, results.get("host_speed_end") or {}]
    if all("dgetrf_243_ms" in s for s in speeds):
        print("host speed (start -> end): LU 243 "
              + " -> ".join(f"{s['dgetrf_243_ms']:.3f}" for s in speeds) + " ms, Python loop "
              + " -> ".join(f"{s['python_loop_ms']:.1f}" for s in speeds) + " ms")
    if results["lqrl_changed_during_run"]:
        print("WARNING: lqrl/ was edited while the benchmark ran; the runs may have measured "
              "different code")
    if plan.quick:
        print("QUICK MODE: 600-s figures are ESTIMATES scaled from 30-s runs "
              "(×20), the reproduction from a 1×2×10-s one; QP figures are from 30-s runs.")
    print()
    print(table(results))
    failed = False
    for key in ("monotone_600s", "online_600s", "reproduce"):
        for err in results.get(key, {}).get("errors", []):
            print(f"ERROR in {key}: {err}")
            failed = True
    if "error" in results.get("qp_plugins", {}):
        print(f"ERROR in qp_plugins: {results['qp_plugins']['error']}")
        failed = True
    busy = [k for k in ("monotone_600s", "online_600s") if k in results
            and results[k]["cpu_over_wall"]["median"] < 0.9]
    if busy:
        print("\nWARNING: the machine was busy, so wall times are inflated. CPU time of the "
              "same runs (what an idle core would take):")
        for k in busy:
            r = results[k]
            print(f"  {FIGURES[k]['label']}: {fmt(r['cpu_time_s'], 's')} "
                  f"(the run got {r['cpu_over_wall']['median']:.0%} of a core)")
    rep = results.get("reproduce", {})
    if rep.get("cpu_s") and not plan.quick:
        cpu = statistics.median(rep["cpu_s"])
        print(f"lqrl reproduce used {cpu:.0f} s of CPU time in all; ÷ 2 cores = {cpu / 2:.0f} s "
              "is its floor on an idle 2-core machine")
    if "qp_plugins" in results and "plugins" in results["qp_plugins"]:
        row = results["qp_plugins"]
        s = row["sequence"]
        print(f"\nThe {s['n_qps']} QPs of a {s['duration_s']:g}-s monotone run (seed 0, "
              f"{s['n_vars']} variables), replayed per plugin (times per fit() call):\n")
        print(plugin_table(row))
        b = row.get("qpoases_breakdown_ms")
        if b:
            print(f"\nqpOASES median: fit() {b['fit_call_median']:.3f} ms = conic call "
                  f"{b['conic_call_median']:.3f} ms (solver {b['solver_median']:.3f} ms + "
                  f"CasADi {b['casadi_overhead_median']:.3f} ms) + numpy "
                  f"{b['fit_overhead_median']:.3f} ms; {b['zero_iteration_calls']} of "
                  f"{b['calls']} calls changed no working set (iter_count 0) and still took "
                  f"{b['zero_iteration_call_median']:.3f} ms (median)")
    print(f"\nJSON written to {out} ({results['total_time_s']:.0f} s in all)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
