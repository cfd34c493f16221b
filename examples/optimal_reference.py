"""
The optimal-control reference: how much better than the LQR is possible
========================================================================

Before learning, ask how much there is to learn. :func:`lqrl.optimal` solves
the problem's discounted return by value iteration on a grid over the state
box (exact enough for 2-3 states to be the gold standard there) and scores
its policy beside ``u ≡ 0`` and the saturated LQR: the difference to the LQR
is the **headroom** a learner has. The same solve on the grid of half the
resolution is the convergence check (see :doc:`/beyond-lqr`).

The grids here are small so that the gallery stays fast: 51 × 51 nodes and
11 input levels for the paper's DC motor, 101 × 101 and 21 levels for the
pendulum swing-up. On the default grid (301 × 301, 41 levels; a few CPU
seconds each, ``benchmarks/optimal.json``) the DC motor's DP scores −226.79
(tabulated policy −226.78) against the saturated LQR's −226.78: no headroom,
the saturated LQR is optimal on that linear model. The pendulum's DP scores
−1415.01 (tabulated −1414.89) against −1543.97, a headroom of +128.96
(+8.35 %), and swings the pendulum up, which its LQR does not
(``benchmarks/beyond_lqr.json``). The command line does the same:
``lqrl optimal --problem pendulum_swingup --out dp``.

Usage::

    python examples/optimal_reference.py
"""

import matplotlib.pyplot as plt
import numpy as np

import lqrl
from lqrl.dp.figure import solution_figure

# %%
# The paper's DC motor: the DP, the saturated LQR and u ≡ 0 on the same score
# states (the paper's 45), with the half grid as the convergence check.
motor = lqrl.optimal("dc_motor", grid=51, levels=11)
print(motor.report.table())
print(f"transition table {motor.table_bytes / 2**20:.1f} MiB; {motor.iterations} backups, "
      f"{motor.evaluation_sweeps} evaluation sweeps, residual {motor.residual:.1e}")

# %%
# On a grid this coarse the DP scores a little below the saturated LQR: that
# is the grid's error (the half grid's change shows its size), not headroom.
#
# The value and the DP policy over the state box. The policy is the saturated
# LQR's picture: full voltage against the motion far from the origin, a linear
# band through it.
fig = plt.figure(solution_figure(motor, state_labels=["angle [rad]", "speed [rad/s]"],
                                 input_label="voltage [V]"))

# %%
# The nonlinear pendulum swing-up: here the LQR of the upright linearisation
# is far from optimal, and the DP shows by how much.
problem = lqrl.get_problem("pendulum_swingup")
pendulum = lqrl.optimal(problem, grid=101, levels=21)     # on its nonlinear plant
print(pendulum.report.table())
down = np.array([-np.pi, 0.0])                            # hanging down at rest
for name, policy in (("saturated LQR", lambda x: lqrl.discounted_lqr(problem).policy(x, problem)),
                     ("DP policy", pendulum.policy)):
    up = lqrl.evaluation.holds_equilibrium(problem, policy, down, states=[0])
    print(f"{name} from hanging down: {'swings up' if up else 'does not swing up'}")

# %%
# The swing-up policy: bang-bang with switching curves that cross the box.
fig = plt.figure(solution_figure(pendulum, state_labels=["angle [rad]", "speed [rad/s]"],
                                 input_label="voltage [V]"))
