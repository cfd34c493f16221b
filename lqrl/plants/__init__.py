"""Plants: the systems a learner interacts with (linear and nonlinear models, FMUs).

The protocol every plant follows is :class:`Plant` (``docs/plants.md``);
:func:`check_plant` checks it and names each rule a plant breaks. The optional
compiled-stepping capability is in :mod:`lqrl.plants.capabilities`.
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    "FMUPlant": "lqrl.plants.fmu",
    "LinearPlant": "lqrl.plants.linear",
    "NonlinearPlant": "lqrl.plants.nonlinear",
    "Plant": "lqrl.plants.base",
    "Violation": "lqrl.plants.checks",
    "check_plant": "lqrl.plants.base",
    "plant_violations": "lqrl.plants.checks",
}

__all__ = sorted(_API)

#: FMUPlant (and fmpy) like the others: imported only when asked for.
__getattr__, __dir__ = lazy_attributes(__name__, _API)
