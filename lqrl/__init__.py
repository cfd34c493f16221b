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
from lqrl.control.lqr import LQRDesign, discounted_lqr, monotonicity_from_gain
from lqrl.errors import (
    ClusterError,
    DependencyError,
    InvalidParameterError,
    LqrlError,
    LqrlWarning,
    MonotonicityWarning,
    PlantError,
    ResultsError,
    RunFailedError,
    SolverError,
    StateFeedbackWarning,
)
from lqrl.evaluation.scoring import horizon, learning_curve, rollout, score
from lqrl.learning.algorithms import MonotoneOnlineLSPI, OnlineLSPI
from lqrl.learning.config import LSPIConfig
from lqrl.learning.results import LearningResult
from lqrl.plants import LinearPlant, NonlinearPlant, Plant, check_plant
from lqrl.policies import (
    GreedyQPolicy,
    LQRPlusRBFPolicy,
    MonotoneRBFPolicy,
    Policy,
    load_policy,
    save_policy,
)
from lqrl.problems import Problem, get_problem, problem_names
from lqrl.problems.dc_motor import dc_motor_problem
from lqrl.reproduction import ReproduceConfig, reproduce
from lqrl.training import TrainConfig, run_experiment

_compat.install()

__version__ = "0.2.0"

__all__ = [
    "ClusterError",
    "DependencyError",
    "GreedyQPolicy",
    "InvalidParameterError",
    "LQRDesign",
    "LQRPlusRBFPolicy",
    "LSPIConfig",
    "LearningResult",
    "LinearPlant",
    "LqrlError",
    "LqrlWarning",
    "MonotoneOnlineLSPI",
    "MonotoneRBFPolicy",
    "MonotonicityWarning",
    "NonlinearPlant",
    "OnlineLSPI",
    "Plant",
    "PlantError",
    "Policy",
    "Problem",
    "ReproduceConfig",
    "ResultsError",
    "RunFailedError",
    "SolverError",
    "StateFeedbackWarning",
    "TrainConfig",
    "__version__",
    "check_plant",
    "dc_motor_problem",
    "discounted_lqr",
    "get_problem",
    "horizon",
    "learning_curve",
    "load_policy",
    "monotonicity_from_gain",
    "problem_names",
    "reproduce",
    "rollout",
    "run_experiment",
    "save_policy",
    "score",
]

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


def __getattr__(name: str) -> Any:
    """Moved names still resolve, with a DeprecationWarning naming the new home."""
    home = _MOVED_NAMES.get(name)
    if home is None:
        raise AttributeError(f"module 'lqrl' has no attribute {name!r}")
    warnings.warn(f"lqrl.{name} is deprecated: use {home}.{name}", DeprecationWarning,
                  stacklevel=2)
    return getattr(importlib.import_module(home), name)
