"""LQR-seeded initial policies: use the LQR design for more than its signs.

With ``LSPIConfig(init="lqr")`` a learner starts from the saturated discounted
LQR policy instead of a policy that knows nothing:

- the **policy side** (Algorithm 2): ``ϑ_0`` is the monotone least-squares fit
  (eq. 12, under the same constraints) of ``sat(L x)`` at the improvement
  samples; Algorithm 1 has no explicit policy, its initial policy is the greedy
  policy of the initial ``θ`` below;
- the **Q-function side**: ``θ_LQR`` is the least-squares fit, per discrete
  action, of the Q-function of the saturated LQR policy,
  ``Q(x, a) = ρ(x, a) + γ V(sat(A x + B a))``, with ``V`` the policy's
  return from the problem's model (truncated like the score). It enters LSTD-Q
  as a prior: ``Γ_0 = (δ + λ) I`` and ``z_0 = λ θ_LQR``, so the first solves
  return ``θ ≈ θ_LQR`` and data take over as they accumulate (``λ`` is
  ``init_weight``).

Without the Q-side prior the first improvement, made from ``K_θ + 1``
transitions, throws the good initial policy away: measured on the DC motor
(3 seeds), the score fell from −227 to as low as −260 within 10 s with ``λ = 0``
and stayed within −227.5 with ``λ = 1``.
"""

from __future__ import annotations

import numpy as np

from lqrl.control.lqr import LQRDesign
from lqrl.learning.basis import RBFGrid
from lqrl.problems.problem import Problem
from lqrl.problems.returns import discounted_returns, horizon

__all__ = ["lqr_q_parameters"]


def lqr_q_parameters(problem: Problem, design: LQRDesign, grid: RBFGrid, samples: np.ndarray,
                     tol: float = 0.1) -> np.ndarray:
    """Least-squares ``θ_LQR`` (shape ``(n_actions, N)``) of the saturated LQR policy's
    Q-function at ``samples``.

    ``V`` is the discounted return of ``sat(L x)`` over the score's horizon
    (truncation error at most ``tol``).
    """
    phi = grid(samples)
    steps = horizon(problem, tol)

    def act(x: np.ndarray) -> np.ndarray:
        return design.policy(x, problem)

    q = np.empty((samples.shape[0], problem.n_actions))
    for j, a in enumerate(problem.actions):
        u = np.broadcast_to(a, (samples.shape[0], problem.ninputs))
        x_next = problem.saturate_state(samples @ problem.A.T + u @ problem.B.T)
        q[:, j] = problem.reward(samples, u) + problem.gamma * discounted_returns(
            problem, x_next, act, steps)
    return np.linalg.lstsq(phi, q, rcond=None)[0].T
