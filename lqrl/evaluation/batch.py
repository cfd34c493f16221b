"""Compiled scoring: the rollouts of every snapshot from every initial state at once.

:func:`lqrl.evaluation.scoring.learning_curve` simulates ``S`` policy
snapshots from ``M`` initial states for ``K`` steps. On saturated (or, for
periodic states, wrapped) linear dynamics ``x' = A x + B u`` and a policy with
a compiled form (:meth:`lqrl.policies.Policy.compiled`), :func:`compiled_returns`
makes those ``S · M`` rollouts in numba, one call per step over all of them,
instead of one numpy pass per step that forms every RBF vector of every
rollout in memory.

Every operation is the one the numpy path makes, in the same order, so the
returns are the numpy path's to the last bit on the machines the order was
checked on: the RBF exponents are formed as
:meth:`lqrl.learning.basis.RBFGrid.factors` forms them and exponentiated by
numpy itself (its vectorised ``exp`` need not round as the C library's does),
the 1-D normalizers are summed in numpy's pairwise order, the products
``φᵀ(x) ϑ`` accumulate as :func:`numpy.einsum`'s two-lane, four-way unrolled
loop does, and the model step and the reward follow the BLAS products and
the ``einsum`` of :meth:`lqrl.problems.Problem.reward` (a fused multiply-add
chain, then a row-by-row sum). Elsewhere they agree to rounding.

Before it is trusted, the compiled policy's inputs at the initial states are
checked against :meth:`lqrl.policies.Policy.stacked_inputs` for the first and
the last snapshot; a policy whose compiled form says something else is scored
by the numpy path, with a :class:`RuntimeWarning` naming its class (the
compiled form is wrong).
"""

from __future__ import annotations

import warnings

import numpy as np

from lqrl.learning import kernels  # first: it points numba's cache out of site-packages
from lqrl.plants.capabilities import LinearDynamics
from lqrl.policies.base import Policy, RBFPolicy
from lqrl.problems.problem import Problem

# isort: split
import numba
from numba import types
from numba.extending import intrinsic

__all__ = ["compiled_returns"]

#: Rollouts of one snapshot processed together (the RBF vectors of a chunk stay in cache).
CHUNK = 64
#: Largest 1-D grid size whose normalizer sum the kernel reproduces (numpy's
#: pairwise summation is a plain 8-way unrolled loop up to this length).
MAX_AXIS = 128


@intrinsic
def _fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``a * b + c`` rounded once (LLVM's ``llvm.fma``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        from llvmlite import ir

        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _exponents(x: np.ndarray, t0: int, t1: int, centers: np.ndarray, widths: np.ndarray,
               offsets: np.ndarray, periods: np.ndarray,
               g: np.ndarray) -> None:  # pragma: no cover - compiled
    """``min_i e_i - e_i`` with ``e_i = ((x_d - c_i) / b_i)²`` into ``g[t0:t1]``, as
    :meth:`RBFGrid.factors` forms the argument of its ``exp``."""
    for t in range(t0, t1):
        for d in range(offsets.size - 1):
            lo, hi, per = offsets[d], offsets[d + 1], periods[d]
            emin = np.inf
            for i in range(lo, hi):
                diff = x[t, d] - centers[i]
                if per > 0.0:
                    diff = diff - per * np.floor(diff / per + 0.5)
                q = diff / widths[i]
                q = q * q
                g[t, i] = q
                if q < emin:
                    emin = q
            for i in range(lo, hi):
                g[t, i] = emin - g[t, i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _normalize(f: np.ndarray, lo: int, hi: int, r: np.ndarray,
               total: np.ndarray) -> None:  # pragma: no cover - compiled
    """Divide each column ``f[lo:hi, b]`` by its sum, summed in numpy's pairwise order
    (a plain loop below 8 terms, 8 interleaved partial sums up to 128)."""
    n = hi - lo
    if n < 8:
        for b in range(CHUNK):
            total[b] = 0.0
        for i in range(lo, hi):
            for b in range(CHUNK):
                total[b] += f[i, b]
    else:
        for j in range(8):
            for b in range(CHUNK):
                r[j, b] = f[lo + j, b]
        i = 8
        while i < n - (n % 8):
            for j in range(8):
                for b in range(CHUNK):
                    r[j, b] += f[lo + i + j, b]
            i += 8
        for b in range(CHUNK):
            total[b] = ((r[0, b] + r[1, b]) + (r[2, b] + r[3, b])) + (
                (r[4, b] + r[5, b]) + (r[6, b] + r[7, b]))
        while i < n:
            for b in range(CHUNK):
                total[b] += f[lo + i, b]
            i += 1
    for b in range(CHUNK):
        total[b] = 0.0 + total[b]
    for i in range(lo, hi):
        for b in range(CHUNK):
            f[i, b] = f[i, b] / total[b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _dot(phi: np.ndarray, w: np.ndarray, a0: np.ndarray, a1: np.ndarray,
         out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[b] = φ[:, b] · w`` for every column ``b``, accumulated as ``numpy.einsum``
    does: two lanes (even, odd entries), four pairs per pass, multiply then add."""
    n = w.size
    for b in range(CHUNK):
        a0[b] = 0.0
        a1[b] = 0.0
    i = 0
    while i + 8 <= n:
        w0, w1, w2, w3 = w[i], w[i + 1], w[i + 2], w[i + 3]
        w4, w5, w6, w7 = w[i + 4], w[i + 5], w[i + 6], w[i + 7]
        for b in range(CHUNK):
            a0[b] = phi[i, b] * w0 + (phi[i + 2, b] * w2 + (phi[i + 4, b] * w4 + (
                phi[i + 6, b] * w6 + a0[b])))
            a1[b] = phi[i + 1, b] * w1 + (phi[i + 3, b] * w3 + (phi[i + 5, b] * w5 + (
                phi[i + 7, b] * w7 + a1[b])))
        i += 8
    while i < n:
        for b in range(CHUNK):
            a0[b] = phi[i, b] * w[i] + a0[b]
        if i + 1 < n:
            for b in range(CHUNK):
                a1[b] = phi[i + 1, b] * w[i + 1] + a1[b]
        i += 2
    for b in range(CHUNK):
        out[b] = 0.0 + (a0[b] + a1[b])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _kron(f: np.ndarray, offsets: np.ndarray, one: np.ndarray,
          two: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The normalized RBF vectors ``⊗_d f_d`` (C order) of the columns, in ``one`` or
    ``two`` (returned): the running product times the next factor, as numpy forms it."""
    src, dst = one, two
    nd0 = offsets[1] - offsets[0]
    for i in range(nd0):
        for b in range(CHUNK):
            src[i, b] = f[i, b]
    length = nd0
    for d in range(1, offsets.size - 1):
        lo = offsets[d]
        nd = offsets[d + 1] - lo
        for i in range(length):
            for j in range(nd):
                for b in range(CHUNK):
                    dst[i * nd + j, b] = src[i, b] * f[lo + j, b]
        length *= nd
        src, dst = dst, src
    return src


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _matvec(M: np.ndarray, row: int, v: np.ndarray, t: int) -> float:  # pragma: no cover
    """``M[row] · v[t]`` as a BLAS product rounds it: a fused multiply-add chain."""
    s = v[t, 0] * M[row, 0]
    for e in range(1, M.shape[1]):
        s = _fma(v[t, e], M[row, e], s)
    return s


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _quadratic(v: np.ndarray, M: np.ndarray, t: int) -> float:  # pragma: no cover
    """``v[t]ᵀ M v[t]`` summed row by row, as :func:`numpy.einsum` does in
    :meth:`lqrl.problems.Problem.reward`."""
    total = 0.0
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(M.shape[1]):
            acc += (v[t, i] * M[i, j]) * v[t, j]
        total = total + acc
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step(g: np.ndarray, x: np.ndarray, u: np.ndarray, total: np.ndarray, disc: float,
          M: int, code: int, params: np.ndarray, gain: np.ndarray, actions: np.ndarray,
          p_low: np.ndarray, p_high: np.ndarray, u_low: np.ndarray, u_high: np.ndarray,
          A: np.ndarray, B: np.ndarray, x_low: np.ndarray, x_high: np.ndarray,
          wrap: np.ndarray, Q: np.ndarray, R: np.ndarray, centers: np.ndarray,
          widths: np.ndarray, offsets: np.ndarray, periods: np.ndarray,
          one: np.ndarray, two: np.ndarray) -> None:  # pragma: no cover - compiled
    """One step of every rollout ``t`` (snapshot ``t // M``).

    ``g[t]`` holds ``exp`` of the exponents of the state ``x[t]``; the step
    writes the inputs to ``u``, adds ``disc · ρ(x, u)`` to ``total``, moves
    ``x`` on and leaves the exponents of the new states in ``g``.
    """
    T, n = x.shape
    P = params.shape[1]
    m = u.shape[1]
    chunk = CHUNK
    G = g.shape[1]
    f = np.empty((G, chunk))
    r8 = np.empty((8, chunk))
    a0, a1 = np.empty(chunk), np.empty(chunk)
    val = np.empty((P, chunk))
    xn = np.empty(n)
    for s in range(T // M):
        for t0 in range(s * M, (s + 1) * M, chunk):
            t1 = min(t0 + chunk, (s + 1) * M)
            cnt = t1 - t0
            for b in range(cnt):                 # the chunk's factors as columns
                for i in range(G):
                    f[i, b] = g[t0 + b, i]
            for b in range(cnt, CHUNK):          # columns past the snapshot's states
                for i in range(G):
                    f[i, b] = 1.0
            for d in range(offsets.size - 1):
                _normalize(f, offsets[d], offsets[d + 1], r8, a0)
            phi = _kron(f, offsets, one, two)
            for p in range(P):
                _dot(phi, params[s, p], a0, a1, val[p])
            for b in range(cnt):
                t = t0 + b
                if code == kernels.GREEDY:
                    best, arg = val[0, b], 0
                    for p in range(1, P):
                        if val[p, b] > best:
                            best, arg = val[p, b], p
                    for j in range(m):
                        u[t, j] = min(max(actions[arg, j], u_low[j]), u_high[j])
                else:
                    for j in range(m):
                        v = val[j, b]
                        if code == kernels.LQR_PLUS:
                            v = v + _matvec(gain, j, x, t)
                        v = min(max(v, p_low[j]), p_high[j])
                        u[t, j] = min(max(v, u_low[j]), u_high[j])
                # the reward -xᵀQx - uᵀRu
                total[t] = total[t] + disc * (-_quadratic(x, Q, t) - _quadratic(u, R, t))
                for d in range(n):
                    xn[d] = _matvec(A, d, x, t) + _matvec(B, d, u, t)
                for d in range(n):
                    v = xn[d]
                    lo_d, hi_d = x_low[d], x_high[d]
                    if wrap[d]:
                        v = lo_d + (v - lo_d) % (hi_d - lo_d)
                        if v >= hi_d:
                            v = lo_d
                    else:
                        v = min(max(v, lo_d), hi_d)
                    x[t, d] = v
            _exponents(x, t0, t1, centers, widths, offsets, periods, g)


def _layout(policy: RBFPolicy) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(centers, widths, offsets, periods)`` of the policy's grid for the kernel."""
    grid = policy.grid
    sizes = np.asarray(grid.sizes, dtype=np.int64)
    return (np.ascontiguousarray(np.concatenate(grid.centers_1d), dtype=float),
            np.ascontiguousarray(np.repeat(grid.widths, sizes), dtype=float),
            np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            np.ascontiguousarray(grid.periods, dtype=float))


def compiled_returns(problem: Problem, prototype: Policy, params: np.ndarray,
                     actions: np.ndarray, x0: np.ndarray, steps: int,
                     dynamics: LinearDynamics,
                     wrap: np.ndarray | None = None) -> np.ndarray | None:
    """Discounted returns of every snapshot from every initial state, or None.

    Parameters
    ----------
    problem : Problem
        Reward, discount and input box (inputs are saturated to it).
    prototype : Policy
        The snapshots' kind and structure; its compiled form acts.
    params : ndarray, shape (S, P, N)
        The snapshots' parameters.
    actions : ndarray, shape (n_actions, m)
        The discrete actions of a greedy policy.
    x0 : ndarray, shape (M, n)
        Initial states (inside the dynamics' state box).
    steps : int
        Horizon ``K``.
    dynamics : LinearDynamics
        ``x' = A x + B u``, then clipped to the state box.
    wrap : ndarray of bool, shape (n,), optional
        States wrapped to ``[low, high)`` instead of clipped (periodic states).

    Returns
    -------
    ndarray, shape (S, M), or None
        None if the prototype has no compiled form, is not an RBF policy, has
        a grid axis longer than :data:`MAX_AXIS`, or its compiled form does not
        reproduce :meth:`~lqrl.policies.Policy.stacked_inputs` (then with a
        :class:`RuntimeWarning`).
    """
    form = prototype.compiled()
    if form is None or not isinstance(prototype, RBFPolicy) or params.ndim != 3 or (
            max(prototype.grid.sizes) > MAX_AXIS):
        return None
    code, _, gain = form
    if params.shape[1:] != form.params.shape:
        return None
    S, (M, n) = params.shape[0], x0.shape
    m = problem.ninputs
    centers, widths, offsets, periods = _layout(prototype)
    # a copy: with one snapshot the reshape is a view of x0, which may be read-only
    x = np.array(np.broadcast_to(x0, (S, M, n)).reshape(S * M, n), dtype=float, order="C")
    g = np.empty((S * M, centers.size))
    u = np.empty((S * M, m))
    total = np.zeros(S * M)
    one, two = np.empty((params.shape[2], CHUNK)), np.empty((params.shape[2], CHUNK))
    if wrap is None:
        wrap = np.zeros(n, dtype=np.bool_)
    fixed = (M, int(code), np.ascontiguousarray(params, dtype=float),
             np.ascontiguousarray(gain, dtype=float),
             np.ascontiguousarray(actions, dtype=float).reshape(-1, m),
             np.asarray(prototype.input_low, dtype=float),
             np.asarray(prototype.input_high, dtype=float),
             np.asarray(problem.input_low, dtype=float),
             np.asarray(problem.input_high, dtype=float),
             *(np.ascontiguousarray(a, dtype=float) for a in dynamics),
             np.ascontiguousarray(wrap, dtype=np.bool_),
             np.ascontiguousarray(problem.Q, dtype=float),
             np.ascontiguousarray(problem.R, dtype=float),
             centers, widths, offsets, periods, one, two)
    _exponents(x, 0, S * M, centers, widths, offsets, periods, g)
    disc, gamma = 1.0, problem.gamma
    for k in range(steps):
        np.exp(g, out=g)
        _step(g, x, u, total, disc, *fixed)
        if k == 0 and not _agrees(problem, prototype, params, x0, u.reshape(S, M, m)):
            cls = type(prototype)
            warnings.warn(f"{cls.__module__}.{cls.__qualname__}: the compiled form's inputs "
                          "are not those of stacked_inputs at the initial states; scoring "
                          "by the numpy path", RuntimeWarning, stacklevel=2)
            return None
        disc *= gamma
    return total.reshape(S, M)


def _agrees(problem: Problem, prototype: Policy, params: np.ndarray, x0: np.ndarray,
            u: np.ndarray) -> bool:
    """True if the kernel's first inputs are the policy's (first and last snapshot)."""
    pick = [0, params.shape[0] - 1]
    want = problem.saturate_input(prototype.stacked_inputs(
        params[pick], np.broadcast_to(x0, (2, *x0.shape))))
    return bool(np.allclose(u[pick], want, rtol=1e-9, atol=1e-12))
