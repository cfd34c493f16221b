"""Greedy policies in a linear Q-function (the paper's Algorithm 1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lqrl._validation import as_bounds, as_matrix
from lqrl.errors import InvalidParameterError
from lqrl.learning.basis import StateActionBasis
from lqrl.policies.base import CompiledPolicy, PolicyPieces, RBFPolicy, frozen_copy

__all__ = ["GreedyQPolicy"]


class GreedyQPolicy(RBFPolicy):
    """``h(x) = argmax_a φ^T(x, a) θ`` over the discrete actions, ties to the first.

    With ``θ = 0`` all Q-values tie and the policy applies the first action
    everywhere, as the paper's Algorithm 1 starts.

    Parameters
    ----------
    basis : StateActionBasis
    theta : array_like, shape (n,) or (n_actions, N)
    input_low, input_high : array_like, shape (ninputs,), optional
        The input box (recorded in files and exports); default the smallest
        box holding the actions.
    """

    kind = "greedy-q"

    def __init__(self, basis: StateActionBasis, theta: np.ndarray,
                 input_low: np.ndarray | None = None,
                 input_high: np.ndarray | None = None) -> None:
        self.basis = basis
        self.grid = basis.grid
        arr = np.asarray(theta, dtype=float)
        if arr.size != basis.size:
            raise InvalidParameterError(
                f"theta: expected {basis.size} parameters (shape ({basis.n_actions}, "
                f"{basis.grid.size})), got shape {arr.shape}")
        self._theta = frozen_copy(as_matrix("theta", arr.reshape(basis.n_actions,
                                                                basis.grid.size),
                                           (basis.n_actions, basis.grid.size)))
        acts = basis.actions
        lo = acts.min(axis=0) if input_low is None else input_low
        hi = acts.max(axis=0) if input_high is None else input_high
        self.input_low, self.input_high = (frozen_copy(b) for b in as_bounds(
            "input bounds", lo, hi, acts.shape[1]))
        self._tensor: np.ndarray | None = None

    @property
    def actions(self) -> np.ndarray:
        """The discrete actions, shape (n_actions, ninputs)."""
        return self.basis.actions

    @property
    def theta(self) -> np.ndarray:
        """``θ``, shape (n_actions, N), read-only (:meth:`with_parameters` makes another)."""
        return self._theta

    @property
    def parameters(self) -> np.ndarray:
        return self._theta

    def with_parameters(self, params: np.ndarray) -> GreedyQPolicy:
        return GreedyQPolicy(self.basis, params, self.input_low, self.input_high)

    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Greedy action indices for states ``x`` (M, n)."""
        return self.action_index_at_features(self.features(x))

    def action_index_at_features(self, phi: np.ndarray,
                                 x: np.ndarray | None = None) -> np.ndarray:
        """Greedy action indices at RBF values ``phi`` (M, N) of the states ``x``.

        Parameters
        ----------
        phi : ndarray, shape (M, N)
            Normalized RBF values.
        x : ndarray, shape (M, n), optional
            The states (unused by a greedy policy).

        """
        return np.argmax(phi @ self.theta.T, axis=1)

    def act(self, x: np.ndarray) -> int:
        if self._tensor is None:
            self._tensor = self.grid.augment(self.theta)
        return int(np.argmax(self.grid.contract(x, self._tensor)))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Greedy actions: shape (m,) for one state, (M, m) for M states."""
        u = self.basis.actions[self.action_index(x)]
        return u[0] if np.ndim(x) == 1 else u

    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        phi = self._stacked_features(x)
        q = np.einsum("smn,san->sma", phi, params)
        return self.basis.actions[np.argmax(q, axis=2)]

    def q_values(self, x: np.ndarray) -> np.ndarray:
        """``Q̂(x, a)`` for states ``x`` (M, n) and every action, shape (M, n_actions)."""
        return self.features(x) @ self.theta.T

    def _pieces(self) -> PolicyPieces:
        return PolicyPieces("rbf", self.grid, self.theta, "argmax", self.basis.actions,
                            self.input_low, self.input_high)

    def _compile(self) -> CompiledPolicy | None:
        return self._compiled_from_pieces()

    def _to_arrays(self) -> dict[str, np.ndarray]:
        return {**self._grid_arrays(), "params": self.theta, "actions": self.basis.actions,
                "input_low": self.input_low, "input_high": self.input_high}

    @classmethod
    def _from_arrays(cls, data: dict[str, np.ndarray], path: Path) -> GreedyQPolicy:
        grid = cls._grid_from(data, path)
        return cls(StateActionBasis(grid, data["actions"]), data["params"],
                   data["input_low"], data["input_high"])
