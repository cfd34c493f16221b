"""Pendulum swing-up: the learner with the settings ``LSPIConfig.for_problem`` derives.

Usage::

    python benchmarks/pendulum_swingup.py [--seeds N] [--duration S] [--algorithm A]
        [--actions LEVELS] [--set FIELD=VALUE ...] [--label NAME] [--workers W]
        [--out FILE.json]

``--seeds`` runs (seeds ``numpy.random.SeedSequence(0).spawn(N)``, 20 by default)
of ``--duration`` simulated seconds (300) of learning on the nonlinear plant of
``pendulum_swingup``, each with ``LSPIConfig.for_problem(problem, duration=...,
algorithm=...)`` and nothing else unless ``--set`` overrides a field (to measure a
route against the derived settings) or ``--actions`` gives other discrete voltages
(e.g. ``-3,-1.5,0,1.5,3``). Every final policy is scored on the plant over the
28-state grid and checked for a swing-up from rest hanging down
(:func:`lqrl.evaluation.holds_equilibrium`: ``|α| < 0.2`` rad over the last
second of a 5-s rollout). The learner's CPU time (``time.process_time`` around
``learn``, scoring excluded) is measured in the worker process.

Prints the mean final score with its 95 % Student-t CI, the swing-up count, the
CPU per run and every seed's final, against the goals (mean ≥ −1470, every run
better than the saturated LQR, ≥ 19/20 swing-ups, ≤ 30 s CPU) and the references;
writes them under ``--label`` (default ``derived``) into the JSON file (default
``benchmarks/pendulum_swingup.json``; other labels in it are kept).
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import lqrl  # noqa: E402
from lqrl.evaluation import holds_equilibrium  # noqa: E402
from lqrl.learning.decisions import learner_problem  # noqa: E402
from lqrl.problems.pendulum import pendulum_swingup_problem  # noqa: E402

HERE = Path(__file__).resolve().parent
DOWN = (-math.pi, 0.0)

#: Reference scores on the 28-state grid (plant, horizon 587): u ≡ 0 and the saturated
#: LQR (tests/test_pendulum.py checks both), and value iteration on a 301 × 301 grid
#: with its greedy policy over 41 input levels and over the learner's 3 actions.
REFERENCES = {"u=0": -2149.71, "saturated LQR": -1543.97, "DP, 41 levels": -1414.9,
              "DP, 3 actions": -1446.9}

#: The goals: mean final score, swing-ups (of 20), learner CPU per run (s).
GOAL_MEAN, GOAL_SWINGUPS, GOAL_CPU = -1470.0, 19 / 20, 30.0


def _problem(actions: tuple[float, ...] | None) -> lqrl.Problem:
    return pendulum_swingup_problem() if actions is None else pendulum_swingup_problem(
        actions=actions)


def run_one(task: tuple[dict[str, Any], str, tuple[float, ...] | None, float,
                        np.random.SeedSequence]) -> dict[str, Any]:
    """One run (in a worker): learn on the plant, score the final policy there."""
    config_dict, algorithm, actions, duration, seed = task
    problem = _problem(actions)
    config = lqrl.LSPIConfig.from_dict(config_dict)
    learner_cls = lqrl.OnlineLSPI if algorithm == "online" else lqrl.MonotoneOnlineLSPI
    with problem.plant() as plant:
        learner = learner_cls(problem, config, plant=plant)
        cpu0 = time.process_time()
        result = learner.learn(duration, seed=np.random.default_rng(seed))
        cpu = time.process_time() - cpu0
        policy = result.policy()
        final = lqrl.score(problem, policy, plant=plant)
        down = lqrl.score(problem, policy, x0=np.array([DOWN]), plant=plant)
    up = holds_equilibrium(problem, policy, DOWN, duration=5.0, hold=1.0, tolerance=0.2,
                           states=[0])
    return {"seed": list(seed.spawn_key), "final": final, "from_down": down,
            "swings_up": up, "cpu_s": cpu, "wall_learn_s": result.wall_time_s}


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, 95 % CI, worst, swing-ups, CPU per run."""
    finals = np.array([r["final"] for r in runs])
    n = len(finals)
    half = float(stats.t.ppf(0.975, n - 1) * finals.std(ddof=1) / math.sqrt(n)) if n > 1 \
        else float("nan")
    cpu = np.array([r["cpu_s"] for r in runs])
    return {"runs": n, "mean": float(finals.mean()), "ci95": half,
            "min": float(finals.min()), "max": float(finals.max()),
            "better_than_lqr": int(np.sum(finals > REFERENCES["saturated LQR"])),
            "swing_ups": int(sum(r["swings_up"] for r in runs)),
            "from_down_mean": float(np.mean([r["from_down"] for r in runs])),
            "cpu_s_mean": float(cpu.mean()), "cpu_s_max": float(cpu.max())}


def _parse_set(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set: expected FIELD=VALUE, got {item!r}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--algorithm", choices=("online", "monotone"), default="online")
    ap.add_argument("--actions", default=None,
                    help="discrete voltages, comma-separated (default the problem's -3,0,3)")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="FIELD=VALUE", help="override a derived LSPIConfig field")
    ap.add_argument("--label", default=None)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=HERE / "pendulum_swingup.json")
    args = ap.parse_args(argv)

    actions = None if args.actions is None else tuple(float(v) for v in args.actions.split(","))
    problem = _problem(actions)
    overrides = _parse_set(args.overrides)
    config = lqrl.LSPIConfig.for_problem(problem, duration=args.duration,
                                         algorithm=args.algorithm, **overrides)
    label = args.label or ("derived" if not overrides and actions is None else "route")
    levels = learner_problem(problem, config).actions[:, 0].tolist()
    print(f"{label}: {args.seeds} runs × {args.duration:g} s, {args.algorithm}, "
          f"learner's actions {levels}\n  {config}", flush=True)
    seeds = np.random.SeedSequence(0).spawn(args.seeds)
    tasks = [(config.to_dict(), args.algorithm, actions, args.duration, s) for s in seeds]
    runs: list[dict[str, Any]] = []
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            for r in pool.map(run_one, tasks):
                runs.append(r)
                _print_run(r)
    else:
        for t in tasks:
            runs.append(run_one(t))
            _print_run(runs[-1])
    summary = summarise(runs)
    _print_summary(summary)

    data: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    data.setdefault("variants", {})[label] = {
        "algorithm": args.algorithm, "duration_s": args.duration,
        "actions": levels, "overrides": overrides,
        "config": config.to_dict(), "summary": summary, "runs": runs}
    data["references"] = REFERENCES
    data["goals"] = {"mean": GOAL_MEAN, "swing_ups_fraction": GOAL_SWINGUPS,
                     "cpu_s_per_run": GOAL_CPU}
    data["host"] = {"python": sys.version.split()[0], "machine": platform.machine(),
                    "numpy": np.__version__, "lqrl": lqrl.__version__,
                    "note": "CPU per run measured on a 2-core machine shared with other work"}
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


def _print_run(r: dict[str, Any]) -> None:
    print(f"  seed {r['seed']}: final {r['final']:.2f}, from down {r['from_down']:.2f}, "
          f"swings up {r['swings_up']}, CPU {r['cpu_s']:.1f} s", flush=True)


def _print_summary(s: dict[str, Any]) -> None:
    n = s["runs"]
    lqr = REFERENCES["saturated LQR"]
    ok = {True: "met", False: "MISSED"}
    print(f"mean final {s['mean']:.2f} ± {s['ci95']:.2f} (95 % CI), worst {s['min']:.2f}, "
          f"best {s['max']:.2f}")
    print(f"  goal mean >= {GOAL_MEAN}: {ok[s['mean'] >= GOAL_MEAN]}")
    print(f"  every run better than the saturated LQR ({lqr}): "
          f"{s['better_than_lqr']}/{n} {ok[s['better_than_lqr'] == n]}")
    print(f"  swing-ups {s['swing_ups']}/{n}: {ok[s['swing_ups'] >= GOAL_SWINGUPS * n]}")
    print(f"  learner CPU {s['cpu_s_mean']:.1f} s per run (max {s['cpu_s_max']:.1f}): "
          f"{ok[s['cpu_s_max'] <= GOAL_CPU]}")
    print("  references: " + ", ".join(f"{k} {v}" for k, v in REFERENCES.items()))


if __name__ == "__main__":
    raise SystemExit(main())
