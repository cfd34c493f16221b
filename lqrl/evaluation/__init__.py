"""Evaluation of policies: discounted-return scores, learning curves, rollouts,
the equilibrium check of a rollout and the figures made from them.

The names are imported at first use (:mod:`lqrl._lazy`).
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    **{name: "lqrl.evaluation.scoring" for name in (
        "discounted_returns", "horizon", "learning_curve", "rollout", "score")},
    **{name: "lqrl.evaluation.settling" for name in (
        "distance_to_equilibrium", "holds_equilibrium")},
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
