"""Tabulated policies: an input per grid node, multilinearly interpolated, saturated.

The greedy policy of the optimal-control reference (:func:`lqrl.optimal`) is
one: the DP's greedy input at each node of its grid. Between nodes the input
is the multilinear blend of the corners' (:class:`~lqrl.policies.grid.StateGrid`),
wrapped along periodic states, clamped to the grid outside a non-periodic
state's box, and saturated to the input box. While learning, the discrete
action is the nearest one to that input (ties to the first).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lqrl._validation import as_bounds, as_matrix, fail
from lqrl.policies.base import Policy, PolicyPieces, frozen_copy, grid_fields, nearest_action
from lqrl.policies.grid import StateGrid

__all__ = ["TabulatedPolicy"]


class TabulatedPolicy(Policy):
    """``h(x) = sat(Σ_k w_k(x) U[:, i_k(x)])``: a table of inputs on a grid.

    Parameters
    ----------
    grid : StateGrid
        The nodes.
    table : array_like, shape (ninputs, grid.size)
        The input at each node (flat node index in C order, first state slowest).
    input_low, input_high : array_like, shape (ninputs,)
        Saturation bounds.
    actions : array_like, shape (n_actions, ninputs), optional
        Discrete actions for :meth:`action_index` (the nearest to the input).
    """

    kind = "tabulated"

    def __init__(self, grid: StateGrid, table: np.ndarray, input_low: np.ndarray,
                 input_high: np.ndarray, actions: np.ndarray | None = None) -> None:
        if not isinstance(grid, StateGrid):
            raise fail("grid", "a lqrl.policies.grid.StateGrid", type(grid).__name__)
        self.grid = grid
        self._params = frozen_copy(as_matrix("table", np.atleast_2d(table), (None, grid.size)))
        m = self._params.shape[0]
        self.input_low, self.input_high = (frozen_copy(b) for b in as_bounds(
            "input bounds", input_low, input_high, m))
        self.actions = None if actions is None else frozen_copy(as_matrix(
            "actions", np.reshape(actions, (-1, m)), (None, m)))

    @property
    def params(self) -> np.ndarray:
        """The inputs at the nodes, shape (ninputs, grid.size), read-only."""
        return self._params

    @property
    def nstates(self) -> int:
        return self.grid.ndim

    @property
    def table(self) -> np.ndarray:
        """The inputs at the nodes, shape (ninputs, grid.size)."""
        return self.params

    @property
    def parameters(self) -> np.ndarray:
        return self.params

    def with_parameters(self, params: np.ndarray) -> TabulatedPolicy:
        return TabulatedPolicy(self.grid, params, self.input_low, self.input_high, self.actions)

    def _inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        index, weight = self.grid.weights(x)
        raw = np.einsum("mk,pmk->mp", weight, params[:, index])
        return np.clip(raw, self.input_low, self.input_high)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Saturated inputs: (m,) for one state (n,), (M, m) for (M, n)."""
        xs = np.atleast_2d(np.asarray(x, dtype=float))
        if xs.shape[-1] != self.nstates:
            raise fail("x", f"states of {self.nstates} entries", f"shape {np.shape(x)}")
        u = self._inputs(self.params, xs)
        return u[0] if np.ndim(x) == 1 else u

    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Index of the discrete action nearest to the tabulated input.

        Parameters
        ----------
        x : array_like, shape (n,) or (M, n)
            State or states.
        """
        if self.actions is None:
            raise fail("actions", "discrete actions (give them to TabulatedPolicy)", None)
        return nearest_action(self(np.atleast_2d(x)), self.actions)

    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.stack([self._inputs(p, xs) for p, xs in zip(params, x)])

    def _pieces(self) -> PolicyPieces:
        return PolicyPieces("table", self.grid, self.params, "saturate", self.actions,
                            self.input_low, self.input_high)

    def _to_arrays(self) -> dict[str, np.ndarray]:
        g = self.grid
        out = {"low": g.low, "high": g.high, "sizes": np.array(g.sizes), "widths": g.widths,
               "params": self.params, "input_low": self.input_low,
               "input_high": self.input_high,
               "actions": np.empty((0, self.ninputs)) if self.actions is None
               else self.actions}
        if any(g.periodic):
            out["periodic"] = np.array(g.periodic, dtype=bool)
        return out

    @classmethod
    def _from_arrays(cls, data: dict[str, np.ndarray], path: Path) -> TabulatedPolicy:
        sizes, periodic = grid_fields(data, path)
        grid = StateGrid(data["low"], data["high"], sizes, periodic)
        acts = data["actions"] if data["actions"].size else None
        return cls(grid, data["params"], data["input_low"], data["input_high"], acts)
