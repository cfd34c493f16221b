"""lqrl: LQR design meets reinforcement learning.

Online least-squares policy iteration (LSPI), and online LSPI with prior
knowledge about monotonic policies whose directions come from the signs of a
discounted LQR gain (Busoniu, De Schutter, Babuska, Ernst, AQTR 2010).
"""

from lqrl.algorithms import MonotoneOnlineLSPI, OnlineLSPI
from lqrl.basis import RBFGrid, StateActionBasis
from lqrl.config import LSPIConfig
from lqrl.dc_motor import PAPER_X0, DCMotorParameters, dc_motor_problem, dc_motor_system
from lqrl.errors import (
    DependencyError,
    InvalidParameterError,
    LqrlError,
    LqrlWarning,
    MonotonicityWarning,
    PlantError,
    ResultsError,
    SolverError,
)
from lqrl.evaluation import horizon, learning_curve, rollout, score
from lqrl.improvement import MonotonePolicyFit
from lqrl.lqr import LQRDesign, discounted_lqr, monotonicity_from_gain
from lqrl.lstdq import LSTDQ, offline_lspi
from lqrl.plants import LinearPlant, Plant, check_plant
from lqrl.policies import (
    GreedyQPolicy,
    MonotoneRBFPolicy,
    constraint_count,
    load_policy,
    monotonicity_constraints,
    region_mask,
    save_policy,
)
from lqrl.problem import Problem
from lqrl.problems import get_problem, problem_names
from lqrl.resources import RunSize
from lqrl.results import LearningResult
from lqrl.two_inertia import TwoInertiaParameters, two_inertia_problem

__version__ = "0.1.0"

__all__ = [
    "LSTDQ",
    "PAPER_X0",
    "DCMotorParameters",
    "DependencyError",
    "GreedyQPolicy",
    "InvalidParameterError",
    "LQRDesign",
    "LSPIConfig",
    "LearningResult",
    "LinearPlant",
    "LqrlError",
    "LqrlWarning",
    "MonotoneOnlineLSPI",
    "MonotonePolicyFit",
    "MonotoneRBFPolicy",
    "MonotonicityWarning",
    "OnlineLSPI",
    "Plant",
    "PlantError",
    "Problem",
    "RBFGrid",
    "ResultsError",
    "RunSize",
    "SolverError",
    "StateActionBasis",
    "TwoInertiaParameters",
    "__version__",
    "check_plant",
    "constraint_count",
    "dc_motor_problem",
    "dc_motor_system",
    "discounted_lqr",
    "get_problem",
    "horizon",
    "learning_curve",
    "load_policy",
    "monotonicity_constraints",
    "monotonicity_from_gain",
    "offline_lspi",
    "problem_names",
    "region_mask",
    "rollout",
    "save_policy",
    "score",
    "two_inertia_problem",
]
