"""Problems: the :class:`Problem` type and the registry of benchmark problems.

The names are imported at first use (:mod:`lqrl._lazy`).
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    "Problem": "lqrl.problems.problem",
    "ProblemRecord": "lqrl.problems.record",
    "grid_states": "lqrl.problems.problem",
    "DEFAULT_PROBLEM": "lqrl.problems.registry",
    "PROBLEMS": "lqrl.problems.registry",
    "ProblemEntry": "lqrl.problems.registry",
    "get_entry": "lqrl.problems.registry",
    "get_problem": "lqrl.problems.registry",
    "problem_names": "lqrl.problems.registry",
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
