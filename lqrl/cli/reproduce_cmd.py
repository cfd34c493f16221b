"""``lqrl reproduce``: the paper's Section IV end to end (20 runs × 2 algorithms, or the
learner variants chosen with ``--variants``)."""

from __future__ import annotations

import argparse
import sys

from lqrl.cli.options import add_config_options, config_from_args
from lqrl.learning.config import LSPIConfig
from lqrl.problems.registry import DEFAULT_PROBLEM, get_entry, problem_names
from lqrl.reproduction.config import DEFAULT_VARIANTS, MAX_RUNS, VARIANTS


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "reproduce", help="the paper's experiment: both algorithms, many runs, figures, report",
        description="Run online LSPI with monotone policies and the original online LSPI "
        "(or the --variants chosen) "
        "--runs times each (independent seeds from numpy SeedSequence(seed)), on a local "
        "process pool or a Dask cluster, and write curves.csv, summary.json, fig1, fig2 and "
        "report.md into --out. Every finished run is saved at once in OUT/runs/, so "
        "--resume continues an interrupted reproduction.")
    p.add_argument("--runs", type=int, default=20,
                   help=f"independent runs per variant (default 20, at most {MAX_RUNS})")
    p.add_argument("--variants", default=",".join(DEFAULT_VARIANTS), metavar="LIST",
                   help="comma-separated learner variants to run, from "
                   f"{', '.join(VARIANTS)}; always run and reported in that order "
                   "(monotone: Algorithm 2, online: Algorithm 1, monotone-lqr-init: "
                   "Algorithm 2 seeded with the saturated LQR policy; default "
                   f"{','.join(DEFAULT_VARIANTS)})")
    p.add_argument("--duration", type=float, default=600.0,
                   help="simulated learning time per run in seconds (default 600)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per CPU core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://HOST:8786 "
                   '(needs pip install "lqrl[dask]")')
    p.add_argument("--scheduler-timeout", type=float, default=5.0, metavar="SECONDS",
                   help="seconds to wait for the Dask scheduler (default 5)")
    p.add_argument("--worker-timeout", type=float, default=60.0, metavar="SECONDS",
                   help="seconds to wait for the Dask cluster to have a worker, with progress "
                   "on stderr (default 60)")
    p.add_argument("--plant", default="problem",
                   help="system to learn on: 'problem' (default: the problem's own plant), "
                   "'linear' (its linear model) or 'fmu:PATH'")
    p.add_argument("--problem", choices=problem_names(), default=DEFAULT_PROBLEM,
                   help=f"benchmark problem (default {DEFAULT_PROBLEM}); its recommended "
                   "learner settings are the base of the options below")
    p.add_argument("--out", default="results", help="output directory (default results/)")
    p.add_argument("--resume", action="store_true",
                   help="keep the runs already in --out and compute only the missing ones")
    p.add_argument("--tensorboard", default=None, metavar="DIR",
                   help="also write each run as TensorBoard scalars into DIR/VARIANT/run-NNN: "
                   "while it goes on on the local workers, when it ends with --scheduler "
                   "(needs pip install \"lqrl[tensorboard]\")")
    add_config_options(p, LSPIConfig, exclude=("init",),
                       title="learner settings (default: the problem's recommended ones, the "
                       "paper's for the DC motor)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl reproduce``."""
    from lqrl.reproduction import ReproduceConfig, reproduce

    lspi = config_from_args(get_entry(args.problem).recommended_config(), args)
    config = ReproduceConfig(runs=args.runs, duration=args.duration, seed=args.seed,
                             plant=args.plant, variants=args.variants, problem=args.problem,
                             lspi=lspi)
    result = reproduce(config, args.out, workers=args.workers, scheduler=args.scheduler,
                       scheduler_timeout=args.scheduler_timeout,
                       worker_timeout=args.worker_timeout, resume=args.resume,
                       tensorboard=args.tensorboard)
    s = result.summary
    for alg, entry in s["algorithms"].items():
        f = entry["final_score"]
        ci = "" if f["ci95_low"] is None else f" [{f['ci95_low']:.2f}, {f['ci95_high']:.2f}]"
        print(f"{alg}: final score {f['mean']:.2f}{ci}, within 1 % of it from "
              f"{entry['time_to_within_1pct_s']['mean_curve']:g} s, "
              f"wall {entry['wall_time_s']['mean']:.1f} s per run")
    print(f"saturated LQR: {s['reference']['saturated_lqr_score']:.2f}; total wall time "
          f"{s['total_wall_time_s']:.1f} s ({result.computed} runs computed, {result.loaded} "
          "loaded)")
    print(f"wrote {', '.join(p.name for p in result.files)} into {result.out}", file=sys.stderr)
    return 0
