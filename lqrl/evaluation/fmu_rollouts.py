"""Scoring on an FMU in compiled code: every snapshot's trajectories, one after the other.

An FMU instance holds one trajectory's state, so a learning curve on an FMU
plant simulates its trajectories in turn, each a reset and ``K`` steps. For a
FMU whose steps compile
(:meth:`lqrl.plants.fmu.FMUPlant.compiled_fmu`) and a policy whose compiled form
acts continuously (the monotone RBF policy, the LQR plus RBF policy),
:func:`fmu_returns` makes those trajectories in numba: the reset and the steps
are the FMU calls :meth:`FMUPlant.reset` and :meth:`FMUPlant.step` make
(:mod:`lqrl.plants.fmu_compiled`); the policy's input is ``φᵀ(x) ϑ`` (plus
``L x``) saturated to the policy's and the problem's input box, and the reward
``-xᵀQx - uᵀRu``, in plain loops. The RBF values come from
:func:`lqrl.learning.kernels.rbf_vector` (the C library's ``exp``, not
numpy's), so the returns equal the Python path's to rounding, not bit for
bit; the continuous, saturated policy keeps those differences at rounding
size along the trajectory. Greedy policies (an ``argmax``, which a rounding
difference can flip) are scored by the Python path.
"""

from __future__ import annotations

import numpy as np

from lqrl.learning import kernels  # first: it points numba's cache out of site-packages
from lqrl.plants import fmu_compiled as fc
from lqrl.plants.capabilities import CompiledFMU
from lqrl.policies.base import Policy, RBFPolicy
from lqrl.problems.problem import Problem

# isort: split
import numba

__all__ = ["fmu_returns"]

#: Reset check of the plant: relative difference allowed between x0 and the state read.
RESET_TOLERANCE = 1e-9
#: ``err[1]`` of a reset whose FMU ignored the initial state.
F_IGNORED = 100


@numba.njit(cache=True)
def _rollouts(h: np.ndarray, hidden_start: np.ndarray, memory: np.ndarray,
              scratch: np.ndarray, clock: np.ndarray, dt: float, x_low: np.ndarray,
              x_high: np.ndarray, x0: np.ndarray, steps: int, gamma: float, Q: np.ndarray,
              R: np.ndarray, u_low: np.ndarray, u_high: np.ndarray, kind: int,
              params: np.ndarray, gain: np.ndarray, p_low: np.ndarray, p_high: np.ndarray,
              centers: np.ndarray, inv_widths: np.ndarray, offsets: np.ndarray,
              periods: np.ndarray, out: np.ndarray,
              err: np.ndarray) -> int:  # pragma: no cover - compiled
    """Returns of every snapshot ``s`` from every initial state ``i`` into ``out[s, i]``;
    the number of trajectories made (all, or the failing one's index)."""
    S, M = out.shape
    n, m = x0.shape[1], u_low.size
    nx = h[fc.NX]
    raw, flags = np.empty(nx), np.zeros(16, dtype=np.uint8)
    hidden = np.empty(max(h[fc.NH], 1))
    x, xn, start = np.empty(n), np.empty(n), np.empty(n)
    u = np.empty(m)
    phi = np.empty(params.shape[2])
    for s in range(S):
        for i in range(M):
            for d in range(n):
                start[d] = x0[i, d]
            clock[0], clock[1] = 0.0, 0.0
            if h[fc.KIND] == fc.ME2:
                if not fc.initialise_me(h, start, hidden, hidden_start, 0.0, memory, err):
                    return s * M + i
            elif not fc.initialise(h, start, hidden, hidden_start, 0.0, False, err):
                return s * M + i
            if not fc.read_state(h, raw, err):
                return s * M + i
            for d in range(n):
                if not abs(raw[d] - start[d]) <= RESET_TOLERANCE * (1.0 + abs(start[d])):
                    fc.fail(err, F_IGNORED, d, raw[d])
                    return s * M + i
                x[d] = min(max(raw[d], x_low[d]), x_high[d])
            total, disc, t = 0.0, 1.0, 0.0
            for _ in range(steps):
                kernels.rbf_vector(x, centers, inv_widths, offsets, periods, phi)
                for j in range(m):
                    v = 0.0
                    for k in range(phi.size):
                        v += params[s, j, k] * phi[k]
                    if kind == kernels.LQR_PLUS:
                        for d in range(n):
                            v += gain[j, d] * x[d]
                    v = min(max(v, p_low[j]), p_high[j])
                    u[j] = min(max(v, u_low[j]), u_high[j])
                reward = 0.0
                for a in range(n):
                    for b in range(n):
                        reward -= x[a] * Q[a, b] * x[b]
                for a in range(m):
                    for b in range(m):
                        reward -= u[a] * R[a, b] * u[b]
                total += disc * reward
                if not fc.step(h, u, t, dt, x_low, x_high, raw, flags, hidden, hidden_start,
                               memory, scratch, xn, err):
                    return s * M + i
                t = t + dt
                clock[0], clock[1] = t, clock[1] + 1.0
                for d in range(n):
                    x[d] = xn[d]
                disc *= gamma
            out[s, i] = total
    return S * M


def fmu_returns(problem: Problem, prototype: Policy, params: np.ndarray, x0: np.ndarray,
                steps: int, fmu: CompiledFMU,
                failure: object) -> np.ndarray | None:
    """Discounted returns (S, M) of the snapshots ``params`` (S, P, N) from ``x0`` (M, n)
    on the FMU, or None where the policy is not one this scorer acts for.

    ``failure(err)`` turns a recorded failure into the plant's exception
    (:meth:`lqrl.plants.fmu.FMUPlant.compiled_failure`), which is raised.
    """
    form = prototype.compiled()
    if form is None or not isinstance(prototype, RBFPolicy) or int(form.code) not in (
            kernels.MONOTONE, kernels.LQR_PLUS) or params.ndim != 3 or (
            params.shape[1:] != form.params.shape):
        return None
    centers, inv_widths, offsets, periods = prototype.grid.kernel_arrays()
    S, M = params.shape[0], x0.shape[0]
    out = np.empty((S, M))
    err = np.zeros(4)
    done = _rollouts(fmu.handle, fmu.hidden_start, fmu.memory, fmu.scratch, fmu.clock,
                     fmu.dt, fmu.state_low, fmu.state_high,
                     np.ascontiguousarray(x0, dtype=float), int(steps), float(problem.gamma),
                     np.ascontiguousarray(problem.Q, dtype=float),
                     np.ascontiguousarray(problem.R, dtype=float),
                     np.asarray(problem.input_low, dtype=float),
                     np.asarray(problem.input_high, dtype=float), int(form.code),
                     np.ascontiguousarray(params, dtype=float),
                     np.ascontiguousarray(form.gain, dtype=float),
                     np.asarray(prototype.input_low, dtype=float),
                     np.asarray(prototype.input_high, dtype=float),
                     centers, inv_widths, offsets, periods, out, err)
    if done < S * M:
        if int(err[1]) == F_IGNORED:
            from lqrl.errors import PlantError

            raise PlantError(f"the FMU did not take the initial state {x0[done % M]}: "
                             f"observed {float(err[3])} for state {int(err[2])} after "
                             "initialisation")
        raise failure(err)  # type: ignore[operator]
    return out
