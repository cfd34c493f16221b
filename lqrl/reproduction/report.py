"""``report.md``: this reproduction set beside the paper's Section IV, point by point.

The paper's figures are quoted from Busoniu et al. (AQTR 2010), Sec. IV-C; the
rest comes from ``summary.json`` (see :mod:`lqrl.reproduction.stats`).
"""

from __future__ import annotations

from typing import Any

__all__ = ["PAPER", "claims", "render_report"]

#: The paper's numbers (Sec. IV-C), as quoted in the report.
PAPER: dict[str, str] = {
    "convergence_monotone": "≈ 50 s (10 000 samples)",
    "convergence_online": "> 300 s (60 000 samples) to near-optimal",
    "final_score": "not given numerically (Fig. 1)",
    "ci_width": "monotone narrower than original (Fig. 1)",
    "exec_monotone": "1046.5 s [1024.2, 1068.9]",
    "exec_online": "87.7 s [81.8, 93.6]",
    "improvement": "≈ 0.75 s per constrained improvement (T_s = 0.005 s)",
    "machine": "Intel Core 2 Duo E6550 2.33 GHz, 3 GB RAM, MATLAB 7",
    "runs": "20 runs × 600 s per algorithm",
}

_NAMES = {"monotone": "monotone", "online": "original"}


def _num(v: float | None, digits: int = 1) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def _ci(d: dict[str, Any] | None, digits: int = 1, unit: str = "") -> str:
    if not d or d.get("mean") is None:
        return "n/a"
    text = f"{_num(d['mean'], digits)}{unit}"
    if d.get("ci95_low") is not None:
        text += f" [{_num(d['ci95_low'], digits)}, {_num(d['ci95_high'], digits)}]"
    return text


def _width(d: dict[str, Any] | None) -> float | None:
    if not d or d.get("ci95_low") is None:
        return None
    return float(d["ci95_high"] - d["ci95_low"])


def claims(summary: dict[str, Any]) -> list[tuple[str, bool | None]]:
    """The paper's qualitative claims, checked on this run (``None``: not decidable)."""
    m, o = summary["algorithms"]["monotone"], summary["algorithms"]["online"]
    tm = m["time_to_within_1pct_s"]["mean_curve"]
    to = o["time_to_within_1pct_s"]["mean_curve"]
    wm, wo = _width(m.get("score_at_100s")), _width(o.get("score_at_100s"))
    return [
        ("monotone mean curve within 1 % of its final value by about 50 s (≤ 60 s)", tm <= 60.0),
        ("original mean curve needs 150 s or more to stay within 1 %", to >= 150.0),
        ("monotone 95 % CI at 100 s narrower than the original's",
         None if wm is None or wo is None else wm < wo),
        ("monotone slower per run in execution time than the original",
         m["wall_time_s"]["mean"] > o["wall_time_s"]["mean"]),
    ]


def render_report(summary: dict[str, Any]) -> str:
    """The Markdown report of a ``summary.json`` dictionary."""
    cfg = summary["config"]
    m, o = summary["algorithms"]["monotone"], summary["algorithms"]["online"]
    mach, ex = summary["machine"], summary["execution"]
    ref = summary["reference"]["saturated_lqr_score"]
    rows: list[tuple[str, str, str]] = []
    for name, entry, paper in (("monotone", m, PAPER["convergence_monotone"]),
                               ("online", o, PAPER["convergence_online"])):
        t1, t5 = entry["time_to_within_1pct_s"], entry["time_to_within_5pct_s"]
        rows.append((f"Convergence, {_NAMES[name]}: time after which the mean score stays "
                     "within 1 % (5 %) of its final value", paper,
                     f"{_num(t1['mean_curve'], 0)} s ({_num(t5['mean_curve'], 0)} s); per run "
                     f"{_ci(t1['per_run'], 0, ' s')}"))
    for name, entry in (("monotone", m), ("online", o)):
        rows.append((f"Final score at {cfg['duration']:g} s, {_NAMES[name]}, mean [95 % CI]",
                     PAPER["final_score"], _ci(entry["final_score"], 2)))
    rows.append(("Score of the saturated LQR policy (reference line of Fig. 1)", "not given",
                 f"{ref:.2f}"))
    for name, entry in (("monotone", m), ("online", o)):
        at = entry.get("score_at_100s")
        text = "n/a (run shorter than 100 s)" if at is None else (
            f"{_num(_width(at), 2)} (mean {_ci(at, 2)})")
        rows.append((f"95 % CI width of the mean score at 100 s, {_NAMES[name]}",
                     PAPER["ci_width"], text))
    rows.append(("Execution time per run, monotone (learning only), mean [95 % CI]",
                 PAPER["exec_monotone"], _ci(m["wall_time_s"], 1, " s")))
    rows.append(("Execution time per run, original (learning only), mean [95 % CI]",
                 PAPER["exec_online"], _ci(o["wall_time_s"], 1, " s")))
    qp = m.get("qp", {})
    rows.append(("Time per constrained policy improvement (QP solve, eq. 12)",
                 PAPER["improvement"],
                 f"median {_num(qp.get('median_ms'), 2)} ms, p99 {_num(qp.get('p99_ms'), 2)} ms, "
                 f"max {_num(qp.get('max_ms'), 2)} ms over {qp.get('count', 0)} solves; "
                 f"{qp.get('failures', 0)} failures"))
    rows.append(("Policy improvements per run (monotone / original)",
                 "1200 (derived: 120 000 samples / K_θ = 100)",
                 f"{m['n_improvements']:.0f} / {o['n_improvements']:.0f}"))
    workers = f"{ex.get('workers')} worker(s), {ex.get('executor')}"
    if ex.get("scheduler"):
        workers += f" at {ex['scheduler']}"
    load = mach.get("load_average")
    load_text = "" if not load else (f"; load average at the end {load[0]:g} / {load[1]:g} / "
                                     f"{load[2]:g} (1 / 5 / 15 min)")
    rows.append(("Machine", PAPER["machine"],
                 f"{mach['cpu']}, {mach['cores']} cores; Python {summary['versions']['python']}, "
                 f"numpy {summary['versions']['numpy']}, casadi {summary['versions']['casadi']}; "
                 f"{workers}{load_text}"))
    rows.append(("Runs", PAPER["runs"],
                 f"{cfg['runs']} runs × {cfg['duration']:g} s per algorithm, seed {cfg['seed']}, "
                 f"plant {cfg['plant']}"))
    lines = ["## lqrl reproduce beside Busoniu et al. (AQTR 2010), Section IV", "",
             "| Quantity | Paper | This run |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    lines += ["", "Execution times are measured inside each worker around learning only (the "
              "scoring of the snapshots is not included), with up to "
              f"{ex.get('workers')} runs in parallel.", "",
              f"Total wall time of the command: {summary['total_wall_time_s']:.1f} s "
              f"({ex.get('runs_loaded', 0)} of {2 * cfg['runs']} runs loaded from disk).", "",
              "Checks of the paper's claims:", ""]
    for text, ok in claims(summary):
        mark = "n/a" if ok is None else ("yes" if ok else "**no**")
        lines.append(f"- {text}: {mark}")
    lines += ["", f"Representative runs (median final score) shown in Fig. 2: monotone run "
              f"{m['representative_run']}, original run {o['representative_run']}.", ""]
    return "\n".join(lines)
