"""Plant specifications on the command line: ``linear`` or ``fmu:PATH``."""

from __future__ import annotations

from lqrl._validation import fail
from lqrl.plants.base import Plant
from lqrl.problem import Problem

__all__ = ["make_plant"]


def make_plant(spec: str, problem: Problem) -> Plant:
    """Build the plant named by ``spec`` for ``problem``.

    ``"linear"`` is the problem's own linear model; ``"fmu:PATH"`` a
    co-simulation FMU (see :mod:`lqrl.plants.fmu`).
    """
    if spec == "linear":
        return problem.plant()
    if spec.startswith("fmu:") and len(spec) > 4:
        try:
            from lqrl.plants.fmu import FMUPlant
        except ImportError as exc:
            raise fail("plant", "'linear' (FMU plants are not available in this build)",
                       spec) from exc
        return FMUPlant.for_problem(spec[4:], problem)
    raise fail("plant", "'linear' or 'fmu:PATH'", spec)
