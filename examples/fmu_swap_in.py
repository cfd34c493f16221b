"""
An FMU in place of the linear model, scored on the model and on the plant
=========================================================================

Learning runs on an FMU, while the prior knowledge comes from the problem's
linear model: δ_mon from its discounted LQR gain, the discrete actions, the
reward and the score states. Every snapshot is scored twice: on the model and
on the FMU plant it was learned on.

The FMU is the DC motor of ``models/dc_motor``, compiled here with lqrl's own
builder (the machine's C compiler and CMake), as on the command line::

    lqrl fmu build --out dc_motor.fmu

Its parameters are set through the plant spec: here the rotor inertia is
doubled (``J=6.48e-5``), a heavier load than the model knows, so the two
scores differ. Your own FMU with other variable names takes a whole spec
(``--spec``, see :doc:`/fmu`), e.g.
``fmu:motor.fmu?inputs=voltage&states=theta,omega&hidden=&start=theta0,omega0``.

The run here is 30 s of simulated time. On the unchanged FMU a 600-s run
scores like the model (the FMU and the model agree to the integrator's
accuracy); with Coulomb friction (``benchmarks/friction_fmu.json``, 600 s,
seed 0) the learned policy scores −228.6 on the plant against −227.2 for the
model's saturated LQR.

Usage::

    python examples/fmu_swap_in.py [--fmu FILE | --spec SPEC] [--duration 600]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import lqrl
from lqrl.plants.fmu_build import build_fmu
from lqrl.plants.spec import make_plant
from lqrl.training import TrainConfig, run_experiment

parser = argparse.ArgumentParser(description="Learn on an FMU instead of the linear model.")
parser.add_argument("--fmu", type=Path, default=None,
                    help="an existing FMU (default: build the DC motor FMU in a temporary folder)")
parser.add_argument("--spec", default=None,
                    help="a whole plant spec 'fmu:PATH?...' (docs/fmu.md); overrides --fmu, "
                    "--interface and --inertia")
parser.add_argument("--interface", choices=("auto", "cs", "me"), default="auto",
                    help="co-simulation or model exchange (default auto: co-simulation)")
parser.add_argument("--inertia", type=float, default=6.48e-5,
                    help="the FMU's rotor inertia J in kg m^2 (the model's: 3.24e-5)")
parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

# %%
# Build the FMU (unless one is given) and make the plant spec.
folder = Path(tempfile.mkdtemp(prefix="lqrl-fmu-example-"))
fmu = args.fmu if args.fmu is not None else build_fmu(folder / "dc_motor.fmu")
spec = args.spec or f"fmu:{fmu}?interface={args.interface}&J={args.inertia:g}"
print("plant spec:", spec)

# %%
# Learn on the FMU; score every snapshot on the model and on the plant.
problem = lqrl.dc_motor_problem()
design = lqrl.discounted_lqr(problem)
config = TrainConfig(duration=args.duration, seed=args.seed, plant=spec, score_on="both")
with make_plant(spec, problem) as plant:
    result = run_experiment(config, problem, plant)
    lqr = lambda x: design.policy(x, problem)  # noqa: E731
    lqr_model, lqr_plant = lqrl.score(problem, lqr), lqrl.score(problem, lqr, plant=plant)
    print(f"learned on {plant.path.name} ({plant.interface}, FMI {plant.fmi_version}) "
          f"for {args.duration:g} s, wall {result.learning.wall_time_s:.1f} s")
print(f"learned policy: model {result.scores[-1]:.1f}, plant {result.scores_plant[-1]:.1f}")
print(f"saturated LQR of the model: model {lqr_model:.1f}, plant {lqr_plant:.1f}")

# %%
# The two learning curves, with the LQR's scores as references.
fig, ax = plt.subplots(figsize=(6.4, 4.0))
ax.plot(result.times, result.scores, marker=".", label="learned, on the model")
ax.plot(result.times, result.scores_plant, marker=".", label="learned, on the FMU plant")
ax.axhline(lqr_model, color="k", linestyle="--", label="saturated LQR, on the model")
ax.axhline(lqr_plant, color="k", linestyle=":", label="saturated LQR, on the FMU plant")
ax.set_ylim(min(lqr_model, lqr_plant) - 40, max(lqr_model, lqr_plant) + 10)
ax.set_xlabel("simulated time [s]")
ax.set_ylabel("score")
ax.legend(loc="lower right")
ax.grid(alpha=0.3)
fig.tight_layout()

shutil.rmtree(folder)
