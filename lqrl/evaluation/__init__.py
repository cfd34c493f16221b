"""Evaluation of policies: discounted-return scores, learning curves, rollouts,
the equilibrium check of a rollout and the figures made from them."""

from lqrl.evaluation.scoring import discounted_returns, horizon, learning_curve, rollout, score
from lqrl.evaluation.settling import distance_to_equilibrium, holds_equilibrium

__all__ = ["discounted_returns", "distance_to_equilibrium", "holds_equilibrium", "horizon",
           "learning_curve", "rollout", "score"]
