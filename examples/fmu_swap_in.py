"""Learn on an FMU instead of the linear model: the whole path in a few lines.

The DC motor FMU is compiled from ``models/dc_motor`` (or pass ``--fmu`` with an
FMU of your own that has the same variable names, or ``--spec`` with a whole
plant spec such as
``fmu:motor.fmu?inputs=voltage&states=theta,omega&hidden=&start=theta0,omega0``),
learning runs on it through its co-simulation or its model-exchange interface,
and the prior knowledge δ_mon, the actions and the score come from the
problem's linear model. Run ``python examples/fmu_swap_in.py --help`` for the
options.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import lqrl
from lqrl.plants.fmu_build import build_fmu
from lqrl.plants.spec import make_plant
from lqrl.training import TrainConfig, run_experiment


def learn_on_fmu(spec: str, duration: float, seed: int) -> None:
    """One monotone learning run on the plant ``spec``; prints the score against the LQR's."""
    problem = lqrl.dc_motor_problem()  # δ_mon, actions, reward and score: the linear model
    with make_plant(spec, problem) as plant:
        result = run_experiment(TrainConfig(duration=duration, seed=seed), problem, plant)
        where = f"{plant.path.name} ({plant.interface}, FMI {plant.fmi_version})"
    design = lqrl.discounted_lqr(problem)
    lqr_score = lqrl.score(problem, lambda x: design.policy(x, problem))
    print(f"learned on {where} for {duration:g} s: score {result.scores[-1]:.1f} "
          f"(saturated LQR {lqr_score:.1f}), wall {result.learning.wall_time_s:.1f} s")


def main() -> None:
    """Parse the options, build the FMU if none is given, learn."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path, default=None,
                        help="an existing FMU (default: build the DC motor FMU in a temp dir)")
    parser.add_argument("--spec", default=None,
                        help="a whole plant spec 'fmu:PATH?...' (docs/fmu.md); overrides "
                        "--fmu, --interface and --inductance")
    parser.add_argument("--interface", choices=("auto", "cs", "me"), default="auto",
                        help="co-simulation or model exchange (default auto: co-simulation)")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--inductance", action="store_true",
                        help="use the third-order motor model (armature inductance)")
    args = parser.parse_args()
    options = f"?interface={args.interface}&use_inductance={str(args.inductance).lower()}"
    if args.spec is not None:
        learn_on_fmu(args.spec, args.duration, args.seed)
    elif args.fmu is not None:
        learn_on_fmu(f"fmu:{args.fmu}{options}", args.duration, args.seed)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            fmu = build_fmu(Path(tmp) / "dc_motor.fmu")
            learn_on_fmu(f"fmu:{fmu}{options}", args.duration, args.seed)


if __name__ == "__main__":
    main()
