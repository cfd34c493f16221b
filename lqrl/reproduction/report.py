"""``report.md``: this reproduction set beside the paper's Section IV, point by point.

The report covers whichever variants were run (see
:data:`lqrl.reproduction.config.VARIANTS`): rows for a variant the paper does
not have (``monotone-lqr-init``) say so in the paper's column, a second table
sets the variants' learning curves side by side, and only the claims about
variants that were run are checked.

The paper's figures are quoted from Busoniu et al. (AQTR 2010), Sec. IV-C; the
rest comes from ``summary.json`` (see :mod:`lqrl.reproduction.stats`).
"""

from __future__ import annotations

from typing import Any

from lqrl.reproduction.stats import SCORE_TIMES

__all__ = ["LQR_FLOOR", "LQR_START", "PAPER", "claims", "render_report"]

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

#: Names of the variants in the report ("original" as in the paper).
_NAMES: dict[str, str] = {"monotone": "monotone", "online": "original",
                          "monotone-lqr-init": "monotone, LQR-seeded"}
#: The paper's column for a variant it does not have.
_NOT_IN_PAPER = "not in the paper"
#: Claim on the LQR-seeded variant: the first snapshot's mean within this
#: fraction of the saturated-LQR score, and the mean curve never more than
#: :data:`LQR_FLOOR` below it.
LQR_START: float = 0.01
LQR_FLOOR: float = 0.02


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


def _lqr_claim(entry: dict[str, Any], ref: float) -> tuple[str, bool | None]:
    start = (entry.get("score_at_0s") or {}).get("mean")
    low = entry["mean_curve_min"]["score"]
    floor = ref - LQR_FLOOR * abs(ref)
    text = (f"monotone, LQR-seeded starts near the saturated-LQR score and never falls far "
            f"below it (mean at 0 s within {100 * LQR_START:g} % of {ref:.2f}: {_num(start, 2)}; "
            f"lowest point of the mean curve ≥ LQR − {100 * LQR_FLOOR:g} % = {floor:.2f}: "
            f"{low:.2f} at {entry['mean_curve_min']['time_s']:g} s)")
    if start is None:
        return text, None
    return text, bool(abs(start - ref) <= LQR_START * abs(ref) and low >= floor)


def claims(summary: dict[str, Any]) -> list[tuple[str, bool | None]]:
    """The paper's qualitative claims, checked on this run (``None``: not decidable).

    Only the claims about the variants that were run are listed; with
    ``monotone-lqr-init`` also the expectation of the LQR seed:
    its first snapshot's mean within 1 % of the saturated-LQR score, and its
    mean curve never more than 2 % below that score.
    """
    algos = summary["algorithms"]
    m, o = algos.get("monotone"), algos.get("online")
    out: list[tuple[str, bool | None]] = []
    if m is not None:
        tm = m["time_to_within_1pct_s"]["mean_curve"]
        out.append(("monotone mean curve within 1 % of its final value by about 50 s (≤ 60 s)",
                    tm <= 60.0))
    if o is not None:
        to = o["time_to_within_1pct_s"]["mean_curve"]
        out.append(("original mean curve needs 150 s or more to stay within 1 %", to >= 150.0))
    if m is not None and o is not None:
        wm, wo = _width(m.get("score_at_100s")), _width(o.get("score_at_100s"))
        out += [
            ("monotone 95 % CI at 100 s narrower than the original's",
             None if wm is None or wo is None else wm < wo),
            ("monotone slower per run in execution time than the original",
             m["wall_time_s"]["mean"] > o["wall_time_s"]["mean"]),
        ]
    if "monotone-lqr-init" in algos:
        out.append(_lqr_claim(algos["monotone-lqr-init"],
                              summary["reference"]["saturated_lqr_score"]))
    return out


def _paper_rows(summary: dict[str, Any]) -> list[tuple[str, str, str]]:
    cfg, algos = summary["config"], summary["algorithms"]
    mach, ex = summary["machine"], summary["execution"]
    ref = summary["reference"]["saturated_lqr_score"]
    paper_conv = {"monotone": PAPER["convergence_monotone"],
                  "online": PAPER["convergence_online"]}
    paper_exec = {"monotone": PAPER["exec_monotone"], "online": PAPER["exec_online"]}
    rows: list[tuple[str, str, str]] = []
    for name, entry in algos.items():
        t1, t5 = entry["time_to_within_1pct_s"], entry["time_to_within_5pct_s"]
        rows.append((f"Convergence, {_NAMES[name]}: time after which the mean score stays "
                     "within 1 % (5 %) of its final value", paper_conv.get(name, _NOT_IN_PAPER),
                     f"{_num(t1['mean_curve'], 0)} s ({_num(t5['mean_curve'], 0)} s); per run "
                     f"{_ci(t1['per_run'], 0, ' s')}"))
    for name, entry in algos.items():
        rows.append((f"Final score at {cfg['duration']:g} s, {_NAMES[name]}, mean [95 % CI]",
                     PAPER["final_score"] if name in paper_conv else _NOT_IN_PAPER,
                     _ci(entry["final_score"], 2)))
    rows.append(("Score of the saturated LQR policy (reference line of Fig. 1)", "not given",
                 f"{ref:.2f}"))
    for name, entry in algos.items():
        at = entry.get("score_at_100s")
        text = "n/a (run shorter than 100 s)" if at is None else (
            f"{_num(_width(at), 2)} (mean {_ci(at, 2)})")
        rows.append((f"95 % CI width of the mean score at 100 s, {_NAMES[name]}",
                     PAPER["ci_width"] if name in paper_conv else _NOT_IN_PAPER, text))
    for name, entry in algos.items():
        rows.append((f"Execution time per run, {_NAMES[name]} (learning only), mean [95 % CI]",
                     paper_exec.get(name, _NOT_IN_PAPER), _ci(entry["wall_time_s"], 1, " s")))
    for name, entry in algos.items():
        if "qp" not in entry:
            continue
        qp = entry["qp"]
        rows.append((f"Time per constrained policy improvement (QP solve, eq. 12), "
                     f"{_NAMES[name]}", PAPER["improvement"],
                     f"median {_num(qp.get('median_ms'), 2)} ms, p99 "
                     f"{_num(qp.get('p99_ms'), 2)} ms, max {_num(qp.get('max_ms'), 2)} ms over "
                     f"{qp.get('count', 0)} solves; {qp.get('failures', 0)} failures"))
    rows.append((f"Policy improvements per run ({' / '.join(_NAMES[n] for n in algos)})",
                 "1200 (derived: 120 000 samples / K_θ = 100)",
                 " / ".join(f"{e['n_improvements']:.0f}" for e in algos.values())))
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
                 f"{cfg['runs']} runs × {cfg['duration']:g} s per variant "
                 f"({', '.join(algos)}), seed {cfg['seed']}, plant {cfg['plant']}"))
    return rows


def _curve_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the per-variant table: scores over time and convergence."""
    cfg, algos = summary["config"], summary["algorithms"]
    rows = []
    for t in SCORE_TIMES:
        rows.append([f"Mean score at {t} s [95 % CI]"] + [
            "n/a (shorter run)" if e.get(f"score_at_{t}s") is None
            else _ci(e[f"score_at_{t}s"], 2) for e in algos.values()])
    rows.append([f"Final mean score at {cfg['duration']:g} s [95 % CI]"]
                + [_ci(e["final_score"], 2) for e in algos.values()])
    rows.append(["Lowest point of the mean curve"]
                + [f"{e['mean_curve_min']['score']:.2f} at {e['mean_curve_min']['time_s']:g} s"
                   for e in algos.values()])
    rows.append(["Time to within 1 % of the final mean (mean curve; per run)"]
                + [f"{_num(e['time_to_within_1pct_s']['mean_curve'], 0)} s; "
                   f"{_ci(e['time_to_within_1pct_s']['per_run'], 0, ' s')}"
                   for e in algos.values()])
    return rows


def render_report(summary: dict[str, Any]) -> str:
    """The Markdown report of a ``summary.json`` dictionary (any of the variants)."""
    cfg, algos, ex = summary["config"], summary["algorithms"], summary["execution"]
    lines = ["## lqrl reproduce beside Busoniu et al. (AQTR 2010), Section IV", "",
             "| Quantity | Paper | This run |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in _paper_rows(summary)]
    lines += ["", "Execution times are measured inside each worker around learning only (the "
              "scoring of the snapshots is not included), with up to "
              f"{ex.get('workers')} runs in parallel.", "",
              f"Total wall time of the command: {summary['total_wall_time_s']:.1f} s "
              f"({ex.get('runs_loaded', 0)} of {len(algos) * cfg['runs']} runs loaded from "
              "disk).", "",
              f"Learning curves per variant ({cfg['runs']} runs each; saturated LQR "
              f"{summary['reference']['saturated_lqr_score']:.2f}):", "",
              "| | " + " | ".join(_NAMES[n] for n in algos) + " |",
              "| --- |" + " --- |" * len(algos)]
    lines += ["| " + " | ".join(row) + " |" for row in _curve_rows(summary)]
    ref = summary["reference"]
    if "saturated_lqr_score_plant" in ref:
        lines += ["", f"Scored on the plant learned on ({cfg.get('plant')}), not only on the "
                  "model:", "", "| policy | score on the model | score on the plant |",
                  "| --- | --- | --- |",
                  f"| saturated LQR of the model | {ref['saturated_lqr_score']:.2f} | "
                  f"{ref['saturated_lqr_score_plant']:.2f} |",
                  f"| u = 0 | | {ref['zero_input_score_plant']:.2f} |"]
        for n, entry in algos.items():
            if "final_score_plant" in entry:
                lines.append(f"| {_NAMES[n]}, final (mean of runs) | "
                             f"{entry['final_score']['mean']:.2f} | "
                             f"{entry['final_score_plant']['mean']:.2f} |")
        if any("final_score_plant" in e for e in algos.values()):
            best = max(e["final_score_plant"]["mean"] for e in algos.values()
                       if "final_score_plant" in e)
            verdict = "beats" if best > ref["saturated_lqr_score_plant"] else "does not beat"
            lines += ["", f"On the plant, the best learner {verdict} the model-based "
                      "saturated LQR."]
    if cfg.get("problem", "dc_motor") != "dc_motor":
        lines += ["", f"Problem: {cfg['problem']}; the paper's figures above are the DC "
                  "motor's and are not comparable."]
    lines += ["", "Checks of the paper's claims:", ""]
    for text, ok in claims(summary):
        mark = "n/a" if ok is None else ("yes" if ok else "**no**")
        lines.append(f"- {text}: {mark}")
    shown = ", ".join(f"{_NAMES[n]} run {r}" for n, r in summary["fig2"]["runs"].items())
    lines += ["", f"Representative runs (median final score) shown in Fig. 2: {shown}.", ""]
    return "\n".join(lines)
