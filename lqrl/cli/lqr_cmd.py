"""``lqrl lqr``: a benchmark problem's model (the DC motor by default), its discounted LQR
gain and δ_mon."""

from __future__ import annotations

import argparse
import json

import numpy as np

from lqrl.problems.registry import DEFAULT_PROBLEM, get_entry, problem_names


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("lqr", help="print A, B, dt, gamma, the discounted LQR gain L and delta_mon",
                       description="Discounted LQR of a benchmark problem, the DC motor by "
                       "default (python-control dlqr on sqrt(gamma) A, sqrt(gamma) B), in the "
                       "paper's convention u = L^T x.")
    p.add_argument("--problem", choices=problem_names(), default=DEFAULT_PROBLEM,
                   help=f"benchmark problem (default {DEFAULT_PROBLEM}; see docs/problems.md)")
    p.add_argument("--gamma", type=float, default=None,
                   help="discount factor in [0, 1) (default: the problem's, 0.95)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with keys A, B, dt, gamma, L, delta_mon")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl lqr``."""
    from lqrl.control.lqr import discounted_lqr

    entry = get_entry(args.problem)
    problem = entry.problem()
    design = discounted_lqr(problem, args.gamma)
    data = {
        "A": problem.A.tolist(),
        "B": problem.B.tolist(),
        "dt": problem.dt,
        "gamma": design.gamma,
        "L": design.L.tolist(),
        "delta_mon": design.delta_mon.tolist(),
    }
    if args.json:
        print(json.dumps(data))
        return 0
    with np.printoptions(precision=6, suppress=True):
        print(f"{entry.title}, dt = {problem.dt} s, gamma = {design.gamma}")
        print(f"A =\n{problem.A}")
        print(f"B =\n{problem.B}")
        print(f"L (one row per input: u = L @ x; for one input the paper's u = L^T x) = "
              f"{design.L}")
        print(f"closed-loop eigenvalues of A - B K = A + B L = {design.closed_loop_eigenvalues}")
        print(f"delta_mon = {design.delta_mon}")
    return 0
