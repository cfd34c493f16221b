"""Evaluation of policies: discounted-return scores, learning curves, rollouts
and the figures made from them."""

from lqrl.evaluation.scoring import discounted_returns, horizon, learning_curve, rollout, score

__all__ = ["discounted_returns", "horizon", "learning_curve", "rollout", "score"]
