"""The per-step control loop compiled with numba, for a linear plant.

Between two events of a run (an improvement, a snapshot, a trial start) the
learner only acts: evaluate the policy at the state, apply the action to the
plant, store the transition. In Python the interpreter, not the arithmetic,
dominates that cost. :func:`run_segment` does those steps in compiled code, for a
:class:`~lqrl.plants.LinearPlant` and the two policies of the paper:

* ``GREEDY``: ``argmax_a φᵀ(x) θ_a``, ties to the first action (Algorithm 1);
* ``MONOTONE``: ``φᵀ(x) ϑ_j`` per input, saturated to the input box, then the
  nearest discrete action, ties to the first (Algorithm 2, lines 5 and 7);
* ``LQR_PLUS``: as ``MONOTONE`` with ``L_j x + φᵀ(x) ϑ_j`` (an LQR gain plus a
  learned RBF correction).

Periodic state dimensions (``periods[d] > 0``) measure the distance to a
centre the short way round the circle, as :class:`lqrl.learning.basis.RBFGrid`
does.

The RBF vector is formed as :meth:`lqrl.learning.basis.RBFGrid.__call__` does (per
dimension shifted, normalized Gaussians, then their Kronecker product in C
order), so actions agree with the numpy path up to floating-point rounding.
The loop also returns what LSTD-Q needs of each transition (``φ(x)``,
``φ(x')`` and the policy's action at ``x'``), which it computes anyway to act.
Everything random is drawn by the caller, in the documented order; the
kernel only reads it. Other plants (FMUs) and the asynchronous loop run the
same steps in Python.

Compiled once per machine and state of lqrl's sources, and cached in the
user's cache directory (:mod:`lqrl._numba_cache`), never inside the installed
package; the first run pays the compilation.
"""

from __future__ import annotations

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
import numba
import numpy as np

from lqrl.plants import fmu_compiled

__all__ = ["GREEDY", "LQR_PLUS", "MONOTONE", "features", "rbf_vector", "run_segment",
           "run_segment_fmu"]

from lqrl.policies.base import GREEDY, LQR_PLUS, MONOTONE  # the policies' compiled codes


@numba.njit(cache=True, nogil=True)
def rbf_vector(x: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray,
               offsets: np.ndarray, periods: np.ndarray,
               out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Normalized RBF values of one state into ``out`` (N,).

    ``centers``/``inv_widths`` hold all 1-D centres and inverse widths, the
    centres of dimension ``d`` at ``offsets[d]:offsets[d + 1]``; ``periods[d]``
    is the period of a periodic dimension, 0 for the others.
    """
    out[0] = 1.0
    length = 1
    for d in range(offsets.size - 1):
        lo, hi = offsets[d], offsets[d + 1]
        nd = hi - lo
        period = periods[d]
        g = np.empty(nd)                        # the squared exponents, then the factors
        emin = np.inf
        for i in range(nd):
            diff = x[d] - centers[lo + i]
            if period > 0.0:
                diff -= period * np.floor(diff / period + 0.5)
            e = diff * inv_widths[lo + i]
            g[i] = e * e
            if g[i] < emin:
                emin = g[i]
        total = 0.0
        for i in range(nd):
            g[i] = np.exp(emin - g[i])
            total += g[i]
        for i in range(nd):
            g[i] /= total
        for i in range(length - 1, -1, -1):     # in place, backwards: Kronecker product
            v = out[i]
            for j in range(nd):
                out[i * nd + j] = v * g[j]
        length *= nd


@numba.njit(cache=True, nogil=True)
def _policy_action(phi: np.ndarray, x: np.ndarray, kind: int, params: np.ndarray,
                   gain: np.ndarray, actions: np.ndarray, u_low: np.ndarray,
                   u_high: np.ndarray, u: np.ndarray) -> int:  # pragma: no cover - compiled
    """Discrete action index of the policy at the state ``x`` with RBF values ``phi``."""
    if kind == GREEDY:
        best, arg = -np.inf, 0
        for a in range(params.shape[0]):
            q = 0.0
            for i in range(phi.size):
                q += params[a, i] * phi[i]
            if q > best:
                best, arg = q, a
        return arg
    for j in range(params.shape[0]):
        v = 0.0
        for i in range(phi.size):
            v += params[j, i] * phi[i]
        if kind == LQR_PLUS:
            lx = 0.0
            for d in range(x.size):
                lx += gain[j, d] * x[d]
            v = lx + v
        u[j] = min(max(v, u_low[j]), u_high[j])
    best, arg = np.inf, 0
    for a in range(actions.shape[0]):
        dist = 0.0
        for j in range(actions.shape[1]):
            diff = u[j] - actions[a, j]
            dist += diff * diff
        if dist < best:
            best, arg = dist, a
    return arg


@numba.njit(cache=True, nogil=True)
def _step_action(k: int, explore: np.ndarray, random_actions: np.ndarray,
                 a_next: np.ndarray, phi0: np.ndarray, x: np.ndarray, kind: int,
                 params: np.ndarray, gain: np.ndarray, actions: np.ndarray,
                 u_low: np.ndarray, u_high: np.ndarray,
                 u: np.ndarray) -> int:  # pragma: no cover - compiled
    """The action index of step ``k`` of a segment: the random one if ``explore[k]``,
    else the policy's (at step 0 computed here, later the one computed a step ago)."""
    if explore[k]:
        return random_actions[k]
    if k > 0:
        return a_next[k - 1]
    return _policy_action(phi0, x, kind, params, gain, actions, u_low, u_high, u)


@numba.njit(cache=True, nogil=True)
def _after_step(k: int, steps: int, x: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray,
                offsets: np.ndarray, periods: np.ndarray, kind: int, params: np.ndarray,
                gain: np.ndarray, actions: np.ndarray, u_low: np.ndarray, u_high: np.ndarray,
                u: np.ndarray, phi: np.ndarray, phi_next: np.ndarray,
                a_next: np.ndarray) -> None:  # pragma: no cover - compiled
    """What LSTD-Q needs of step ``k`` (of ``steps``) that reached ``x``: ``φ(x)``,
    the policy's action at ``x``, and ``φ(x)`` as the next step's features."""
    rbf_vector(x, centers, inv_widths, offsets, periods, phi_next[k])
    a_next[k] = _policy_action(phi_next[k], x, kind, params, gain, actions, u_low, u_high, u)
    if k + 1 < steps:
        phi[k + 1, :] = phi_next[k, :]


@numba.njit(cache=True, nogil=True)
def run_segment(x0: np.ndarray, A: np.ndarray, B: np.ndarray, x_low: np.ndarray,
                x_high: np.ndarray, actions: np.ndarray, explore: np.ndarray,
                random_actions: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray,
                offsets: np.ndarray, periods: np.ndarray, kind: int, params: np.ndarray,
                gain: np.ndarray, u_low: np.ndarray,
                u_high: np.ndarray, xs: np.ndarray, aa: np.ndarray, xn: np.ndarray,
                phi: np.ndarray, phi_next: np.ndarray,
                a_next: np.ndarray) -> None:  # pragma: no cover - compiled
    """``len(aa)`` steps of ``x' = sat(A x + B u_a)`` from ``x0`` under the policy.

    Step ``k`` takes ``random_actions[k]`` if ``explore[k]``, else the policy's
    action; it writes the state, the action index and the next state to
    ``xs[k]``, ``aa[k]`` and ``xn[k]``, and what LSTD-Q needs of the
    transition to ``phi[k]`` (``φ(x)``), ``phi_next[k]`` (``φ(x')``) and
    ``a_next[k]`` (the policy's action at ``x'``).
    """
    n, m = B.shape
    u = np.empty(m)
    x = x0.copy()
    rbf_vector(x, centers, inv_widths, offsets, periods, phi[0])
    for k in range(aa.size):
        a = _step_action(k, explore, random_actions, a_next, phi[0], x, kind, params, gain,
                         actions, u_low, u_high, u)
        for d in range(n):
            xs[k, d] = x[d]
        for d in range(n):
            v = 0.0
            for e in range(n):
                v += A[d, e] * x[e]
            for j in range(m):
                v += B[d, j] * actions[a, j]
            xn[k, d] = min(max(v, x_low[d]), x_high[d])
        for d in range(n):
            x[d] = xn[k, d]
        aa[k] = a
        _after_step(k, aa.size, x, centers, inv_widths, offsets, periods, kind, params, gain,
                    actions, u_low, u_high, u, phi, phi_next, a_next)


@numba.njit(cache=True, nogil=True)
def features(xs: np.ndarray, xn: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray,
             offsets: np.ndarray, periods: np.ndarray, kind: int, params: np.ndarray,
             gain: np.ndarray, actions: np.ndarray,
             u_low: np.ndarray, u_high: np.ndarray, phi: np.ndarray, phi_next: np.ndarray,
             a_next: np.ndarray) -> None:  # pragma: no cover - compiled
    """``phi``, ``phi_next`` and ``a_next`` of logged transitions, as
    :func:`run_segment` computes them (the same functions: the same bits)."""
    u = np.empty(u_low.size)
    for k in range(xs.shape[0]):
        rbf_vector(xs[k], centers, inv_widths, offsets, periods, phi[k])
        rbf_vector(xn[k], centers, inv_widths, offsets, periods, phi_next[k])
        a_next[k] = _policy_action(phi_next[k], xn[k], kind, params, gain, actions, u_low,
                                   u_high, u)


@numba.njit(cache=True)
def run_segment_fmu(x0: np.ndarray, handle: np.ndarray, hidden_start: np.ndarray,
                    clock: np.ndarray, memory: np.ndarray, scratch: np.ndarray, dt: float,
                    x_low: np.ndarray, x_high: np.ndarray,
                    actions: np.ndarray, explore: np.ndarray, random_actions: np.ndarray,
                    centers: np.ndarray, inv_widths: np.ndarray, offsets: np.ndarray,
                    periods: np.ndarray, kind: int, params: np.ndarray, gain: np.ndarray,
                    u_low: np.ndarray, u_high: np.ndarray, xs: np.ndarray, aa: np.ndarray,
                    xn: np.ndarray, phi: np.ndarray, phi_next: np.ndarray,
                    a_next: np.ndarray, err: np.ndarray) -> int:  # pragma: no cover - compiled
    """:func:`run_segment` on an FMU: each step is :func:`lqrl.plants.fmu_compiled.step`.

    ``clock`` holds the plant's simulated time and step count, advanced as
    :meth:`lqrl.plants.fmu.FMUPlant.step` advances them; ``memory`` and
    ``scratch`` are the model-exchange integrator's. Returns the steps
    made: all of them, or the index of the step that failed (``err`` says
    how; a failure of the re-initialisation after a clipped step has advanced
    the clock, as the plant's own step does).
    """
    n = x0.size
    m = actions.shape[1]
    u, ua = np.empty(m), np.empty(m)
    raw, flags = np.empty(handle[fmu_compiled.NX]), np.zeros(16, dtype=np.uint8)
    hidden = np.empty(max(handle[fmu_compiled.NH], 1))
    out = np.empty(n)
    x = x0.copy()
    rbf_vector(x, centers, inv_widths, offsets, periods, phi[0])
    for k in range(aa.size):
        a = _step_action(k, explore, random_actions, a_next, phi[0], x, kind, params, gain,
                         actions, u_low, u_high, u)
        for j in range(m):
            ua[j] = actions[a, j]
        t = clock[0]
        if not fmu_compiled.step(handle, ua, t, dt, x_low, x_high, raw, flags, hidden,
                                 hidden_start, memory, scratch, out, err):
            if fmu_compiled.after_period(err):
                clock[0], clock[1] = t + dt, clock[1] + 1
            return k
        clock[0], clock[1] = t + dt, clock[1] + 1
        for d in range(n):
            xs[k, d] = x[d]
            xn[k, d] = out[d]
            x[d] = out[d]
        aa[k] = a
        _after_step(k, aa.size, x, centers, inv_widths, offsets, periods, kind, params, gain,
                    actions, u_low, u_high, u, phi, phi_next, a_next)
    return aa.size
