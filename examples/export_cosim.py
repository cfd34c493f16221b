"""
From a learned policy to a controller: C code, an FMU, a closed-loop check
==========================================================================

A learning run is written as ``lqrl train`` writes it (``curve.csv``,
``policy.npz``, ``run.json``); its policy is exported as dependency-free C99
and as an FMI 2.0 controller FMU; a small ``main.c`` is compiled against the C
code and its output compared with the policy in Python; and the controller
FMU is co-simulated in closed loop with the linear plant, which reproduces
``lqrl.rollout`` of the policy. The same steps on the command line::

    lqrl train --duration 30 --out run
    lqrl export run --format c --out controller       # controller/lqrl_policy.{c,h}
    lqrl export run --format fmu --out controller.fmu
    cc -std=c99 -O2 -o main main.c controller/lqrl_policy.c -Icontroller -lm
    lqrl cosim --controller controller.fmu --plant linear --x0=-3.14159,0 \\
               --duration 1.5 --out cosim

The run is 30 s of simulated time; a 600-s run's policy exports the same way
(the export's size depends only on the RBF grid). See :doc:`/export`.

Usage::

    python examples/export_cosim.py
"""

import shutil
import subprocess
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lqrl
from lqrl.export import export_policy
from lqrl.export.cosim import cosimulate
from lqrl.training import TrainConfig, run_experiment, write_run

work = Path(tempfile.mkdtemp(prefix="lqrl-export-example-"))

# %%
# Learn and write the run's files.
problem = lqrl.dc_motor_problem()
run = write_run(run_experiment(TrainConfig(duration=30.0, seed=0), problem), work / "run")
print(sorted(p.name for p in run.iterdir()))
policy = lqrl.load_policy(run / "policy.npz")

# %%
# Export as C and as a controller FMU (``lqrl export``).
c_files = export_policy(policy, "c", work / "controller", problem="dc_motor")
fmu_files = export_policy(policy, "fmu", work / "controller.fmu", problem="dc_motor")
print([p.name for p in c_files], [p.name for p in fmu_files])

# %%
# A complete ``main.c``: evaluate the controller at three states and print u.
MAIN_C = r"""
#include <stdio.h>
#include "lqrl_policy.h"

int main(void) {
    const double states[3][LQRL_NSTATES] = {{-3.14159, 0.0}, {0.5, -2.0}, {0.0, 10.0}};
    double u[LQRL_NINPUTS];
    for (int i = 0; i < 3; ++i) {
        lqrl_policy(states[i], u);
        printf("%.17g\n", u[0]);
    }
    return 0;
}
"""
(work / "main.c").write_text(MAIN_C)
compiler = shutil.which("cc") or shutil.which("gcc")
command = [compiler, "-std=c99", "-O2", "-o", str(work / "main"), str(work / "main.c"),
           str(work / "controller" / "lqrl_policy.c"), f"-I{work / 'controller'}", "-lm"]
print("compile:", " ".join(command).replace(f"{work}/", ""))
subprocess.run(command, check=True)
from_c = np.array(subprocess.run([str(work / "main")], check=True, capture_output=True,
                                 text=True).stdout.split(), dtype=float)
in_python = policy(np.array([[-3.14159, 0.0], [0.5, -2.0], [0.0, 10.0]]))[:, 0]
print("C:", from_c, " Python:", in_python, " largest difference:",
      np.abs(from_c - in_python).max())

# %%
# Close the loop: the controller FMU with the linear plant, against lqrl.rollout.
x0 = [-np.pi, 0.0]
trajectory = cosimulate(work / "controller.fmu", "linear", problem, x0=x0, duration=1.5)
reference = lqrl.rollout(problem, policy, x0=x0, duration=1.5)
print("largest state difference, co-simulation vs rollout:",
      np.abs(trajectory["x"] - reference["x"]).max())

fig, axes = plt.subplots(3, 1, figsize=(6.4, 6.0), sharex=True)
for i, name in enumerate(trajectory["state_names"]):
    axes[i].plot(trajectory["t"], trajectory["x"][:, i])
    axes[i].set_ylabel(name)
axes[2].step(trajectory["t"][:-1], trajectory["u"][:, 0], where="post")
axes[2].set_ylabel(trajectory["input_names"][0])
axes[2].set_xlabel("time [s]")
for ax in axes:
    ax.grid(alpha=0.3)
fig.suptitle("controller FMU in closed loop with the linear DC motor")
fig.tight_layout()

shutil.rmtree(work)
