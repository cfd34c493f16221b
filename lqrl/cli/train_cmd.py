"""``lqrl train``: one learning experiment with the paper's settings."""

from __future__ import annotations

import argparse
import sys

from tqdm import tqdm

from lqrl.dc_motor import dc_motor_problem
from lqrl.experiments import ALGORITHMS, TrainConfig, run_experiment, write_run
from lqrl.plants.spec import make_plant


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("train", help="one learning run: writes curve.csv, policy.npz, run.json",
                       description="Learn on the DC motor with online LSPI (online) or online "
                       "LSPI with monotone policies (monotone), then score every 5-s snapshot.")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="monotone")
    p.add_argument("--duration", type=float, default=600.0,
                   help="simulated learning time in seconds (default 600)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default="results/train", help="output directory")
    p.add_argument("--plant", default="linear",
                   help="system to learn on: 'linear' (default) or 'fmu:PATH[?name=value&...]' "
                   "(see docs/fmu.md)")
    p.add_argument("--async", dest="asynchronous", action="store_true",
                   help="improve the policy on a worker thread while the control loop acts")
    p.add_argument("--realtime", action="store_true",
                   help="pace the loop at one step per sampling period of wall clock "
                   "(implies --async); reports deadline misses and the worst step latency")
    p.add_argument("--pace", type=float, default=None,
                   help="like --realtime at PACE x real time (e.g. 10)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl train``."""
    pace = 1.0 if args.realtime and args.pace is None else args.pace
    config = TrainConfig(algorithm=args.algorithm, duration=args.duration, seed=args.seed,
                         asynchronous=args.asynchronous, pace=pace)
    problem = dc_motor_problem()
    plant = make_plant(args.plant, problem)
    bar = tqdm(total=round(config.duration), unit="sim-s", desc=f"train {config.algorithm}",
               disable=None, leave=False)

    def progress(done: int, total: int) -> None:
        bar.update(round(done * problem.dt) - bar.n)

    try:
        result = run_experiment(config, problem, plant, callback=progress)
    finally:
        bar.close()
        plant.close()
    out = write_run(result, args.out)
    lr = result.learning
    msg = (f"{config.algorithm}: final score {result.scores[-1]:.2f} after {config.duration:g} s "
           f"simulated, wall {lr.wall_time_s:.1f} s, {lr.n_improvements} improvements")
    if lr.qp:
        msg += (f"; QP median {lr.qp['median_ms']:.2f} ms, p99 {lr.qp['p99_ms']:.2f} ms, "
                f"max {lr.qp['max_ms']:.2f} ms, failures {lr.qp['failures']}")
    print(msg)
    if lr.timing is not None:
        t = lr.timing.to_dict()
        print(f"asynchronous: {t['improvements_published']} improvements published, lag median "
              f"{t['lag_steps_median']:g} steps (max {t['lag_steps_max']}); deadline misses "
              f"{t['deadline_misses']}, worst step latency {t['worst_step_latency_ms']:.2f} ms")
    print(f"wrote {out}/curve.csv, policy.npz, run.json", file=sys.stderr)
    return 0
