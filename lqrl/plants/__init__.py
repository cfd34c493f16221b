"""Plants: the systems a learner interacts with (linear and nonlinear models, FMUs).

The protocol every plant follows is :class:`Plant` (``docs/plants.md``);
:func:`check_plant` checks it and names each rule a plant breaks. The optional
compiled-stepping capability is in :mod:`lqrl.plants.capabilities`.
"""

from lqrl.plants.base import Plant, check_plant
from lqrl.plants.checks import Violation, plant_violations
from lqrl.plants.linear import LinearPlant
from lqrl.plants.nonlinear import NonlinearPlant

__all__ = ["FMUPlant", "LinearPlant", "NonlinearPlant", "Plant", "Violation", "check_plant",
           "plant_violations"]


def __getattr__(name: str) -> object:
    """Import :class:`~lqrl.plants.fmu.FMUPlant` (and fmpy) only when asked for."""
    if name == "FMUPlant":
        from lqrl.plants.fmu import FMUPlant

        return FMUPlant
    raise AttributeError(f"module 'lqrl.plants' has no attribute {name!r}")
