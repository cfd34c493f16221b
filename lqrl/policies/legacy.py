"""Transitional re-exports; import from :mod:`lqrl.policies` instead."""

from lqrl.policies import (  # noqa: F401
    GreedyQPolicy,
    MonotoneRBFPolicy,
    constraint_count,
    load_policy,
    monotonicity_constraints,
    nearest_action,
    region_mask,
    save_policy,
)
from lqrl.policies.constraints import check_delta as _check_delta  # noqa: F401
