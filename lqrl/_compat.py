"""Module paths of earlier lqrl releases, kept importable with a DeprecationWarning.

lqrl's modules were once one flat package (``lqrl.basis``, ``lqrl.online``,
...). Importing such a path still works: it returns the module at its new home
and warns once. The mapping below is the one place that knows both names.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import sys
import warnings
from types import ModuleType

#: Old module path -> the module that holds its contents now.
MOVED_MODULES: dict[str, str] = {
    "lqrl.lqr": "lqrl.control.lqr",
    "lqrl.lqr_init": "lqrl.learning.seeding",
    "lqrl.control.seeding": "lqrl.learning.seeding",
    "lqrl.basis": "lqrl.learning.basis",
    "lqrl.lstdq": "lqrl.learning.lstdq",
    "lqrl.improvement": "lqrl.learning.monotone_fit",
    "lqrl.active_set": "lqrl.learning.active_set",
    "lqrl.config": "lqrl.learning.config",
    "lqrl.online": "lqrl.learning.loop",
    "lqrl.algorithms": "lqrl.learning.algorithms",
    "lqrl.asynchronous": "lqrl.learning.asynchronous",
    "lqrl.stepping": "lqrl.learning.stepping",
    "lqrl.kernels": "lqrl.learning.kernels",
    "lqrl.resources": "lqrl.learning.run_size",
    "lqrl.results": "lqrl.learning.results",
    "lqrl.fmu_build": "lqrl.plants.fmu_build",
    "lqrl.problem": "lqrl.problems.problem",
    "lqrl.dc_motor": "lqrl.problems.dc_motor",
    "lqrl.two_inertia": "lqrl.problems.two_inertia",
    "lqrl.plotting": "lqrl.evaluation.plotting",
    "lqrl.checkpoint": "lqrl.io.checkpoint",
    "lqrl.experiments": "lqrl.training",
}


class _Alias:
    """A loader (the protocol of :class:`importlib.abc.Loader`, without importing it)."""

    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{self.old} is deprecated: import {self.new} instead",
                      DeprecationWarning, stacklevel=3)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        sys.modules[self.old] = module


class _MovedFinder:
    """A meta path finder (the protocol of :class:`importlib.abc.MetaPathFinder`)."""

    def find_spec(self, fullname: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        new = MOVED_MODULES.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(fullname, new))


def install() -> None:
    """Register the finder (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
