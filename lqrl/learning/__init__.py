"""Learning: the RBF basis, LSTD-Q, the policy improvements, the interaction
loop and its executors, the run callbacks, and the two learners of the paper."""

from lqrl._lazy import lazy_attributes

#: The run callbacks (:mod:`lqrl.learning.callbacks`), imported at first use; every
#: other name lives in its module (``lqrl.learning.loop``, ``lqrl.learning.lstdq``, ...).
_API: dict[str, str] = {name: "lqrl.learning.callbacks" for name in (
    "BaseCallback", "CallbackList", "CheckpointCallback", "FunctionCallback",
    "ImprovementInfo", "ProgressBarCallback", "RunInfo", "StopCondition",
    "StopTrainingOnNoModelImprovement", "StopTrainingOnRewardThreshold")}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
