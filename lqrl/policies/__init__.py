"""Policies: one :class:`Policy` type per kind, and the monotonicity constraints.

* :class:`GreedyQPolicy` -- greedy in a linear Q-function (Algorithm 1);
* :class:`MonotoneRBFPolicy` -- an explicit RBF policy, saturated (Algorithm 2);
* :class:`LQRPlusRBFPolicy` -- an LQR gain plus a learned monotone RBF correction;
* :class:`TabulatedPolicy` -- inputs on a grid, interpolated (the DP reference's).
"""

from lqrl.policies.base import CompiledPolicy, Policy, RBFPolicy, nearest_action
from lqrl.policies.constraints import (
    check_delta,
    constraint_count,
    monotonicity_constraints,
    region_mask,
)
from lqrl.policies.files import load_policy, save_policy
from lqrl.policies.greedy import GreedyQPolicy
from lqrl.policies.lqr_plus import LQRPlusRBFPolicy
from lqrl.policies.monotone import MonotoneRBFPolicy
from lqrl.policies.tabulated import TabulatedPolicy

__all__ = ["CompiledPolicy", "GreedyQPolicy", "LQRPlusRBFPolicy", "MonotoneRBFPolicy", "Policy",
           "RBFPolicy", "TabulatedPolicy", "check_delta", "constraint_count", "load_policy",
           "monotonicity_constraints", "nearest_action", "region_mask", "save_policy"]
