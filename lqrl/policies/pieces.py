"""What a policy's inputs are made of: the pieces every evaluator of a policy reads.

A kind of policy declares its evaluation once, as :class:`PolicyPieces`
(:meth:`lqrl.policies.Policy.pieces`): its *features* on a grid, the
parameters that weigh them, and how the weighted rows become the input.

========================  ===========================================================
``features``              the feature vector ``φ(x)`` of a state
========================  ===========================================================
``"rbf"``                 the normalized RBFs of an :class:`~lqrl.learning.basis.RBFGrid`
                          (per dimension shifted, normalized Gaussians, their
                          Kronecker product in C order)
``"table"``               the multilinear interpolation weights of the nodes of a
                          :class:`~lqrl.policies.grid.StateGrid`
========================  ===========================================================

========================  ===========================================================
``output``                the input ``u`` from the rows ``y_p = params_p · φ(x)``
========================  ===========================================================
``"argmax"``              ``actions[argmax_p y_p]``, ties to the first row (one row
                          per discrete action)
``"saturate"``            ``clip(gain · x + y, input_low, input_high)`` (one row per
                          input; ``gain`` None is zero)
========================  ===========================================================

The compiled per-step loop and scorer (:func:`compiled_form`), the exports
(:func:`lqrl.export.describe`) and the policy hash read these pieces, never a
kind's name: a new kind made of these pieces is one subclass in
:mod:`lqrl.policies` that returns them. :data:`SUPPORTED` lists the
combinations every evaluator implements.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl._validation import fail

__all__ = ["FEATURES", "OUTPUTS", "SUPPORTED", "PolicyPieces", "compiled_form"]

#: The kinds of features.
FEATURES = ("rbf", "table")
#: The kinds of output.
OUTPUTS = ("argmax", "saturate")
#: The (features, output) pairs the compiled paths and the exports implement; a table
#: with a gain is not among them (``gain`` must be None for ``"table"``).
SUPPORTED = (("rbf", "argmax"), ("rbf", "saturate"), ("table", "saturate"))

#: The compiled per-step loop's policy codes (:class:`lqrl.policies.base.CompiledPolicy`):
#: greedy in a Q-function, a saturated RBF policy, the same plus a linear state feedback.
GREEDY = 0
MONOTONE = 1
LQR_PLUS = 2


@dataclass(frozen=True)
class PolicyPieces:
    """A policy's evaluation, as every evaluator of it reads it.

    Attributes
    ----------
    features : {"rbf", "table"}
        The features ``φ(x)`` (see the module's table).
    grid : RBFGrid or StateGrid
        Their grid: ``low``, ``high``, ``sizes``, ``centers_1d`` (RBF centres or
        nodes per dimension), ``widths`` (RBF widths or node steps) and
        ``periods`` (0 for a non-periodic dimension).
    params : ndarray, shape (P, N)
        The rows weighing ``φ(x)``, flat grid index in C order.
    output : {"argmax", "saturate"}
        How the rows become the input (see the module's table).
    actions : ndarray, shape (n_actions, m), or None
        The discrete actions: one per row for ``"argmax"``; for ``"saturate"``
        the levels a learner quantizes to (None: the policy does not learn).
    input_low, input_high : ndarray, shape (m,)
        The input box (``"saturate"`` clips to it).
    gain : ndarray, shape (m, n), or None
        The linear state feedback added before saturation.
    """

    features: str
    grid: Any
    params: np.ndarray
    output: str
    actions: np.ndarray | None
    input_low: np.ndarray
    input_high: np.ndarray
    gain: np.ndarray | None = None

    def __post_init__(self) -> None:
        if (self.features, self.output) not in SUPPORTED:
            raise fail("pieces", f"features and output among {SUPPORTED}",
                       (self.features, self.output))
        if self.features == "table" and self.gain is not None:
            raise fail("gain", "None for tabulated features", "a gain")
        rows = np.shape(self.params)[0]
        if self.output == "argmax" and (self.actions is None or len(self.actions) != rows):
            raise fail("actions", f"{rows} discrete actions (one per row of params)",
                       None if self.actions is None else np.shape(self.actions))


def compiled_form(pieces: PolicyPieces | None) -> tuple[int, np.ndarray, np.ndarray] | None:
    """``(code, params, gain)`` of the compiled loop for ``pieces``, or None.

    The loop (:mod:`lqrl.learning.kernels`, :mod:`lqrl.evaluation.batch`)
    evaluates RBF features only; a saturated output needs the discrete
    actions the learner quantizes to.

    Parameters
    ----------
    pieces : PolicyPieces or None
        A policy's pieces (None: no compiled form).
    """
    if pieces is None or pieces.features != "rbf":
        return None
    params = np.array(pieces.params, dtype=float, order="C")
    n = int(pieces.grid.ndim)
    if pieces.output == "argmax":
        return GREEDY, params, np.zeros((1, n))
    if pieces.actions is None:
        return None
    if pieces.gain is None:
        return MONOTONE, params, np.zeros((params.shape[0], n))
    return LQR_PLUS, params, np.ascontiguousarray(pieces.gain, dtype=float)
