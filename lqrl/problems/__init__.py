"""Problems: the :class:`Problem` type and the registry of benchmark problems."""

from lqrl.problems.problem import Problem, grid_states
from lqrl.problems.registry import (
    DEFAULT_PROBLEM,
    PROBLEMS,
    ProblemEntry,
    get_entry,
    get_problem,
    problem_names,
)

__all__ = ["DEFAULT_PROBLEM", "PROBLEMS", "Problem", "ProblemEntry", "get_entry",
           "get_problem", "grid_states", "problem_names"]
