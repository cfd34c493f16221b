"""The settings of a guarded LQR redesign run (:class:`RedesignConfig`).

Kept apart from the learner so that ``lqrl train``'s options and
:class:`~lqrl.training.TrainConfig` read them without importing the
identification and python-control.
"""

from __future__ import annotations

from dataclasses import dataclass

from lqrl._validation import check_positive, fail
from lqrl.io.config_dict import ConfigDict

__all__ = ["RedesignConfig"]


@dataclass(frozen=True)
class RedesignConfig(ConfigDict):
    """Settings of an :class:`LQRRedesign` run.

    Attributes
    ----------
    identification_time : float or None
        Plant time (s) of the identification trials; None: the whole run
        without ``correction``, a tenth of it (at least one trial) with it.
    exploration : float
        Probability per identification step of a uniformly random input
        instead of the seed's (0.5).
    affine : bool
        Fit a constant term in the model (an offset); it does not enter the gain.
    coulomb : int or None
        Index of the velocity state whose Coulomb friction is identified and
        compensated (a candidate of its own); None: no friction term.
    dead_zone : bool
        Identify an actuator dead zone and compensate it (its inverse, in the
        same candidate as the friction compensation).
    correction : bool
        Then learn the monotone RBF correction on the published gain (Algorithm 2).
    confidence : float
        Level of the guard's one-sided bound (0.95).
    margin : float
        Relative improvement the guard's bound must exceed (0).
    eval_tol : float
        Truncation tolerance of the guard's returns (the score's, 0.1).
    """

    identification_time: float | None = None
    exploration: float = 0.5
    affine: bool = False
    coulomb: int | None = None
    dead_zone: bool = False
    correction: bool = False
    confidence: float = 0.95
    margin: float = 0.0
    eval_tol: float = 0.1

    def __post_init__(self) -> None:
        if self.identification_time is not None:
            check_positive("identification_time", self.identification_time)
        if not (isinstance(self.exploration, (int, float)) and 0 <= self.exploration <= 1):
            raise fail("exploration", "a probability in [0, 1]", self.exploration)
        if self.coulomb is not None and (isinstance(self.coulomb, bool) or not isinstance(
                self.coulomb, int) or self.coulomb < 0):
            raise fail("coulomb", "the index (>= 0) of a velocity state, or None", self.coulomb)
        for name in ("affine", "dead_zone", "correction"):
            if not isinstance(getattr(self, name), bool):
                raise fail(name, "True or False", getattr(self, name))
        if not (isinstance(self.confidence, (int, float)) and 0.5 <= self.confidence < 1):
            raise fail("confidence", "a probability in [0.5, 1)", self.confidence)
        check_positive("margin", self.margin, allow_zero=True)
        check_positive("eval_tol", self.eval_tol)
