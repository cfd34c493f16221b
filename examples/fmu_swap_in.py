"""Learn on an FMU instead of the linear model: the whole path in a few lines.

The DC motor FMU is compiled from ``models/dc_motor`` (or pass ``--fmu`` with an
FMU of your own that has the same variable names), learning runs on it, and the
prior knowledge δ_mon, the actions and the score come from the problem's linear
model. Run ``python examples/fmu_swap_in.py --help`` for the options.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import lqrl
from lqrl.plants.fmu import FMUPlant
from lqrl.plants.fmu_build import build_fmu
from lqrl.training import TrainConfig, run_experiment


def learn_on_fmu(fmu: Path, duration: float, seed: int, inductance: bool) -> None:
    """One monotone learning run on ``fmu``; prints the score against the LQR's."""
    problem = lqrl.dc_motor_problem()  # δ_mon, actions, reward and score: the linear model
    with FMUPlant.for_problem(fmu, problem,
                              parameters={"use_inductance": inductance}) as plant:
        result = run_experiment(TrainConfig(duration=duration, seed=seed), problem, plant)
    design = lqrl.discounted_lqr(problem)
    lqr_score = lqrl.score(problem, lambda x: design.policy(x, problem))
    print(f"learned on {fmu.name} (use_inductance={inductance}) for {duration:g} s: "
          f"score {result.scores[-1]:.1f} (saturated LQR {lqr_score:.1f}), "
          f"wall {result.learning.wall_time_s:.1f} s")


def main() -> None:
    """Parse the options, build the FMU if none is given, learn."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path, default=None,
                        help="an existing FMU (default: build the DC motor FMU in a temp dir)")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--inductance", action="store_true",
                        help="use the third-order motor model (armature inductance)")
    args = parser.parse_args()
    if args.fmu is not None:
        learn_on_fmu(args.fmu, args.duration, args.seed, args.inductance)
        return
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu(Path(tmp) / "dc_motor.fmu")
        learn_on_fmu(fmu, args.duration, args.seed, args.inductance)


if __name__ == "__main__":
    main()
