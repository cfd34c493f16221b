"""LQR-plus-learning policies: a linear state feedback plus a learned RBF correction."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lqrl._validation import as_matrix, fail
from lqrl.errors import ResultsError
from lqrl.learning.basis import RBFGrid
from lqrl.policies.base import CompiledPolicy, PolicyPieces, frozen_copy
from lqrl.policies.monotone import MonotoneRBFPolicy

__all__ = ["LQRPlusRBFPolicy"]


class LQRPlusRBFPolicy(MonotoneRBFPolicy):
    """``h(x) = sat(L x + φ^T(x) ϑ)``: an LQR gain plus a learned correction.

    With ``ϑ = 0`` this *is* the saturated LQR policy. Learned by Algorithm 2
    with the monotonicity constraints of eq. (10) on ``ϑ`` in the directions
    of the signs of ``L``: both terms are then monotone in the same
    directions, so their sum is too.

    Parameters
    ----------
    grid : RBFGrid
    params : array_like, shape (ninputs, N)
        The correction's parameters ``ϑ``.
    gain : array_like, shape (ninputs, nstates)
        The state feedback ``L`` (lqrl's convention ``u = L x``, see
        :class:`lqrl.control.LQRDesign`).
    input_low, input_high : array_like, shape (ninputs,)
    actions : array_like, shape (n_actions, ninputs), optional
        Discrete actions for quantization while learning.
    """

    kind = "lqr-plus-rbf"

    def __init__(self, grid: RBFGrid, params: np.ndarray, gain: np.ndarray,
                 input_low: np.ndarray, input_high: np.ndarray,
                 actions: np.ndarray | None = None) -> None:
        super().__init__(grid, params, input_low, input_high, actions)
        self.gain = frozen_copy(as_matrix("gain", np.atleast_2d(gain),
                                          (self.params.shape[0], grid.ndim)))

    def with_parameters(self, params: np.ndarray) -> LQRPlusRBFPolicy:
        return LQRPlusRBFPolicy(self.grid, params, self.gain, self.input_low, self.input_high,
                                self.actions)

    def raw(self, x: np.ndarray) -> np.ndarray:
        """Unsaturated ``L x + φ^T(x) ϑ``, shape (M, m).

        Parameters
        ----------
        x : ndarray, shape (M, n) or (n,)
            States.

        """
        xs = np.atleast_2d(np.asarray(x, dtype=float))
        return xs @ self.gain.T + self.features(xs) @ self.params.T

    def _raw_one(self, x: np.ndarray) -> np.ndarray:
        return self.gain @ x + super()._raw_one(x)

    def action_index_at_features(self, phi: np.ndarray,
                                 x: np.ndarray | None = None) -> np.ndarray:
        """Discrete action indices at RBF values ``phi`` (M, N) of the states ``x`` (M, n).

        Parameters
        ----------
        phi : ndarray, shape (M, N)
            Normalized RBF values.
        x : ndarray, shape (M, n)
            The states (required: the gain acts on them).

        """
        if x is None:
            raise fail("x", "the states of the RBF values (an LQR-plus-RBF policy)", None)
        return self.quantize(np.asarray(x, dtype=float) @ self.gain.T + phi @ self.params.T)

    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        phi = self._stacked_features(x)
        raw = np.einsum("smn,spn->smp", phi, params) + x @ self.gain.T
        return np.clip(raw, self.input_low, self.input_high)

    def _pieces(self) -> PolicyPieces:
        return PolicyPieces("rbf", self.grid, self.params, "saturate", self.actions,
                            self.input_low, self.input_high, self.gain)

    def _compile(self) -> CompiledPolicy | None:
        return self._compiled_from_pieces()

    def _to_arrays(self) -> dict[str, np.ndarray]:
        return {**super()._to_arrays(), "gain": np.asarray(self.gain)}

    @classmethod
    def _from_arrays(cls, data: dict[str, np.ndarray], path: Path) -> LQRPlusRBFPolicy:
        if "gain" not in data:
            raise ResultsError(f"{path}: an {cls.kind} policy needs the key 'gain'")
        grid = cls._grid_from(data, path)
        acts = data["actions"] if data["actions"].size else None
        return cls(grid, data["params"], data["gain"], data["input_low"], data["input_high"],
                   acts)
