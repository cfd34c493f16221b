"""lqrl: LQR design meets reinforcement learning.

Online least-squares policy iteration (LSPI), and online LSPI with prior
knowledge about monotonic policies whose directions come from the signs of a
discounted LQR gain (Busoniu, De Schutter, Babuska, Ernst, AQTR 2010).

The names here are the scripting API. Everything else is importable from the
sub-package that holds it: :mod:`lqrl.control` (LQR design),
:mod:`lqrl.learning` (basis, LSTD-Q, improvements, the loop),
:mod:`lqrl.policies`, :mod:`lqrl.plants`, :mod:`lqrl.problems`,
:mod:`lqrl.evaluation`, :mod:`lqrl.reproduction`, :mod:`lqrl.io`.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

from lqrl import _compat
from lqrl._lazy import lazy_attributes

_compat.install()

__version__ = "0.2.0"

#: The scripting API: each public name and the module that defines it. They are
#: imported at first use (PEP 562), so ``import lqrl`` and the CLI start fast.
_API: dict[str, str] = {
    "ClusterError": "lqrl.errors",
    "DependencyError": "lqrl.errors",
    "InvalidParameterError": "lqrl.errors",
    "LqrlError": "lqrl.errors",
    "LqrlWarning": "lqrl.errors",
    "MonotonicityWarning": "lqrl.errors",
    "PlantError": "lqrl.errors",
    "ResultsError": "lqrl.errors",
    "RunFailedError": "lqrl.errors",
    "SolverError": "lqrl.errors",
    "StateFeedbackWarning": "lqrl.errors",
    "LQRDesign": "lqrl.control.lqr",
    "discounted_lqr": "lqrl.control.lqr",
    "monotonicity_from_gain": "lqrl.control.lqr",
    "optimal": "lqrl.dp.solve",
    "horizon": "lqrl.evaluation.scoring",
    "learning_curve": "lqrl.evaluation.scoring",
    "rollout": "lqrl.evaluation.scoring",
    "score": "lqrl.evaluation.scoring",
    "BaseCallback": "lqrl.learning.callbacks",
    "CallbackList": "lqrl.learning.callbacks",
    "CheckpointCallback": "lqrl.learning.callbacks",
    "ProgressBarCallback": "lqrl.learning.callbacks",
    "StopTrainingOnNoModelImprovement": "lqrl.learning.callbacks",
    "StopTrainingOnRewardThreshold": "lqrl.learning.callbacks",
    "EvalCallback": "lqrl.watch.callbacks",
    "MonotoneOnlineLSPI": "lqrl.learning.algorithms",
    "OnlineLSPI": "lqrl.learning.algorithms",
    "LSPIConfig": "lqrl.learning.config",
    "LearningResult": "lqrl.learning.results",
    "LinearPlant": "lqrl.plants.linear",
    "NonlinearPlant": "lqrl.plants.nonlinear",
    "Plant": "lqrl.plants.base",
    "check_plant": "lqrl.plants.base",
    "GreedyQPolicy": "lqrl.policies.greedy",
    "LQRPlusRBFPolicy": "lqrl.policies.lqr_plus",
    "MonotoneRBFPolicy": "lqrl.policies.monotone",
    "Policy": "lqrl.policies.base",
    "load_policy": "lqrl.policies.files",
    "save_policy": "lqrl.policies.files",
    "TabulatedPolicy": "lqrl.policies.tabulated",
    "Problem": "lqrl.problems.problem",
    "get_problem": "lqrl.problems.registry",
    "problem_names": "lqrl.problems.registry",
    "dc_motor_problem": "lqrl.problems.dc_motor",
    "ReproduceConfig": "lqrl.reproduction.config",
    "reproduce": "lqrl.reproduction.pipeline",
    "TrainConfig": "lqrl.training",
    "run_experiment": "lqrl.training",
}

__all__ = sorted([*_API, "__version__"])

#: Names that were top-level once and now live in a sub-package.
_MOVED_NAMES: dict[str, str] = {
    "LSTDQ": "lqrl.learning.lstdq",
    "offline_lspi": "lqrl.learning.lstdq",
    "MonotonePolicyFit": "lqrl.learning.monotone_fit",
    "RBFGrid": "lqrl.learning.basis",
    "StateActionBasis": "lqrl.learning.basis",
    "RunSize": "lqrl.learning.run_size",
    "constraint_count": "lqrl.policies",
    "monotonicity_constraints": "lqrl.policies",
    "region_mask": "lqrl.policies",
    "PAPER_X0": "lqrl.problems.dc_motor",
    "DCMotorParameters": "lqrl.problems.dc_motor",
    "dc_motor_system": "lqrl.problems.dc_motor",
    "TwoInertiaParameters": "lqrl.problems.two_inertia",
    "two_inertia_problem": "lqrl.problems.two_inertia",
}


def _moved(name: str) -> Any:
    """Moved names still resolve, with a DeprecationWarning naming the new home."""
    home = _MOVED_NAMES.get(name)
    if home is None:
        raise AttributeError(f"module 'lqrl' has no attribute {name!r}")
    warnings.warn(f"lqrl.{name} is deprecated: use {home}.{name}", DeprecationWarning,
                  stacklevel=3)
    return getattr(importlib.import_module(home), name)


__getattr__, __dir__ = lazy_attributes(__name__, _API, _moved)
