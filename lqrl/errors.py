"""Exception and warning hierarchy of lqrl.

Every error raised on purpose by lqrl derives from :class:`LqrlError`, and also
from the matching built-in exception, so ``except ValueError`` keeps working
for callers that do not know lqrl.
"""

from __future__ import annotations

__all__ = [
    "ClusterError",
    "DependencyError",
    "InvalidParameterError",
    "LqrlError",
    "LqrlWarning",
    "MonotonicityWarning",
    "PlantError",
    "ResultsError",
    "RunFailedError",
    "SolverError",
]


class LqrlError(Exception):
    """Root of all errors raised by lqrl."""


class InvalidParameterError(LqrlError, ValueError):
    """A parameter has the wrong value, shape or type.

    The message names the parameter, what was expected and what was received.
    """


class PlantError(LqrlError, RuntimeError):
    """A plant failed while being simulated (non-finite state, FMU error, ...)."""


class SolverError(LqrlError, RuntimeError):
    """A numerical solver could not be built or used."""


class DependencyError(LqrlError, ImportError):
    """An optional dependency is missing; the message gives the install command."""


class ResultsError(LqrlError, ValueError):
    """Results on disk are missing, corrupt, or belong to another configuration."""


class RunFailedError(LqrlError, RuntimeError):
    """A run could not be completed or saved although its input was valid (exit 1)."""


class ClusterError(LqrlError, RuntimeError):
    """The executor failed while computing runs: a local worker process died, or the
    Dask cluster has no worker or lost its scheduler (``lqrl reproduce`` exits 1)."""


class LqrlWarning(UserWarning):
    """Root of all warnings issued by lqrl."""


class StateFeedbackWarning(LqrlWarning):
    """A model's outputs are not used: lqrl learns a state feedback on the full state.

    Issued when a :class:`~lqrl.problems.problem.Problem` is built from a
    ``StateSpace`` whose ``C`` is not the identity: the problem keeps ``A``,
    ``B`` and the state names and learns on the states; ``C`` and ``D`` are
    dropped.
    """


class MonotonicityWarning(LqrlWarning):
    """Prior knowledge about monotonicity is weaker than requested.

    Issued, for example, when an LQR gain entry is too small to decide the sign
    of the policy's slope along a state dimension.
    """
