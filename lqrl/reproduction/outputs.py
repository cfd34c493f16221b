"""The final files of a reproduction, computed from its run records only.

:func:`write_outputs` writes ``curves.csv``, ``summary.json``, ``fig1.png``/``.pdf``,
``fig2.png``/``.pdf`` and ``report.md``. Because it reads nothing but the run
records (and the fixed problem), the files are the same whether the runs were
computed in one go, on any executor, or across interrupted and resumed
invocations -- apart from the wall-clock fields listed in
:data:`lqrl.reproduction.stats.WALL_CLOCK_KEYS`.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from lqrl.control.lqr import discounted_lqr
from lqrl.evaluation.scoring import rollout, score
from lqrl.io.atomic import atomic_write_text
from lqrl.policies.base import Policy
from lqrl.policies.greedy import GreedyQPolicy
from lqrl.problems.problem import Problem
from lqrl.problems.registry import axis_labels, get_problem
from lqrl.reproduction.config import FORMAT_VERSION, VARIANTS, ReproduceConfig, variant_algorithm
from lqrl.reproduction.report import render_report
from lqrl.reproduction.stats import algorithm_summary, curve_band, curve_matrix
from lqrl.training import make_learner, package_versions

__all__ = ["FIG2_DURATION", "FIG2_X0", "SEED_SCHEME", "fig2_variants", "final_policy",
           "machine_info", "write_outputs"]

#: Initial state of the controlled trajectories of Fig. 2 (angle -π rad, at rest).
FIG2_X0: tuple[float, float] = (-float(np.pi), 0.0)


def fig2_x0(problem: Problem) -> np.ndarray:
    """The initial state of Fig. 2's trajectories: the low end of the first state's
    range, every other state at 0 (clipped into the box); the paper's ``[-π, 0]``
    for the DC motor."""
    x0 = np.clip(np.zeros(problem.nstates), problem.state_low, problem.state_high)
    x0[0] = problem.state_low[0]
    return x0
#: Length of the controlled trajectories of Fig. 2 (s): one learning trial.
FIG2_DURATION: float = 1.5
#: Human-readable seed scheme, stored in ``summary.json``.
SEED_SCHEME = (f"numpy.random.SeedSequence(seed).spawn({len(VARIANTS)})[k].spawn(runs)[run], "
               + ", ".join(f"k = {k} for {v}" for k, v in enumerate(VARIANTS))
               + " (spawn_key = (k, run), whatever the other variants run)")


def machine_info() -> dict[str, Any]:
    """CPU model, core count, platform and load average of this machine."""
    cpu = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info: dict[str, Any] = {"cpu": cpu or platform.processor() or platform.machine() or "unknown",
                            "cores": os.cpu_count(), "platform": platform.platform()}
    try:  # load over the last 1, 5, 15 min: above the core count, runs shared the CPU
        info["load_average"] = [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):  # pragma: no cover - not POSIX
        info["load_average"] = None
    return info


def final_policy(problem: Problem, config: ReproduceConfig, record: dict[str, Any]) -> Policy:
    """The final policy of a run record (the parameters of its last snapshot)."""
    learner = make_learner(variant_algorithm(record["algorithm"]), problem, config.lspi)
    return learner.make_policy(np.asarray(record["final_params"], dtype=float))


def _curves_csv(records: dict[str, list[dict[str, Any]]]) -> str:
    """``algorithm,run,time_s,score`` (and ``score_plant`` when the runs were also
    scored on a plant other than the model)."""
    plant = all("scores_plant" in r for recs in records.values() for r in recs)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["algorithm", "run", "time_s", "score", *(["score_plant"] if plant else [])])
    for alg, recs in records.items():
        for rec in recs:
            for i, (t, s) in enumerate(zip(rec["times"], rec["scores"])):
                extra = [repr(float(rec["scores_plant"][i]))] if plant else []
                w.writerow([alg, rec["run"], f"{t:.10g}", repr(float(s)), *extra])
    return buf.getvalue()


def fig2_variants(variants: list[str] | tuple[str, ...]) -> list[str]:
    """The variants shown in Fig. 2, like the paper's: a monotone policy beside the
    original's greedy one.

    ``monotone`` and ``online`` when they were run; ``monotone-lqr-init`` takes
    the monotone column only when ``monotone`` was not run (its final policy
    is much like the monotone one, and a third column would add little).
    """
    shown = [v for v in ("monotone", "online") if v in variants]
    if "monotone" not in variants and "monotone-lqr-init" in variants:
        shown.insert(0, "monotone-lqr-init")
    return shown


def _fig2_panels(problem: Problem, config: ReproduceConfig,
                 records: dict[str, list[dict[str, Any]]],
                 representative: dict[str, int]) -> list[Any]:
    """One panel per shown variant and input: the policy over the first two state
    axes (the others at 0) and its trajectory from :func:`fig2_x0`."""
    from lqrl.evaluation.plotting import COLORS, LABELS, PolicyPanel, policy_map

    panels = []
    for alg, run in representative.items():
        policy = final_policy(problem, config, records[alg][run])
        traj = rollout(problem, policy, fig2_x0(problem), FIG2_DURATION)
        discrete = isinstance(policy, GreedyQPolicy)
        kind = "greedy discrete action" if discrete else "continuous saturated action"
        for j in range(problem.ninputs):
            x1, x2, u = policy_map(policy, problem.state_low, problem.state_high,
                                   input_index=j)
            which = f", input {j + 1}" if problem.ninputs > 1 else ""
            panels.append(PolicyPanel(title=f"{LABELS[alg]}\nrun {run}, {kind}{which}", x1=x1,
                                      x2=x2, u=u, trajectory=traj, discrete=discrete,
                                      actions=sorted(set(problem.actions[:, j].tolist())),
                                      color=COLORS[alg], input_index=j))
    return panels


def write_outputs(out: str | os.PathLike, config: ReproduceConfig,
                  records: dict[str, list[dict[str, Any]]], *, total_wall_time_s: float,
                  execution: dict[str, Any]) -> dict[str, Any]:
    """Write every final file of a reproduction into ``out``; returns the summary.

    Parameters
    ----------
    out : path
    config : ReproduceConfig
    records : dict
        ``{variant: [record of run 0, run 1, ...]}``, variants in canonical order
        (:meth:`lqrl.reproduction.store.ResultsStore.load_runs`).
    total_wall_time_s : float
        Wall time of the command, stored in ``summary.json``.
    execution : dict
        How the runs were executed (executor, workers, runs computed/loaded).

    Returns
    -------
    dict
        The content of ``summary.json``.
    """
    # matplotlib is imported only here: worker processes import this package for
    # run_one and never draw.
    from lqrl.evaluation.plotting import (
        learning_curves_figure,
        policy_trajectories_figure,
        save_figure,
    )

    out = Path(out)
    problem = get_problem(config.problem)
    design = discounted_lqr(problem)
    lqr = (lambda x: design.policy(x, problem))  # noqa: E731
    reference = score(problem, lqr, tol=config.eval_tol)
    refs: dict[str, Any] = {"saturated_lqr_score": reference, "L": design.L.tolist(),
                            "gamma": design.gamma}
    if any("scores_plant" in r for recs in records.values() for r in recs):
        from lqrl.plants.spec import make_plant

        zero = (lambda x: np.zeros((len(x), problem.ninputs)))  # noqa: E731
        plant = make_plant(config.plant, problem)
        try:
            refs["saturated_lqr_score_plant"] = score(problem, lqr, tol=config.eval_tol,
                                                      plant=plant)
            refs["zero_input_score_plant"] = score(problem, zero, tol=config.eval_tol,
                                                   plant=plant)
        finally:
            plant.close()
    algos = {alg: algorithm_summary(recs) for alg, recs in records.items()}
    summary: dict[str, Any] = {
        "format": FORMAT_VERSION,
        "config": config.to_dict(),
        "seed_scheme": SEED_SCHEME,
        "reference": refs,
        "fig2": {"x0": fig2_x0(problem).tolist(), "duration_s": FIG2_DURATION,
                 "runs": {a: algos[a]["representative_run"] for a in fig2_variants(list(algos))}},
        "algorithms": algos,
        "total_wall_time_s": float(total_wall_time_s),
        "execution": dict(execution),
        "machine": machine_info(),
        "versions": package_versions(),
    }
    atomic_write_text(out / "curves.csv", _curves_csv(records))
    atomic_write_text(out / "summary.json",
                      json.dumps(summary, indent=2, allow_nan=False) + "\n")

    times = None
    bands = {}
    for alg, recs in records.items():
        times, scores = curve_matrix(recs)
        bands[alg] = curve_band(scores)
    # the zoomed panel spans 25 % of the reference score below it and 5 % above
    zoom = (reference - 0.25 * abs(reference), reference + 0.05 * abs(reference))
    fig1 = learning_curves_figure(times, bands, reference=reference, zoom=zoom)
    save_figure(fig1, out / "fig1")
    panels = _fig2_panels(problem, config, records, summary["fig2"]["runs"])
    states, inputs = axis_labels(problem)
    fig2 = policy_trajectories_figure(
        panels, (float(problem.input_low.min()), float(problem.input_high.max())),
        state_labels=(states[0], states[1]),
        input_label=inputs[0] if problem.ninputs == 1 else "input u")
    save_figure(fig2, out / "fig2")
    atomic_write_text(out / "report.md", render_report(summary))
    return summary
