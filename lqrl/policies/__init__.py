"""Policies: one :class:`Policy` type per kind, and the monotonicity constraints.

* :class:`GreedyQPolicy` -- greedy in a linear Q-function (Algorithm 1);
* :class:`MonotoneRBFPolicy` -- an explicit RBF policy, saturated (Algorithm 2);
* :class:`LQRPlusRBFPolicy` -- an LQR gain plus a learned monotone RBF correction;
* :class:`TabulatedPolicy` -- inputs on a grid, interpolated (the DP reference's).
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    "CompiledPolicy": "lqrl.policies.base",
    "PolicyPieces": "lqrl.policies.pieces",
    "Policy": "lqrl.policies.base",
    "RBFPolicy": "lqrl.policies.base",
    "nearest_action": "lqrl.policies.base",
    "registered_kinds": "lqrl.policies.base",
    "check_delta": "lqrl.policies.constraints",
    "check_periodic_monotonicity": "lqrl.policies.constraints",
    "constraint_count": "lqrl.policies.constraints",
    "monotonicity_constraints": "lqrl.policies.constraints",
    "region_mask": "lqrl.policies.constraints",
    "load_policy": "lqrl.policies.files",
    "save_policy": "lqrl.policies.files",
    "GreedyQPolicy": "lqrl.policies.greedy",
    "LQRPlusRBFPolicy": "lqrl.policies.lqr_plus",
    "MonotoneRBFPolicy": "lqrl.policies.monotone",
    "TabulatedPolicy": "lqrl.policies.tabulated",
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
