"""Plants: the systems a learner interacts with (linear models, FMUs)."""

from lqrl.plants.base import Plant, check_plant
from lqrl.plants.linear import LinearPlant

__all__ = ["FMUPlant", "LinearPlant", "Plant", "check_plant"]


def __getattr__(name: str) -> object:
    """Import :class:`~lqrl.plants.fmu.FMUPlant` (and fmpy) only when asked for."""
    if name == "FMUPlant":
        from lqrl.plants.fmu import FMUPlant

        return FMUPlant
    raise AttributeError(f"module 'lqrl.plants' has no attribute {name!r}")
