"""When learning beats the LQR: per problem and plant, the baselines, the DP reference and
the learners, with the headroom a learner has over the saturated LQR.

Usage::

    python benchmarks/beyond_lqr.py [--only PROBLEM ...] [--grid N] [--seeds 20]
                                    [--no-learners] [--out FILE.json]

For every case of :data:`PLANTS` (a registered problem of at most 3 states
and a plant it is scored on) the reference columns are, all scored with
:func:`lqrl.score` on that plant from the problem's score states:

* ``u ≡ 0``; the problem's saturated discounted LQR; the saturated LQR of the
  plant's true linear model, where the case names one;
* the DP reference of :func:`lqrl.optimal` with 41 input levels (its one-step
  look-ahead policy, and the exportable tabulated policy) and with the
  learner's own discrete actions, on the problem's default grid (301² for 2
  states, 51³ for 3); the score on the grid of half the resolution is the
  convergence check;
* the headroom: DP (41 levels) minus the saturated LQR.

Then each learner of :data:`LEARNERS` that applies to the case runs over
``--seeds`` seeds (``numpy.random.SeedSequence(0).spawn``, the same for every
learner), each on a new plant, and its final policy is scored on the plant:
mean and Student-t 95 % CI, the runs better than the saturated LQR, swing-ups
on the pendulum (|α| < 0.2 rad over the last second of a 5-s rollout from
hanging down at rest), and the learner's CPU seconds per run.

To add a plant: append a :class:`PlantCase` to :data:`PLANTS`. To add a
learner: append a :class:`Learner` whose ``run(problem, plant, seed)`` returns
a :class:`lqrl.LearningResult` or a :class:`lqrl.Policy`. Prints the table and
writes everything to ``benchmarks/beyond_lqr.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

import lqrl  # noqa: E402
from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_problem  # noqa: E402
from lqrl.reproduction.stats import mean_ci  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nonlinear_study import (  # noqa: E402
    INERTIA_FACTOR,
    mismatched_motor_plant,
    swings_up,
)

HERE = Path(__file__).resolve().parent
Policyish = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PlantCase:
    """A problem and the plant it is scored on.

    Attributes
    ----------
    problem : str
        Registry name.
    plant : str
        A short label of the plant.
    factory : callable or None
        ``factory(problem)`` returns a new plant; None: the problem's own plant.
    true_model : callable or None
        ``true_model()`` returns the problem of the plant's true linear model,
        whose saturated LQR is the "true-model LQR" column.
    """

    problem: str
    plant: str
    factory: Callable[[lqrl.Problem], Any] | None = None
    true_model: Callable[[], lqrl.Problem] | None = None

    def make(self, problem: lqrl.Problem) -> Any:
        """A new plant (the problem's own one without a factory)."""
        return problem.plant() if self.factory is None else self.factory(problem)


@dataclass(frozen=True)
class Learner:
    """A learner row.

    Attributes
    ----------
    name : str
    cases : tuple of (problem, plant label)
        The cases it runs on.
    run : callable
        ``run(problem, plant, seed) -> LearningResult | Policy``; ``seed`` is a
        :class:`numpy.random.SeedSequence`.
    """

    name: str
    cases: tuple[tuple[str, str], ...]
    run: Callable[[lqrl.Problem, Any, np.random.SeedSequence], Any]


#: The cases: add a plant with one line.
PLANTS: list[PlantCase] = [
    PlantCase("dc_motor", "model"),
    PlantCase("dc_motor", "J x 5, Coulomb 5 mN m", mismatched_motor_plant,
              lambda: dc_motor_problem(DCMotorParameters(J=INERTIA_FACTOR
                                                         * DCMotorParameters().J))),
    PlantCase("pendulum_swingup", "nonlinear"),
    PlantCase("two_inertia", "model"),
]

def _online_derived(problem: lqrl.Problem, plant: Any, seed: np.random.SeedSequence) -> Any:
    """Online LSPI, 300 s, with the settings ``LSPIConfig.for_problem`` derives."""
    config = lqrl.LSPIConfig.for_problem(problem, duration=300.0, algorithm="online")
    return lqrl.OnlineLSPI(problem, config, plant=plant).learn(
        300.0, seed=np.random.default_rng(seed))


def _guarded_redesign(problem: lqrl.Problem, plant: Any, seed: np.random.SeedSequence) -> Any:
    """The guarded LQR redesign with friction and dead-zone terms (30 s of plant data),
    the settings ``docs/lqr-redesign.md`` recommends."""
    import dataclasses

    from lqrl.redesign import LQRRedesign, RedesignConfig

    lspi = dataclasses.replace(lqrl.LSPIConfig.for_problem(problem), sizes=(17, 17),
                               n_samples=2000)
    cfg = RedesignConfig(correction=False, coulomb=1, dead_zone=True)
    return LQRRedesign(problem, lspi, cfg, plant=plant).learn(
        30.0, seed=np.random.default_rng(seed))


#: The learner rows: add a learner with one entry.
LEARNERS: list[Learner] = [
    Learner("online LSPI, derived settings, 300 s", (("pendulum_swingup", "nonlinear"),),
            _online_derived),
    Learner("guarded LQR redesign, 30 s", (("dc_motor", "J x 5, Coulomb 5 mN m"),),
            _guarded_redesign),
]


def saturated_lqr(problem: lqrl.Problem, gain_of: lqrl.Problem | None = None) -> Policyish:
    """``sat(L x)`` with the discounted LQR gain of ``gain_of`` (default ``problem``)."""
    design = lqrl.discounted_lqr(gain_of or problem)
    return lambda x: design.policy(np.atleast_2d(x), problem)


def references(case: PlantCase, grid: int | None) -> dict[str, Any]:
    """The reference columns of one case."""
    problem = lqrl.get_problem(case.problem)
    out: dict[str, Any] = {"problem": case.problem, "plant": case.plant}
    plant = case.make(problem) if case.factory is not None else None
    try:
        start = time.process_time()
        dp = lqrl.optimal(problem, plant, grid=grid, levels=41, progress=None)
        out["dp_cpu_s"] = time.process_time() - start
        rep = dp.report
        assert rep is not None
        out.update(zero=rep.zero, saturated_lqr=rep.saturated_lqr, dp_41=rep.dp,
                   dp_41_tabulated=rep.dp_tabulated, dp_41_half_grid=rep.dp_half,
                   grid=list(rep.grid), half_grid=list(rep.half_grid or ()),
                   headroom=rep.headroom, headroom_percent=rep.headroom_percent,
                   dp_residual=dp.residual, dp_source=dp.source)
        acts = lqrl.optimal(problem, plant, grid=grid, actions=problem.actions, check=False,
                            progress=None)
        assert acts.report is not None
        out["dp_learner_actions"] = acts.report.dp
        out["dp_learner_actions_tabulated"] = acts.report.dp_tabulated
        out["learner_actions"] = problem.actions.ravel().tolist() if problem.ninputs == 1 \
            else problem.actions.tolist()
        out["true_model_lqr"] = None
        if case.true_model is not None:
            out["true_model_lqr"] = lqrl.score(problem, saturated_lqr(problem,
                                                                       case.true_model()),
                                               plant=plant)
        if case.problem == "pendulum_swingup":
            out["swings_up"] = {"saturated_lqr": swings_up(problem, saturated_lqr(problem)),
                                "dp_41_tabulated": swings_up(problem, dp.policy),
                                "dp_41": swings_up(problem, dp.lookahead)}
    finally:
        if plant is not None:
            plant.close()
    return out


def learner_row(learner: Learner, case: PlantCase, seeds: int,
                reference: dict[str, Any]) -> dict[str, Any]:
    """``learner`` over ``seeds`` seeds on ``case``: scores, CI, swing-ups, CPU."""
    problem = lqrl.get_problem(case.problem)
    scores, cpu, ups = [], [], []
    for seed in np.random.SeedSequence(0).spawn(seeds):
        plant = case.make(problem) if case.factory is not None else None
        try:
            start = time.process_time()
            got = learner.run(problem, plant, seed)
            cpu.append(time.process_time() - start)
            policy = got.policy() if isinstance(got, lqrl.LearningResult) else got
            scores.append(lqrl.score(problem, policy, plant=plant))
            if case.problem == "pendulum_swingup":
                ups.append(swings_up(problem, policy))
        finally:
            if plant is not None:
                plant.close()
    lqr = reference["saturated_lqr"]
    row = {"learner": learner.name, "runs": seeds, "scores": scores, **mean_ci(scores),
           "better_than_saturated_lqr": int(sum(s > lqr for s in scores)),
           "cpu_s_mean": float(np.mean(cpu))}
    if ups:
        row["swing_ups"] = int(sum(ups))
    if reference.get("headroom"):
        row["headroom_captured"] = (row["mean"] - lqr) / reference["headroom"]
    return row


def _f(v: Any) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of the reference columns (and learner rows) of every case."""
    head = ("| problem / plant | u ≡ 0 | saturated LQR | true-model LQR | DP, 41 levels "
            "(tabulated) | DP, learner actions (tabulated) | headroom | half-grid DP |")
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        lines.append(
            f"| {r['problem']} / {r['plant']} | {_f(r['zero'])} | {_f(r['saturated_lqr'])} | "
            f"{_f(r['true_model_lqr'])} | {_f(r['dp_41'])} ({_f(r['dp_41_tabulated'])}) | "
            f"{_f(r['dp_learner_actions'])} ({_f(r['dp_learner_actions_tabulated'])}) | "
            f"{r['headroom']:+.2f} "
            f"({r['headroom_percent']:+.2f} %) | {_f(r['dp_41_half_grid'])} |")
    learners = [(r, lr) for r in rows for lr in r.get("learners", [])]
    if learners:
        lines += ["", "| problem / plant | learner | mean [95 % CI] | > sat. LQR | swing-ups "
                  "| headroom captured | CPU s/run |", "|" + "---|" * 7]
        for r, lr in learners:
            ci = f"{_f(lr['mean'])} [{_f(lr['ci95_low'])}, {_f(lr['ci95_high'])}]"
            cap = lr.get("headroom_captured")
            lines.append(f"| {r['problem']} / {r['plant']} | {lr['learner']} | {ci} | "
                         f"{lr['better_than_saturated_lqr']}/{lr['runs']} | "
                         f"{lr.get('swing_ups', '—')} | "
                         f"{'—' if cap is None else f'{100 * cap:.0f} %'} | "
                         f"{lr['cpu_s_mean']:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", default=None, metavar="PROBLEM")
    parser.add_argument("--grid", type=int, default=None,
                        help="nodes per state (default: lqrl.optimal's, 301² / 51³)")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--no-learners", action="store_true")
    parser.add_argument("--out", type=Path, default=HERE / "beyond_lqr.json")
    args = parser.parse_args(argv)
    rows = []
    for case in PLANTS:
        if args.only and case.problem not in args.only:
            continue
        ref = references(case, args.grid)
        print(f"{case.problem} / {case.plant}: u=0 {_f(ref['zero'])}, sat. LQR "
              f"{_f(ref['saturated_lqr'])}, true-model LQR {_f(ref['true_model_lqr'])}, DP 41 "
              f"{_f(ref['dp_41'])} (tabulated {_f(ref['dp_41_tabulated'])}, half grid "
              f"{_f(ref['dp_41_half_grid'])}), DP learner actions "
              f"{_f(ref['dp_learner_actions'])}, headroom {ref['headroom']:+.2f}; DP CPU "
              f"{ref['dp_cpu_s']:.1f} s", flush=True)
        if not args.no_learners:
            ref["learners"] = [learner_row(lr, case, args.seeds, ref) for lr in LEARNERS
                               if (case.problem, case.plant) in lr.cases]
        rows.append(ref)
    print()
    print(table(rows))
    record = {"command": " ".join(["python", "benchmarks/beyond_lqr.py", *(argv or
                                                                           sys.argv[1:])]),
              "clock": "time.process_time, one thread, on a shared 2-core machine",
              "cases": rows}
    args.out.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
