"""Policies: greedy in a Q-function, or an explicit monotone RBF policy."""

from lqrl.policies.legacy import (
    GreedyQPolicy,
    MonotoneRBFPolicy,
    Policy,
    constraint_count,
    load_policy,
    monotonicity_constraints,
    nearest_action,
    region_mask,
    save_policy,
)

__all__ = ["GreedyQPolicy", "MonotoneRBFPolicy", "Policy", "constraint_count", "load_policy",
           "monotonicity_constraints", "nearest_action", "region_mask", "save_policy"]
