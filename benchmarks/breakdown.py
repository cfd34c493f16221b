"""Where the wall time of one warm learning run goes, part by part.

Usage::

    python benchmarks/breakdown.py {monotone,online} [--duration 600] [--seed 0]
                                   [--out FILE.json]

Unlike ``profile_run.py`` (cProfile, which slows every Python call), this
wraps a few of lqrl's methods with wall-clock timers, for this process only,
and runs a single warm run: one 1.5-s run first loads the compiled loop. The
parts are the LSTD-Q solve and accumulation, the policy improvement with its
QP solver calls, the active-set shortcut, the Q-values at the samples, and
the compiled (or Python) steps. Parts nest (``improvement`` contains
``qp solver``); ``rest`` is the run's wall time minus the top-level parts.
Threads are pinned to 1 as in ``benchmarks/run.py``. Prints a table and
writes JSON if ``--out`` is given.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections import Counter
from typing import Any

from measure import pin_threads, warm_up, write_json

#: (module, class, method, label, top-level part)
PARTS = [
    ("lqrl.learning.lstdq", "LSTDQ", "solve", "LSTD-Q solve", True),
    ("lqrl.learning.loop", "_OnlineLearner", "_accumulate", "LSTD-Q accumulation", True),
    ("lqrl.learning.lstdq", "LSTDQ", "add", "  LSTDQ.add", False),
    ("lqrl.learning.algorithms", None, "_improved", "policy improvement", True),
    ("lqrl.learning.qp_casadi", "CasadiBackend", "solve", "  qp solver calls", False),
    ("lqrl.learning.active_set", "ActiveSetShortcut", "solve", "  shortcut solves", False),
    ("lqrl.learning.active_set", "ActiveSetShortcut", "remember", "  new active sets", False),
    ("lqrl.learning.basis", "StateActionBasis", "q_values", "  Q-values at the samples", False),
    ("lqrl.learning.stepping", "CompiledSteps", "__call__", "steps (compiled)", True),
    ("lqrl.learning.stepping", "PythonSteps", "__call__", "steps (Python)", True),
]


def _wrap(owner: Any, name: str, label: str, totals: Counter, calls: Counter) -> None:
    original = getattr(owner, name)

    @functools.wraps(original)
    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[label] += time.perf_counter() - t0
            calls[label] += 1

    setattr(owner, name, timed)


def breakdown(algorithm: str, duration: float, seed: int) -> dict[str, Any]:
    """Time the parts of one warm ``learn(duration, seed)``."""
    import importlib

    from lqrl import MonotoneOnlineLSPI, OnlineLSPI, dc_motor_problem

    cls = {"monotone": MonotoneOnlineLSPI, "online": OnlineLSPI}[algorithm]
    problem = dc_motor_problem()
    warm_up(cls, problem, seed)
    totals: Counter = Counter()
    calls: Counter = Counter()
    for module, cls_name, method, label, _ in PARTS:
        owner = cls if cls_name is None else getattr(importlib.import_module(module), cls_name)
        _wrap(owner, method, label, totals, calls)
    result = cls(problem).learn(duration, seed=seed)
    top = sum(totals[label] for *_, label, is_top in PARTS if is_top)
    parts = {label: {"s": totals[label], "calls": calls[label]}
             for *_, label, _ in PARTS if calls[label]}
    parts["rest"] = {"s": result.wall_time_s - top, "calls": None}
    return {"algorithm": algorithm, "duration_s": duration, "seed": seed,
            "wall_time_s": result.wall_time_s, "parts": parts}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algorithm", choices=["monotone", "online"])
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if not pin_threads():
        print("warning: numpy was imported before the threads were pinned", file=sys.stderr)
    data = breakdown(args.algorithm, args.duration, args.seed)
    print(f"{args.algorithm}, {args.duration:g} s, seed {args.seed}: "
          f"wall {data['wall_time_s']:.3f} s (with timers)")
    for label, part in data["parts"].items():
        n = "" if part["calls"] is None else f"{part['calls']:>7d} calls"
        print(f"  {label:28s} {part['s']:7.3f} s {n}")
    if args.out:
        write_json(args.out, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
