"""LQR-seeded learning on plants that differ from their model: seed, DP headroom, guarded runs.

Usage::

    python benchmarks/mismatch.py [--seeds 20] [--duration 30] [--algorithm redesign]
        [--plants NAME ...] [--dp-grid 301] [--dp-levels 41] [--fmu-dp-grid 101]
        [--out benchmarks/mismatch.json]

Every plant is learned on with the DC motor's nominal model (the paper's
problem) as the model: the mismatched motor (inertia × 5 and 5 mN·m of
Coulomb friction), a heavier load (inertia × 5), unmodelled Coulomb friction
(5 mN·m), an actuator dead zone (2 V), a weaker actuator (gain × 0.6), all
from :mod:`lqrl.problems.mismatch`, and the friction FMU of ``docs/fmu.md``
(pythonfmu, ``tau_c`` = 5 mN·m, ``sign(ω)`` friction). Per plant:
``u ≡ 0``, the seed (the saturated LQR of the model) and the DP reference
(:func:`lqrl.optimal` on the plant; a coarser grid on the FMU, which steps one
state at a time), then ``--seeds`` runs of
:class:`lqrl.redesign.LQRRedesign` (``--algorithm redesign``: the
redesign and its guard, with the Coulomb friction of the speed identified and
compensated unless ``--coulomb -1``, and a dead zone unless ``--no-dead-zone``,
both compensated on a 17 × 17 RBF grid (``--sizes``); ``redesign+rbf``: then the guarded
monotone correction) of ``--duration`` seconds of plant time, with seeds from
``numpy.random.SeedSequence(0).spawn``. Reported: mean final score on the
plant with its 95 % Student-t interval, the worst run relative to the seed,
the runs ending at or above seed − 0.05 %, the fraction of the DP headroom
captured by the mean, the learner's CPU seconds per run (``process_time``,
guard rollouts and identification included, scoring not) and the plant
seconds of identification and of the guard. Figures measured on a loaded
2-core machine: CPU seconds, not wall time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import lqrl  # noqa: E402
from lqrl.problems import mismatch as mm  # noqa: E402
from lqrl.problems.dc_motor import DCMotorParameters  # noqa: E402
from lqrl.redesign import LQRRedesign, RedesignConfig  # noqa: E402
from lqrl.training import package_versions  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FMU_SOURCE = ROOT / "tests" / "fmus" / "dc_motor_pythonfmu.py"
TAU_C = 5e-3                        # N m
VOLTS = TAU_C * DCMotorParameters().R / DCMotorParameters().K   # the same friction in volts
#: A run ends "no worse than its seed" at or above seed - this fraction of |seed|.
TOLERANCE = 5e-4


def plants() -> dict[str, Callable[[], tuple[lqrl.Problem, Any, Callable[[], None]]]]:
    """Name -> builder of ``(problem, plant, cleanup)``; the problem's model is nominal."""
    def variant(make: Callable[[lqrl.Problem], lqrl.Problem]) -> Callable[[], Any]:
        def build() -> tuple[lqrl.Problem, Any, Callable[[], None]]:
            prob = make(lqrl.dc_motor_problem())
            plant = prob.plant()
            return prob, plant, plant.close
        return build

    def fmu() -> tuple[lqrl.Problem, Any, Callable[[], None]]:
        from pythonfmu.builder import FmuBuilder

        from lqrl.plants.spec import make_plant

        folder = Path(tempfile.mkdtemp(prefix="lqrl-mismatch-"))
        path = Path(FmuBuilder.build_FMU(FMU_SOURCE, dest=folder))
        spec = (f"fmu:{path}?inputs=voltage&states=theta,omega&hidden=&start=theta0,omega0"
                f"&tau_c={TAU_C}")
        prob = lqrl.dc_motor_problem()
        plant = make_plant(spec, prob)
        return prob, plant, plant.close


    return {
        "mismatched_motor": variant(lambda p: mm.mismatched_motor(p)),
        "heavier_x5": variant(lambda p: mm.heavier(p, 5.0)),
        "coulomb_5mNm": variant(lambda p: mm.coulomb(p, VOLTS, velocity=1)),
        "dead_zone_2V": variant(lambda p: mm.dead_zone(p, 2.0)),
        "weaker_x0.6": variant(lambda p: mm.weaker_actuator(p, 0.6)),
        "friction_fmu": fmu,
    }


def _ci(values: np.ndarray) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return float(v.mean()), float("nan")
    return float(v.mean()), float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1)
                                  / math.sqrt(len(v)))


def study(name: str, build: Callable[[], Any], args: argparse.Namespace) -> dict[str, Any]:
    """Baselines, DP and the seeded runs on one plant."""
    prob, plant, cleanup = build()
    try:
        design = lqrl.discounted_lqr(prob)
        seed_score = lqrl.score(prob, lambda x: design.policy(x, prob), plant=plant)
        zero = lqrl.score(prob, lambda x: np.zeros((len(x), prob.ninputs)), plant=plant)
        grid = args.fmu_dp_grid if name == "friction_fmu" else args.dp_grid
        t0 = time.process_time()
        dp = lqrl.optimal(prob, plant=plant, grid=grid, levels=args.dp_levels, check=False,
                          progress=False).report
        dp_cpu = time.process_time() - t0
        headroom = dp.dp - seed_score
        print(f"{name}: u=0 {zero:.2f}, seed {seed_score:.2f}, DP {dp.dp:.2f} "
              f"({grid}², {args.dp_levels} levels, {dp_cpu:.0f} CPU-s), headroom {headroom:+.2f}",
              flush=True)
        cfg = RedesignConfig(correction=args.algorithm == "redesign+rbf",
                             identification_time=args.identification_time,
                             coulomb=None if args.coulomb < 0 else args.coulomb,
                             dead_zone=args.dead_zone)
        lspi = dataclasses.replace(lqrl.LSPIConfig.for_problem(prob), sizes=tuple(args.sizes),
                                   n_samples=args.n_samples)
        runs = []
        for i, ss in enumerate(np.random.SeedSequence(0).spawn(args.seeds)):
            t0 = time.process_time()
            res = LQRRedesign(prob, lspi, cfg, plant=plant).learn(
                args.duration, seed=np.random.default_rng(ss))
            cpu = time.process_time() - t0
            final = lqrl.score(prob, res.policy(), plant=plant)
            runs.append({"seed": list(ss.spawn_key), "final": final, "published": res.published,
                         "cpu_s": cpu, "guard_plant_s": res.guard_plant_seconds,
                         "coulomb": None if res.model is None or res.model.coulomb is None
                         else res.model.coulomb.tolist(),
                         "identification_s": res.identification_seconds,
                         "gain": np.asarray(res.gain).tolist(),
                         "decisions": {k: d.to_dict() for k, d in res.decisions.items()}})
            print(f"  run {i:2d}: {final:.3f} ({res.published}), {cpu:.1f} CPU-s", flush=True)
    finally:
        cleanup()
    finals = np.array([r["final"] for r in runs])
    mean, half = _ci(finals)
    floor = seed_score - TOLERANCE * abs(seed_score)
    rel = (finals - seed_score) / abs(seed_score)
    return {
        "zero": zero, "seed": seed_score, "dp": dp.dp, "dp_grid": grid,
        "dp_levels": args.dp_levels, "dp_cpu_s": dp_cpu, "headroom": headroom,
        "mean": mean, "ci95_half": half, "worst_relative_to_seed": float(rel.min()),
        "at_or_above_seed_minus_0.05pct": int(np.sum(finals >= floor)), "runs_n": len(runs),
        "headroom_captured": (mean - seed_score) / headroom if headroom > 0 else None,
        "published": {k: sum(r["published"] == k for r in runs)
                      for k in ("seed", "redesign", "compensation", "correction")},
        "cpu_s_mean": float(np.mean([r["cpu_s"] for r in runs])),
        "guard_plant_s": float(np.mean([r["guard_plant_s"] for r in runs])),
        "identification_plant_s": float(np.mean([r["identification_s"] for r in runs])),
        "runs": runs,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--duration", type=float, default=30.0,
                   help="plant seconds of each run (default 30)")
    p.add_argument("--identification-time", type=float, default=None,
                   help="plant seconds of identification (default: RedesignConfig's)")
    p.add_argument("--algorithm", choices=("redesign", "redesign+rbf"), default="redesign")
    p.add_argument("--coulomb", type=int, default=1,
                   help="velocity state whose Coulomb friction is identified and compensated "
                   "(default 1, the motor's speed; -1: none)")
    p.add_argument("--dead-zone", action=argparse.BooleanOptionalAction, default=True,
                   help="identify and compensate an actuator dead zone (default on)")
    p.add_argument("--sizes", type=int, nargs="+", default=[17, 17],
                   help="RBF grid of the compensation (default 17 17)")
    p.add_argument("--n-samples", type=int, default=2000,
                   help="states of the compensation's least-squares fit (default 2000)")
    p.add_argument("--plants", nargs="*", default=None, choices=list(plants()))
    p.add_argument("--dp-grid", type=int, default=301)
    p.add_argument("--dp-levels", type=int, default=41)
    p.add_argument("--fmu-dp-grid", type=int, default=101)
    p.add_argument("--out", default=str(HERE / "mismatch.json"))
    args = p.parse_args(argv)
    chosen = {k: v for k, v in plants().items() if args.plants is None or k in args.plants}
    out: dict[str, Any] = {"algorithm": args.algorithm, "duration_s": args.duration,
                           "coulomb": args.coulomb, "dead_zone": args.dead_zone,
                           "sizes": list(args.sizes), "n_samples": args.n_samples,
                           "identification_time": args.identification_time,
                           "seeds": args.seeds, "tolerance": TOLERANCE,
                           "host": platform.node(), "versions": package_versions(),
                           "plants": {}}
    path = Path(args.out)
    if path.is_file():                  # keep the other plants' figures of an earlier run
        old = json.loads(path.read_text())
        if all(old.get(k) == out[k] for k in ("algorithm", "duration_s", "coulomb", "dead_zone",
                                                "sizes", "n_samples", "identification_time")):
            out["plants"].update(old.get("plants", {}))
    for name, build in chosen.items():
        out["plants"][name] = study(name, build, args)
        path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\n{args.algorithm}, {args.duration:g} s of plant time, {args.seeds} seeds")
    print(f"{'plant':<18}{'u=0':>9}{'seed':>9}{'DP':>9}{'mean [95% CI]':>22}{'worst':>9}"
          f"{'>=seed':>8}{'headroom':>10}{'CPU s':>7}{'guard s':>8}")
    for name, r in out["plants"].items():
        cap = "-" if r["headroom_captured"] is None else f"{100 * r['headroom_captured']:.0f} %"
        print(f"{name:<18}{r['zero']:>9.2f}{r['seed']:>9.2f}{r['dp']:>9.2f}"
              f"{r['mean']:>10.2f} ±{r['ci95_half']:>5.2f}{'':>5}"
              f"{100 * r['worst_relative_to_seed']:>+8.3f}%"
              f"{r['at_or_above_seed_minus_0.05pct']:>5}/{r['runs_n']:<2}{cap:>10}"
              f"{r['cpu_s_mean']:>7.1f}{r['guard_plant_s']:>8.1f}")
    return out


if __name__ == "__main__":
    main()
