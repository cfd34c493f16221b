"""Policies: one :class:`Policy` type per kind, and the monotonicity constraints.

* :class:`GreedyQPolicy` -- greedy in a linear Q-function (Algorithm 1);
* :class:`MonotoneRBFPolicy` -- an explicit RBF policy, saturated (Algorithm 2);
* :class:`LQRPlusRBFPolicy` -- an LQR gain plus a learned monotone RBF correction.
"""

from lqrl.policies.base import CompiledPolicy, Policy, RBFPolicy, nearest_action
from lqrl.policies.constraints import (
    check_delta,
    check_periodic_monotonicity,
    constraint_count,
    monotonicity_constraints,
    region_mask,
)
from lqrl.policies.files import load_policy, save_policy
from lqrl.policies.greedy import GreedyQPolicy
from lqrl.policies.lqr_plus import LQRPlusRBFPolicy
from lqrl.policies.monotone import MonotoneRBFPolicy

__all__ = ["CompiledPolicy", "GreedyQPolicy", "LQRPlusRBFPolicy", "MonotoneRBFPolicy", "Policy",
           "RBFPolicy", "check_delta", "check_periodic_monotonicity", "constraint_count",
           "load_policy", "monotonicity_constraints", "nearest_action", "region_mask",
           "save_policy"]
