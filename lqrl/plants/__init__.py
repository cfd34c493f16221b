"""Plants: the systems a learner interacts with (linear models, FMUs)."""

from lqrl.plants.base import Plant, check_plant
from lqrl.plants.linear import LinearPlant

__all__ = ["LinearPlant", "Plant", "check_plant"]
