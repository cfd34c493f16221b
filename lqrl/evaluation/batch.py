"""Compiled scoring: the rollouts of every snapshot from every initial state at once.

:func:`lqrl.evaluation.scoring.learning_curve` simulates ``S`` policy
snapshots from ``M`` initial states for ``K`` steps. On saturated (or, for
periodic states, wrapped) linear dynamics ``x' = A x + B u`` and a policy with
a compiled form (:meth:`lqrl.policies.Policy.compiled`), :func:`compiled_returns`
makes those ``S · M`` rollouts in numba, one call per step over all of them,
instead of one numpy pass per step that forms every RBF vector of every
rollout in memory.

Each snapshot's rollouts step in lock-step, 64 at a time: the 1-D factors of
each dimension once per rollout and step, the Kronecker product of all but
the last dimension, and the entries of the RBF vector formed eight at a time
inside the contraction with the parameters (never stored). A rollout whose
step left its state unchanged to the bit (clipped in a corner of the box, or
at a fixed point of the closed loop) would repeat that step to the horizon:
its return is finished with the same additions, without stepping. Blocks of
snapshots run on ``NUMBA_NUM_THREADS`` threads (the kernels release the GIL);
a snapshot's rollouts are all made in one thread, so the returns do not
depend on the number.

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

import itertools
import math
import warnings
from concurrent.futures import ThreadPoolExecutor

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
def _leading(f: np.ndarray, offsets: np.ndarray, one: np.ndarray,
             two: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The Kronecker product (C order) of the columns' factors of every dimension but the
    last, in ``one`` or ``two`` (returned); a single row of ones for one dimension.

    The running product times the next factor, as numpy forms the RBF vector, so
    that one more product with the last factor gives its entries to the bit."""
    src, dst = one, two
    for b in range(CHUNK):
        src[0, b] = 1.0
    length = 1
    for d in range(offsets.size - 2):
        lo = offsets[d]
        nd = offsets[d + 1] - lo
        if d == 0:
            for j in range(nd):
                for b in range(CHUNK):
                    dst[j, b] = f[lo + j, b]
        else:
            for i in range(length):
                for j in range(nd):
                    for b in range(CHUNK):
                        dst[i * nd + j, b] = src[i, b] * f[lo + j, b]
        length *= nd
        src, dst = dst, src
    return src


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _contract(f: np.ndarray, offsets: np.ndarray, lead: np.ndarray, w: np.ndarray,
              ph: np.ndarray, a0: np.ndarray, a1: np.ndarray,
              val: np.ndarray) -> None:  # pragma: no cover - compiled
    """``val[p, b] = φ[:, b] · w[p]`` with the RBF vector ``φ`` formed on the fly.

    Entry ``k`` of ``φ`` is ``lead[k // N_D] · f_D[k % N_D]`` (the Kronecker
    product's last factor), made eight at a time and never stored; each row
    ``p`` accumulates as ``numpy.einsum`` does: two lanes (even, odd entries),
    four pairs per pass, multiply then add."""
    P, n = w.shape
    D = offsets.size - 1
    lo = offsets[D - 1]
    nd = offsets[D] - lo
    for p in range(P):
        for b in range(CHUNK):
            a0[p, b] = 0.0
            a1[p, b] = 0.0
    i = 0
    while i + 8 <= n:
        for q in range(8):
            r, c = divmod(i + q, nd)
            for b in range(CHUNK):
                ph[q, b] = lead[r, b] * f[lo + c, b]
        for p in range(P):
            w0, w1, w2, w3 = w[p, i], w[p, i + 1], w[p, i + 2], w[p, i + 3]
            w4, w5, w6, w7 = w[p, i + 4], w[p, i + 5], w[p, i + 6], w[p, i + 7]
            for b in range(CHUNK):
                a0[p, b] = ph[0, b] * w0 + (ph[2, b] * w2 + (ph[4, b] * w4 + (
                    ph[6, b] * w6 + a0[p, b])))
                a1[p, b] = ph[1, b] * w1 + (ph[3, b] * w3 + (ph[5, b] * w5 + (
                    ph[7, b] * w7 + a1[p, b])))
        i += 8
    while i < n:
        for q in range(min(2, n - i)):
            r, c = divmod(i + q, nd)
            for b in range(CHUNK):
                ph[q, b] = lead[r, b] * f[lo + c, b]
        for p in range(P):
            for b in range(CHUNK):
                a0[p, b] = ph[0, b] * w[p, i] + a0[p, b]
            if i + 1 < n:
                for b in range(CHUNK):
                    a1[p, b] = ph[1, b] * w[p, i + 1] + a1[p, b]
        i += 2
    for p in range(P):
        for b in range(CHUNK):
            val[p, b] = 0.0 + (a0[p, b] + a1[p, b])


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
def _snapshot_step(s: int, k: int, g: np.ndarray, x: np.ndarray, u: np.ndarray,
                   total: np.ndarray, ids: np.ndarray, live: np.ndarray, out: np.ndarray,
                   discs: np.ndarray, M: int, code: int, params: np.ndarray,
                   gain: np.ndarray, actions: np.ndarray, p_low: np.ndarray,
                   p_high: np.ndarray, u_low: np.ndarray, u_high: np.ndarray, A: np.ndarray,
                   B: np.ndarray, x_low: np.ndarray, x_high: np.ndarray, wrap: np.ndarray,
                   Q: np.ndarray, R: np.ndarray, centers: np.ndarray, widths: np.ndarray,
                   offsets: np.ndarray, periods: np.ndarray) -> None:  # pragma: no cover
    """Step ``k`` of snapshot ``s``'s live rollouts: slots ``s M`` to ``s M + live[s]``.

    Slot ``t`` holds rollout ``ids[t]``; ``g[t]`` holds ``exp`` of the
    exponents of its state ``x[t]``. The step writes the inputs to
    ``u[ids[t]]``, adds ``discs[k] · ρ(x, u)`` to ``total[t]``, moves ``x`` on
    and leaves the exponents of the new states in ``g``. A rollout whose state
    the step left unchanged (to the bit: clipped in a corner of the box, or at
    a fixed point of the closed loop) repeats this step's reward to the
    horizon; its return is finished in ``out[ids[t]]`` with the same
    additions, and the live slots are compacted, in order.
    """
    n = x.shape[1]
    G = g.shape[1]
    P = params.shape[1]
    m = u.shape[1]
    f = np.empty((G, CHUNK))
    r8 = np.empty((8, CHUNK))
    a0, a1 = np.empty((P, CHUNK)), np.empty((P, CHUNK))
    ph = np.empty((8, CHUNK))
    val = np.empty((P, CHUNK))
    lead_rows = max(1, params.shape[2] // (offsets[-1] - offsets[-2]))
    one, two = np.empty((lead_rows, CHUNK)), np.empty((lead_rows, CHUNK))
    xn = np.empty(n)
    base, count = s * M, live[s]
    still = np.zeros(count, dtype=np.bool_)
    reward = np.empty(count)
    for t0 in range(base, base + count, CHUNK):
        t1 = min(t0 + CHUNK, base + count)
        cnt = t1 - t0
        for b in range(cnt):                 # the chunk's factors as columns
            for i in range(G):
                f[i, b] = g[t0 + b, i]
        for b in range(cnt, CHUNK):          # columns past the snapshot's states
            for i in range(G):
                f[i, b] = 1.0
        for d in range(offsets.size - 1):
            _normalize(f, offsets[d], offsets[d + 1], r8, a0[0])
        lead = _leading(f, offsets, one, two)
        _contract(f, offsets, lead, params[s], ph, a0, a1, val)
        for b in range(cnt):
            t = t0 + b
            r = ids[t]
            if code == kernels.GREEDY:
                best, arg = val[0, b], 0
                for p in range(1, P):
                    if val[p, b] > best:
                        best, arg = val[p, b], p
                for j in range(m):
                    u[r, j] = min(max(actions[arg, j], u_low[j]), u_high[j])
            else:
                for j in range(m):
                    v = val[j, b]
                    if code == kernels.LQR_PLUS:
                        v = v + _matvec(gain, j, x, t)
                    v = min(max(v, p_low[j]), p_high[j])
                    u[r, j] = min(max(v, u_low[j]), u_high[j])
            # the reward -xᵀQx - uᵀRu
            rho = -_quadratic(x, Q, t) - _quadratic(u, R, r)
            reward[t - base] = rho
            total[t] = total[t] + discs[k] * rho
            for d in range(n):
                xn[d] = _matvec(A, d, x, t) + _matvec(B, d, u, r)
            same = True
            for d in range(n):
                v = xn[d]
                lo_d, hi_d = x_low[d], x_high[d]
                if wrap[d]:
                    v = lo_d + (v - lo_d) % (hi_d - lo_d)
                    if v >= hi_d:
                        v = lo_d
                else:
                    v = min(max(v, lo_d), hi_d)
                # equal, zeros of one sign too: the next step repeats this one to the bit
                same = same and v == x[t, d] and (
                    math.copysign(1.0, v) == math.copysign(1.0, x[t, d]))
                x[t, d] = v
            still[t - base] = same
        _exponents(x, t0, t1, centers, widths, offsets, periods, g)
    # finish the rollouts that stand still, keep the others in order
    w = base
    for t in range(base, base + count):
        if still[t - base]:
            acc, rho = total[t], reward[t - base]
            for j in range(k + 1, discs.size):
                acc = acc + discs[j] * rho
            out[ids[t]] = acc
        else:
            if w != t:
                ids[w] = ids[t]
                total[w] = total[t]
                for d in range(n):
                    x[w, d] = x[t, d]
                for i in range(G):
                    g[w, i] = g[t, i]
            w += 1
    live[s] = w - base


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step(k: int, s0: int, s1: int, g: np.ndarray, x: np.ndarray, u: np.ndarray,
          total: np.ndarray, ids: np.ndarray, live: np.ndarray, out: np.ndarray,
          discs: np.ndarray, M: int, code: int, params: np.ndarray, gain: np.ndarray,
          actions: np.ndarray, p_low: np.ndarray, p_high: np.ndarray, u_low: np.ndarray,
          u_high: np.ndarray, A: np.ndarray, B: np.ndarray, x_low: np.ndarray,
          x_high: np.ndarray, wrap: np.ndarray, Q: np.ndarray, R: np.ndarray,
          centers: np.ndarray, widths: np.ndarray, offsets: np.ndarray,
          periods: np.ndarray) -> None:  # pragma: no cover - compiled
    """:func:`_snapshot_step` of snapshots ``s0`` to ``s1``, one after the other (without
    the GIL: blocks of snapshots run on threads)."""
    for s in range(s0, s1):
        if live[s]:
            _snapshot_step(s, k, g, x, u, total, ids, live, out, discs, M, code, params,
                           gain, actions, p_low, p_high, u_low, u_high, A, B, x_low, x_high,
                           wrap, Q, R, centers, widths, offsets, periods)


def _layout(policy: RBFPolicy) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(centers, widths, offsets, periods)`` of the policy's grid for the kernel."""
    grid = policy.grid
    sizes = np.asarray(grid.sizes, dtype=np.int64)
    return (np.ascontiguousarray(np.concatenate(grid.centers_1d), dtype=float),
            np.ascontiguousarray(np.repeat(grid.widths, sizes), dtype=float),
            np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            np.ascontiguousarray(grid.periods, dtype=float))


def _discounts(gamma: float, steps: int) -> np.ndarray:
    """``γ^k`` for ``k < steps`` as repeated products (``d ← d γ`` from 1)."""
    out = np.empty(steps)
    d = 1.0
    for k in range(steps):
        out[k] = d
        d *= gamma
    return out


def compiled_returns(problem: Problem, prototype: Policy, params: np.ndarray,
                     actions: np.ndarray, x0: np.ndarray, steps: int,
                     dynamics: LinearDynamics,
                     wrap: np.ndarray | None = None) -> np.ndarray | None:
    """Discounted returns of every snapshot from every initial state, or None.

    Blocks of snapshots run on as many threads as numba's setting
    ``NUMBA_NUM_THREADS`` says (the kernels release the GIL); each snapshot's
    rollouts are made in one thread, so the returns are the same for any
    number.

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
    out = np.zeros(S * M)
    ids = np.arange(S * M)                      # slot -> rollout (slots compact as they end)
    live = np.full(S, M, dtype=np.int64)
    if wrap is None:
        wrap = np.zeros(n, dtype=np.bool_)
    fixed = (_discounts(problem.gamma, steps), M, int(code),
             np.ascontiguousarray(params, dtype=float),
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
             centers, widths, offsets, periods)
    _exponents(x, 0, S * M, centers, widths, offsets, periods, g)

    def advance(block: tuple[int, int], k0: int, k1: int) -> None:
        """Steps ``k0`` to ``k1`` of the snapshots ``block[0]`` to ``block[1]``."""
        s0, s1 = block
        for k in range(k0, k1):
            if live[s0:s1].sum() == (s1 - s0) * M:
                rows = g[s0 * M:s1 * M]
                np.exp(rows, out=rows)
            elif live[s0:s1].any():
                for s in range(s0, s1):
                    rows = g[s * M:s * M + live[s]]
                    np.exp(rows, out=rows)
            else:
                return
            _step(k, s0, s1, g, x, u, total, ids, live, out, *fixed)

    advance((0, S), 0, min(1, steps))
    if steps and not _agrees(problem, prototype, params, x0, u.reshape(S, M, m)):
        cls = type(prototype)
        warnings.warn(f"{cls.__module__}.{cls.__qualname__}: the compiled form's inputs "
                      "are not those of stacked_inputs at the initial states; scoring "
                      "by the numpy path", RuntimeWarning, stacklevel=2)
        return None
    threads = min(int(numba.config.NUMBA_NUM_THREADS), S)  # read: launches no threads
    if threads > 1:        # blocks of a few snapshots, taken by the threads as they finish
        edges = np.linspace(0, S, min(S, 4 * threads) + 1).round().astype(int)
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(lambda b: advance(b, 1, steps), itertools.pairwise(edges)))
    else:
        advance((0, S), 1, steps)
    for s in range(S):                          # the rollouts that ran to the horizon
        slots = slice(s * M, s * M + live[s])
        out[ids[slots]] = total[slots]
    return out.reshape(S, M)


def _agrees(problem: Problem, prototype: Policy, params: np.ndarray, x0: np.ndarray,
            u: np.ndarray) -> bool:
    """True if the kernel's first inputs are the policy's (first and last snapshot)."""
    pick = [0, params.shape[0] - 1]
    want = problem.saturate_input(prototype.stacked_inputs(
        params[pick], np.broadcast_to(x0, (2, *x0.shape))))
    return bool(np.allclose(u[pick], want, rtol=1e-9, atol=1e-12))
