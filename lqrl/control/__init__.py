"""Model-based design: the discounted LQR, its monotonicity directions, and the
LQR-seeded start of a learner."""

from lqrl.control.lqr import LQRDesign, discounted_lqr, monotonicity_from_gain

__all__ = ["LQRDesign", "discounted_lqr", "monotonicity_from_gain"]
