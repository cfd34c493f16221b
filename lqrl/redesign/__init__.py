"""LQR-seeded learning that never publishes a worse controller: identify, redesign, guard.

:class:`~lqrl.redesign.learner.LQRRedesign` identifies a model from the
plant's transitions (:mod:`lqrl.control.identify`), redesigns the discounted
LQR, optionally learns a monotone RBF correction on top, and publishes each
candidate only when paired rollouts on the plant say it is better
(:func:`lqrl.evaluation.guard.guard`). Its settings are
:class:`~lqrl.redesign.config.RedesignConfig`. See ``docs/lqr-redesign.md``.
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    "RedesignConfig": "lqrl.redesign.config",
    "LQRRedesign": "lqrl.redesign.learner",
    "RedesignResult": "lqrl.redesign.learner",
    "collect_transitions": "lqrl.redesign.learner",
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
