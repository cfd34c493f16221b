"""
LQR plus a learned correction on an unstable plant: the cart-pole
=================================================================

On an open-loop unstable plant a policy learned from zero leaves the state
box at once. The LQR-plus policy ``h(x) = sat(L x + φᵀ(x) ϑ)`` starts from the
saturated discounted LQR (ϑ = 0 *is* that policy) and learns a monotone RBF
correction ϑ with Algorithm 2, in the directions of the signs of L, so the sum
stays monotone. ``LSPIConfig.for_problem`` chooses this policy
(``policy="lqr+rbf"``) for an open-loop unstable model.

The run here is 30 s of the 4-state cart-pole (``lqrl train --problem
cart_pole``). Over 600 s and 10 seeds (``benchmarks/cart_pole_seeds.json``,
:doc:`/studies`) the learned policies end at a mean score of −10.026
[−10.047, −10.006] against the saturated LQR's −10.002, every seed within 1 %
of it: on the linear model the LQR is optimal except for the saturation, so
the correction has little to gain there. Where the plant differs from the
model, the correction is what can improve on the LQR.

Usage::

    python examples/lqr_plus.py
"""

import matplotlib.pyplot as plt
import numpy as np

import lqrl
from lqrl.problems.cart_pole import cart_pole_problem

# %%
# The problem, its LQR and the derived settings.
problem = cart_pole_problem()
design = lqrl.discounted_lqr(problem)
rho = max(abs(np.linalg.eigvals(problem.A)))
config = lqrl.LSPIConfig.for_problem(problem)
print(f"spectral radius of A: {rho:.4f} (open-loop unstable); policy {config.policy!r}, "
      f"grid {config.sizes}")
print("L =", np.round(design.L, 2), " delta_mon =", design.delta_mon)

# %%
# Learn the correction for 30 s; the first snapshot is the saturated LQR itself.
result = lqrl.MonotoneOnlineLSPI(problem, config).learn(duration=30.0, seed=0)
times, scores = lqrl.learning_curve(problem, result)
lqr_score = lqrl.score(problem, lambda x: design.policy(x, problem))
print(f"saturated LQR {lqr_score:.3f}; snapshot at 0 s {scores[0]:.3f}; "
      f"after {times[-1]:g} s {scores[-1]:.3f} ({result.n_improvements} improvements)")
correction = result.policy().parameters
print(f"largest correction |ϑ| = {np.abs(correction).max():.3f} N")

fig, ax = plt.subplots(figsize=(6.4, 4.0))
ax.plot(times, scores, marker=".", label="LQR + learned correction")
ax.axhline(lqr_score, color="k", linestyle="--", label="saturated LQR")
ax.set_xlabel("simulated time [s]")
ax.set_ylabel("score")
ax.legend(loc="lower right")
ax.grid(alpha=0.3)
fig.tight_layout()
