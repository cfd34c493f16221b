"""Explicit monotone RBF policies (the paper's Algorithm 2)."""

from __future__ import annotations

import bisect
from pathlib import Path

import numpy as np

from lqrl._validation import as_bounds, as_matrix
from lqrl.errors import InvalidParameterError
from lqrl.learning.basis import RBFGrid
from lqrl.policies.base import (
    CompiledPolicy,
    PolicyPieces,
    RBFPolicy,
    frozen_copy,
    nearest_action,
)

__all__ = ["MonotoneRBFPolicy"]


class MonotoneRBFPolicy(RBFPolicy):
    """``h(x) = sat(φ^T(x) ϑ_j)`` per input ``j``, with normalized RBF features.

    Parameters
    ----------
    grid : RBFGrid
        Policy basis.
    params : array_like, shape (ninputs, N)
        One parameter vector per input.
    input_low, input_high : array_like, shape (ninputs,)
        Saturation bounds of the action.
    actions : array_like, shape (n_actions, ninputs), optional
        Discrete actions for :meth:`action_index` (quantization while learning:
        the saturated action goes to the nearest discrete action, ties to the
        first, Algorithm 2 lines 5 and 7).
    """

    kind = "monotone-rbf"

    def __init__(self, grid: RBFGrid, params: np.ndarray, input_low: np.ndarray,
                 input_high: np.ndarray, actions: np.ndarray | None = None) -> None:
        self.grid = grid
        self._params = frozen_copy(as_matrix("params", np.atleast_2d(params),
                                             (None, grid.size)))
        m = self.params.shape[0]
        self.input_low, self.input_high = (frozen_copy(b) for b in as_bounds(
            "input bounds", input_low, input_high, m))
        self.actions = None if actions is None else frozen_copy(as_matrix(
            "actions", np.reshape(actions, (-1, m)), (None, m)))
        self._tensor: np.ndarray | None = None
        self._levels: tuple[list[float], list[int]] | None = None
        if self.actions is not None and m == 1:
            # one input: the nearest level by bisection on the midpoints
            order = np.argsort(self.actions[:, 0], kind="stable")
            lv = self.actions[order, 0]
            self._levels = ((lv[:-1] + lv[1:]) / 2).tolist(), order.tolist()
            self._ulo, self._uhi = float(self.input_low[0]), float(self.input_high[0])

    @property
    def params(self) -> np.ndarray:
        """``ϑ``, shape (ninputs, N), read-only (:meth:`with_parameters` makes another policy)."""
        return self._params

    @property
    def parameters(self) -> np.ndarray:
        return self._params

    def with_parameters(self, params: np.ndarray) -> MonotoneRBFPolicy:
        return MonotoneRBFPolicy(self.grid, params, self.input_low, self.input_high,
                                 self.actions)

    def raw(self, x: np.ndarray) -> np.ndarray:
        """Unsaturated ``φ^T(x) ϑ``, shape (M, m).

        Parameters
        ----------
        x : ndarray, shape (M, n) or (n,)
            States.

        """
        return self.features(x) @ self.params.T

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Saturated continuous actions: (m,) for one state, (M, m) for M states."""
        u = np.clip(self.raw(x), self.input_low, self.input_high)
        return u[0] if np.ndim(x) == 1 else u

    def _discrete(self) -> np.ndarray:
        if self.actions is None:
            raise InvalidParameterError("actions: expected discrete actions, got None")
        return self.actions

    def quantize(self, raw: np.ndarray) -> np.ndarray:
        """Indices of the discrete actions nearest to ``sat(raw)`` (M, m).

        Parameters
        ----------
        raw : ndarray, shape (M, m)
            Unsaturated outputs.

        """
        u = np.clip(raw, self.input_low, self.input_high)
        return nearest_action(u, self._discrete())

    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Index of the discrete action nearest to the saturated action.

        Parameters
        ----------
        x : ndarray, shape (M, n)
            States.

        """
        return nearest_action(self(np.atleast_2d(x)), self._discrete())

    def action_index_at_features(self, phi: np.ndarray,
                                 x: np.ndarray | None = None) -> np.ndarray:
        """Discrete action indices at RBF values ``phi`` (M, N) of the states ``x``.

        Parameters
        ----------
        phi : ndarray, shape (M, N)
            Normalized RBF values.
        x : ndarray, shape (M, n), optional
            The states (unused here; an LQR-plus-RBF policy needs them).

        """
        return self.quantize(phi @ self.params.T)

    def _raw_one(self, x: np.ndarray) -> np.ndarray:
        """Unsaturated output at one state (the per-step path)."""
        if self._tensor is None:
            self._discrete()
            self._tensor = self.grid.augment(self.params)
        return self.grid.contract(x, self._tensor)

    def act(self, x: np.ndarray) -> int:
        raw = self._raw_one(x)
        if self._levels is None:
            return int(self.quantize(raw[None, :])[0])
        mids, order = self._levels
        u = min(max(float(raw[0]), self._ulo), self._uhi)
        i = bisect.bisect_left(mids, u)
        if i < len(mids) and u == mids[i]:   # exact tie: same rule as nearest_action
            return int(self.quantize(np.array([[u]]))[0])
        return order[i]

    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        phi = self._stacked_features(x)
        return np.clip(np.einsum("smn,spn->smp", phi, params), self.input_low,
                       self.input_high)

    def _pieces(self) -> PolicyPieces:
        return PolicyPieces("rbf", self.grid, self.params, "saturate", self.actions,
                            self.input_low, self.input_high)

    def _compile(self) -> CompiledPolicy | None:
        return self._compiled_from_pieces()

    def _to_arrays(self) -> dict[str, np.ndarray]:
        acts = np.empty((0, self.params.shape[0])) if self.actions is None else self.actions
        return {**self._grid_arrays(), "params": self.params, "actions": acts,
                "input_low": self.input_low, "input_high": self.input_high}

    @classmethod
    def _from_arrays(cls, data: dict[str, np.ndarray], path: Path) -> MonotoneRBFPolicy:
        grid = cls._grid_from(data, path)
        acts = data["actions"] if data["actions"].size else None
        return cls(grid, data["params"], data["input_low"], data["input_high"], acts)
