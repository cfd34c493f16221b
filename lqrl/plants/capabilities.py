"""Optional plant capabilities, declared publicly.

The learning loop steps any :class:`~lqrl.plants.base.Plant` through
``step()``. A plant that can also hand its dynamics to the compiled per-step
loop (:mod:`lqrl.learning.kernels`) implements :class:`SupportsCompiledSteps`;
the loop then makes the steps between two events in compiled code and tells
the plant where they ended with :meth:`SupportsCompiledSteps.sync`. A plant
whose dynamics can be applied to many states at once, without touching its
own state, implements :class:`SupportsBatchSteps`; the scorer then simulates
every initial state (and every policy snapshot) in one batch. A plant that
simulates an FMU whose C functions compiled code may call implements
:class:`SupportsCompiledFMUSteps`; the loop then calls them from its compiled
steps (:func:`lqrl.learning.kernels.run_segment_fmu`). A plant that can make
the transition from a reset at many states under each of a few inputs, faster
than resetting and stepping itself for every pair, implements
:class:`SupportsTransitionTable`; the optimal-control reference
(:mod:`lqrl.dp.transitions`) then builds its table from it.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["CompiledFMU", "LinearDynamics", "SupportsBatchSteps", "SupportsCompiledFMUSteps",
           "SupportsCompiledSteps", "SupportsTransitionTable"]


class LinearDynamics(NamedTuple):
    """``x' = clip(A x + B u, state_low, state_high)``, the dynamics the compiled loop runs."""

    A: np.ndarray
    B: np.ndarray
    state_low: np.ndarray
    state_high: np.ndarray


class CompiledFMU(NamedTuple):
    """An FMU instance as :func:`lqrl.plants.fmu_compiled.step` steps it.

    ``handle`` holds the instance, the addresses of its FMI functions and of
    the plant's value-reference buffers (the slots of
    :mod:`lqrl.plants.fmu_compiled`); ``clock`` is the plant's own
    ``[time since the last reset, steps since the last reset]``, which the
    compiled steps advance; the state is clipped to ``[state_low,
    state_high]`` after every step of ``dt``; ``memory`` and ``scratch`` belong to
    the integrator of a model-exchange FMU (its step size carried from period
    to period, tolerances; working arrays).
    """

    handle: np.ndarray
    hidden_start: np.ndarray
    clock: np.ndarray
    dt: float
    state_low: np.ndarray
    state_high: np.ndarray
    memory: np.ndarray
    scratch: np.ndarray
    #: Addresses of the FMU-state functions (get, set, free) of a co-simulation FMU
    #: that can get and set its state, else zeros or None.
    state_functions: np.ndarray | None = None


@runtime_checkable
class SupportsCompiledFMUSteps(Protocol):
    """A plant whose steps are calls into an FMU that compiled code may make itself."""

    def compiled_fmu(self, actions: np.ndarray) -> CompiledFMU | None:
        """The FMU as compiled code steps it, valid while the plant is open, for
        every input that is a row of ``actions`` (k, m); None where ``step()``
        does more than the compiled step would (an input outside the box, Python
        callables mapping the vectors, an interface it cannot call)."""
        ...

    def compiled_failure(self, err: np.ndarray) -> Exception:
        """The error ``step()`` would have raised for the failure the compiled step
        recorded in ``err`` (status, failure code, index)."""
        ...


@runtime_checkable
class SupportsCompiledSteps(Protocol):
    """A plant whose steps the compiled loop may make on its behalf."""

    def compiled_dynamics(self, actions: np.ndarray) -> LinearDynamics | None:
        """Dynamics that ``step()`` follows for every input in the convex hull of the
        rows of ``actions`` (k, m), or None.

        The learning loop passes the discrete actions and applies only those; the
        scorer passes the discrete actions and the corners of the problem's input
        box and applies any input in that box. The returned :class:`LinearDynamics`
        must therefore hold for every convex combination of the rows given, as
        they do for a linear plant whose input box contains them all; return None
        where ``step()`` does more than they say for some such input (rejects it,
        checks its result, is nonlinear), and the callers use ``step()`` (or
        :class:`SupportsBatchSteps`) instead.
        """
        ...

    def sync(self, x: np.ndarray, steps: int) -> None:
        """Take the state ``x`` reached by ``steps`` steps the compiled loop made."""
        ...


@runtime_checkable
class SupportsBatchSteps(Protocol):
    """A plant whose dynamics step many states at once (a pure function of them)."""

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The next states of the rows of ``x`` (M, n) under the inputs ``u`` (M, m)
        held over one sampling period from time ``t``, constrained to the state box
        as :meth:`step` does; the plant's own state is not changed.

        A plant whose batch step re-initialises a simulator at each row (an FMU,
        whose own integrator may carry more than the state from step to step)
        sets the attribute ``batch_step_is_step = False``: its batch step is a
        model of :meth:`step`, for solvers that need the transition of any
        state, and the scorer keeps stepping it one trajectory at a time.
        """
        ...


@runtime_checkable
class SupportsTransitionTable(Protocol):
    """A plant that makes the step after a reset for many (state, input) pairs at once."""

    def transition_table(self, x: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """The states, shape (M, L, n), that :meth:`step` returns under each row of
        ``levels`` (L, m) right after :meth:`reset` at each row of ``x`` (M, n),
        with the same numbers; the plant's own state is not changed.

        A plant whose state after a reset does not determine its next steps (an
        FMU with hidden states, which a reset starts at fixed values) gives the
        transition of that reset state; value iteration on it is then on a model
        of the plant. A plant may name how it makes the pairs in an attribute
        ``transition_table_source`` (a str), which the solver reports.

        Parameters
        ----------
        x : ndarray, shape (M, n)
            States inside the plant's state box.
        levels : ndarray, shape (L, m)
            Inputs inside its input box.
        """
        ...
