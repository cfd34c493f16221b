"""Evaluation of policies: discounted-return scores, learning curves, rollouts
and the figures made from them.

The names are imported at first use (:mod:`lqrl._lazy`).
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {name: "lqrl.evaluation.scoring" for name in (
    "discounted_returns", "horizon", "learning_curve", "rollout", "score")}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
