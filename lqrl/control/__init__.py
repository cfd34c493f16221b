"""Model-based design: the discounted LQR, its monotonicity directions, and the
LQR-seeded start of a learner.

The names are imported at first use (:mod:`lqrl._lazy`): python-control with them.
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    "LQRDesign": "lqrl.control.lqr",
    "discounted_lqr": "lqrl.control.lqr",
    "monotonicity_from_gain": "lqrl.control.lqr",
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
