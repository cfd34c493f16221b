"""
Your own linear plant: a mass on a spring with a force input
=============================================================

Any discrete-time ``control.StateSpace`` becomes a :class:`lqrl.Problem`: the
model, the quadratic reward, the discount factor, the state and input boxes
and the discrete actions of the Q-function. ``LSPIConfig.for_problem`` derives
the learner's settings from it (RBF grid, trial length, exploration schedule,
improvement samples, policy kind; the rules are in :doc:`/problems`).

The plant here is a 1-kg cart on a spring (k = 4 N/m, damping 0.4 N·s/m),
pushed by a force of at most 2 N, sampled at 50 ms; the task is to bring it
to rest from anywhere in its box. The run is 60 s of simulated time, while the
derived exploration reaches ε = 0.1 only at 200 s (printed below). The same
script run for 400 s (seed 0) ends at a score of −86.08, 2 % below the
saturated LQR's −84.39 (and far above u = 0's −122.55): on a linear model the
saturated LQR is near-optimal, and learning gets close to it from zero
knowledge of the model.

Usage::

    python examples/own_linear_plant.py
"""

import control
import matplotlib.pyplot as plt
import numpy as np

import lqrl

# %%
# The model: continuous physics, discretised with a zero-order hold.
m, k, c, dt = 1.0, 4.0, 0.4, 0.05
continuous = control.ss([[0.0, 1.0], [-k / m, -c / m]], [[0.0], [1.0 / m]],
                        np.eye(2), np.zeros((2, 1)),
                        states=["position", "velocity"], inputs=["force"])
system = control.c2d(continuous, dt)

problem = lqrl.Problem(
    system=system,
    Q=np.diag([10.0, 1.0]), R=[[0.1]], gamma=0.95,
    state_low=[-1.0, -3.0], state_high=[1.0, 3.0],     # m, m/s: the plant saturates here
    input_low=[-2.0], input_high=[2.0],                 # N
    actions=[[-2.0], [0.0], [2.0]],                     # what the Q-function knows
    name="spring_cart",
)

# %%
# The discounted LQR gain gives the monotonicity directions.
design = lqrl.discounted_lqr(problem)
print("L =", np.round(design.L, 3), " delta_mon =", design.delta_mon)
config = lqrl.LSPIConfig.for_problem(problem)
print(f"derived settings: grid {config.sizes}, trials of {config.trial_length:g} s, "
      f"epsilon reaches {config.epsilon_final} at {config.epsilon_final_time:g} s, "
      f"policy {config.policy!r}")

# %%
# Learn for 60 s with monotone policies and score every snapshot.
result = lqrl.MonotoneOnlineLSPI(problem, config).learn(duration=60.0, seed=0)
times, scores = lqrl.learning_curve(problem, result)
lqr_score = lqrl.score(problem, lambda x: design.policy(x, problem))
zero_score = lqrl.score(problem, lambda x: np.zeros((len(x), 1)))
print(f"final score {scores[-1]:.3f}; saturated LQR {lqr_score:.3f}; u = 0 {zero_score:.3f}")

fig, ax = plt.subplots(figsize=(6.4, 4.0))
ax.plot(times, scores, marker=".", label="monotone online LSPI")
ax.axhline(lqr_score, color="k", linestyle="--", label="saturated LQR")
ax.axhline(zero_score, color="k", linestyle=":", label="u = 0")
ax.set_xlabel("simulated time [s]")
ax.set_ylabel("score")
ax.legend(loc="lower right")
ax.grid(alpha=0.3)
fig.tight_layout()

# %%
# The learned policy and the LQR from one initial state.
x0 = [0.8, 0.0]
fig, ax = plt.subplots(figsize=(6.4, 3.2))
for name, policy in {"learned": result.policy(),
                     "saturated LQR": lambda x: design.policy(x, problem)}.items():
    trajectory = lqrl.rollout(problem, policy, x0=x0, duration=5.0)
    ax.plot(np.arange(len(trajectory["x"])) * dt, trajectory["x"][:, 0], label=name)
ax.set_xlabel("time [s]")
ax.set_ylabel("position [m]")
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
