"""Compiled scoring: the rollouts of every snapshot from every initial state at once.

:func:`lqrl.evaluation.scoring.learning_curve` simulates ``S`` policy
snapshots from ``M`` initial states for ``K`` steps. On saturated (or, for
periodic states, wrapped) linear dynamics ``x' = A x + B u`` and a policy with
a compiled form (:meth:`lqrl.policies.Policy.compiled`), :func:`compiled_returns`
makes those ``S · M`` rollouts in numba, a block of them to the horizon in one
call, instead of one numpy pass per step that forms every RBF vector of every
rollout in memory.

A block's rollouts step in lock-step, :data:`~lqrl.evaluation.tiles.LANES` at
a time: the policy's rows by :func:`lqrl.evaluation.tiles.tile_rows` (the RBF
features by their product structure, never the ``N``-vector), then the
input, the reward and the model step of every lane in loops over the lanes.
A rollout whose step left its state unchanged to the bit (clipped in a corner
of the box, or at a fixed point of the closed loop) would repeat that step to
the horizon: its return is finished with the same additions, without
stepping.

The work is split into blocks of (snapshot, initial states) (:func:`split`)
and the blocks run on ``NUMBA_NUM_THREADS`` threads (the kernels release the
GIL), several blocks per snapshot when the snapshots are too few to keep
every thread busy. A rollout's arithmetic does not depend on the block, the
lanes or the thread it runs in, so the returns are the same bits for any
number of threads. Every operation is the numpy path's
(:meth:`lqrl.policies.Policy.stacked_inputs` step by step), in its order: the
policy's rows as :mod:`lqrl.evaluation.tiles` says, the model step and the
reward as the BLAS products (a fused multiply-add chain) and the ``einsum``
of :meth:`lqrl.problems.Problem.reward` (row by row) round them. So the
returns are the numpy path's to the bit where the scorer's ``exp`` is
numpy's (:func:`exp_is_numpys`), and agree to rounding elsewhere.

Before it is trusted, the compiled policy's inputs at the initial states are
checked against :meth:`lqrl.policies.Policy.stacked_inputs` for the first and
the last snapshot; a policy whose compiled form says something else is scored
by the numpy path, with a :class:`RuntimeWarning` naming its class (the
compiled form is wrong).
"""

from __future__ import annotations

import functools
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

from lqrl.evaluation.tiles import LANES, MAX_AXIS, exp_matches_numpy, fma, scratch, tile_rows

__all__ = ["compiled_returns", "exp_is_numpys", "split"]

#: Blocks per thread when the snapshots are too few to keep every thread busy.
BLOCKS_PER_THREAD = 4


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _matvec(M: np.ndarray, row: int, v: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``out[b] = M[row] · v[:, b]`` for every lane, as a BLAS product rounds it: a fused
    multiply-add chain."""
    lanes = v.shape[1]
    for b in range(lanes):
        out[b] = v[0, b] * M[row, 0]
    for e in range(1, M.shape[1]):
        me = M[row, e]
        for b in range(lanes):
            out[b] = fma(v[e, b], me, out[b])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _quadratic(v: np.ndarray, M: np.ndarray, acc: np.ndarray,
               out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[b] = v[:, b]ᵀ M v[:, b]`` for every lane, summed row by row as
    :func:`numpy.einsum` does in :meth:`lqrl.problems.Problem.reward`."""
    lanes = v.shape[1]
    for b in range(lanes):
        out[b] = 0.0
    for i in range(M.shape[0]):
        for b in range(lanes):
            acc[b] = 0.0
        for j in range(M.shape[1]):
            mij = M[i, j]
            for b in range(lanes):
                acc[b] += (v[i, b] * mij) * v[j, b]
        for b in range(lanes):
            out[b] = out[b] + acc[b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inputs_of_rows(rows: np.ndarray, xt: np.ndarray, code: int, gain: np.ndarray,
                    actions: np.ndarray, p_low: np.ndarray, p_high: np.ndarray,
                    u_low: np.ndarray, u_high: np.ndarray, arg: np.ndarray, s: np.ndarray,
                    ut: np.ndarray) -> None:  # pragma: no cover - compiled
    """The saturated inputs ``ut[:, b]`` of every lane from its rows: the first largest
    row's action (greedy), or each row plus ``gain · x`` clipped to the policy's and
    then the problem's input box."""
    lanes = rows.shape[1]
    m = ut.shape[0]
    if code == kernels.GREEDY:
        best = s
        for b in range(lanes):
            best[b] = rows[0, b]
            arg[b] = 0
        for p in range(1, rows.shape[0]):
            for b in range(lanes):
                if rows[p, b] > best[b]:
                    best[b] = rows[p, b]
                    arg[b] = p
        for j in range(m):
            lo, hi = u_low[j], u_high[j]
            for b in range(lanes):
                ut[j, b] = min(max(actions[arg[b], j], lo), hi)
    else:
        for j in range(m):
            if code == kernels.LQR_PLUS:
                _matvec(gain, j, xt, s)
                for b in range(lanes):
                    s[b] = rows[j, b] + s[b]
            else:
                for b in range(lanes):
                    s[b] = rows[j, b]
            plo, phi, lo, hi = p_low[j], p_high[j], u_low[j], u_high[j]
            for b in range(lanes):
                ut[j, b] = min(max(min(max(s[b], plo), phi), lo), hi)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gather(x: np.ndarray, t0: int, count: int, xt: np.ndarray) -> None:  # pragma: no cover
    """States ``x[t0:t0 + count]`` as the columns of ``xt``; the lanes past them copy
    the first (their rows are computed and never read)."""
    for b in range(LANES):
        src = t0 + b if b < count else t0
        for d in range(x.shape[1]):
            xt[d, b] = x[src, d]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inputs(x: np.ndarray, w: np.ndarray, code: int, gain: np.ndarray, actions: np.ndarray,
            p_low: np.ndarray, p_high: np.ndarray, u_low: np.ndarray, u_high: np.ndarray,
            centers: np.ndarray, widths: np.ndarray, offsets: np.ndarray,
            periods: np.ndarray, table: bool, out: np.ndarray) -> None:  # pragma: no cover
    """The saturated inputs ``out[t]`` of one snapshot (weights ``w``) at states ``x[t]``."""
    M, n = x.shape
    m = out.shape[1]
    xt = np.empty((n, LANES))
    sc = scratch(centers.size, w.shape[1], offsets[-1] - offsets[-2], w.shape[0])
    rows, ut = np.empty((w.shape[0], LANES)), np.empty((m, LANES))
    arg, s = np.empty(LANES, dtype=np.int64), np.empty(LANES)
    for t0 in range(0, M, LANES):
        count = min(LANES, M - t0)
        _gather(x, t0, count, xt)
        tile_rows(xt, w, centers, widths, offsets, periods, table, sc, rows)
        _inputs_of_rows(rows, xt, code, gain, actions, p_low, p_high, u_low, u_high, arg, s,
                        ut)
        for b in range(count):
            for j in range(m):
                out[t0 + b, j] = ut[j, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _model_step(xt: np.ndarray, ut: np.ndarray, A: np.ndarray, B: np.ndarray,
                x_low: np.ndarray, x_high: np.ndarray, wrap: np.ndarray, Q: np.ndarray,
                R: np.ndarray, s0: np.ndarray, s1: np.ndarray, s2: np.ndarray,
                rho: np.ndarray, xn: np.ndarray,
                same: np.ndarray) -> None:  # pragma: no cover - compiled
    """Every lane's reward ``rho = -xᵀQx - uᵀRu``, next state ``xn`` (``A x + B u``
    clipped, or wrapped) and whether it is the state itself to the bit (zeros of
    one sign too: the next step would repeat this one). ``s0`` to ``s2`` are
    scratch, each its own allocation (so that the loops vectorise)."""
    lanes = xt.shape[1]
    _quadratic(xt, Q, s0, s1)
    _quadratic(ut, R, s0, s2)
    for b in range(lanes):
        rho[b] = -s1[b] - s2[b]
        same[b] = True
    for d in range(xt.shape[0]):
        _matvec(A, d, xt, s0)
        _matvec(B, d, ut, s1)
        lo_d, hi_d = x_low[d], x_high[d]
        if wrap[d]:
            for b in range(lanes):
                v = lo_d + ((s0[b] + s1[b]) - lo_d) % (hi_d - lo_d)
                xn[d, b] = lo_d if v >= hi_d else v
        else:
            for b in range(lanes):
                xn[d, b] = min(max(s0[b] + s1[b], lo_d), hi_d)
        for b in range(lanes):
            v, old = xn[d, b], xt[d, b]
            same[b] = same[b] and v == old and (
                math.copysign(1.0, v) == math.copysign(1.0, old))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rollouts(x0: np.ndarray, out: np.ndarray, discs: np.ndarray, code: int, w: np.ndarray,
              gain: np.ndarray, actions: np.ndarray, p_low: np.ndarray, p_high: np.ndarray,
              u_low: np.ndarray, u_high: np.ndarray, A: np.ndarray, B: np.ndarray,
              x_low: np.ndarray, x_high: np.ndarray, wrap: np.ndarray, Q: np.ndarray,
              R: np.ndarray, centers: np.ndarray, widths: np.ndarray,
              offsets: np.ndarray, periods: np.ndarray,
              table: bool) -> None:  # pragma: no cover - compiled
    """The discounted returns ``out[t]`` of one snapshot (weights ``w``) from the
    states ``x0[t]``, ``discs.size`` steps each.

    The live rollouts are kept in order at the front of ``x``; each step the
    ones whose state the step left unchanged (to the bit: zeros of one sign
    too) repeat this step's reward to the horizon, which finishes their return
    with the same additions, and leave.
    """
    M, n = x0.shape
    m = u_low.size
    x = x0.copy()
    total = np.zeros(M)
    ids = np.arange(M)
    still = np.zeros(M, dtype=np.bool_)
    reward = np.empty(M)
    xt, xn = np.empty((n, LANES)), np.empty((n, LANES))
    sc = scratch(centers.size, w.shape[1], offsets[-1] - offsets[-2], w.shape[0])
    rows, ut = np.empty((w.shape[0], LANES)), np.empty((m, LANES))
    arg = np.empty(LANES, dtype=np.int64)
    s0, s1, s2 = np.empty(LANES), np.empty(LANES), np.empty(LANES)
    rho, same = np.empty(LANES), np.empty(LANES, dtype=np.bool_)
    live = M
    for k in range(discs.size):
        if live == 0:
            break
        dk = discs[k]
        for t0 in range(0, live, LANES):
            count = min(LANES, live - t0)
            _gather(x, t0, count, xt)
            tile_rows(xt, w, centers, widths, offsets, periods, table, sc, rows)
            _inputs_of_rows(rows, xt, code, gain, actions, p_low, p_high, u_low, u_high,
                            arg, s0, ut)
            _model_step(xt, ut, A, B, x_low, x_high, wrap, Q, R, s0, s1, s2, rho, xn, same)
            for b in range(count):
                t = t0 + b
                reward[t] = rho[b]
                total[t] = total[t] + dk * rho[b]
                still[t] = same[b]
                for d in range(n):
                    x[t, d] = xn[d, b]
        kept = 0
        for t in range(live):
            if still[t]:
                ret, r = total[t], reward[t]
                for j in range(k + 1, discs.size):
                    ret = ret + discs[j] * r
                out[ids[t]] = ret
            else:
                if kept != t:
                    ids[kept] = ids[t]
                    total[kept] = total[t]
                    for d in range(n):
                        x[kept, d] = x[t, d]
                kept += 1
        live = kept
    for t in range(live):                       # the rollouts that ran to the horizon
        out[ids[t]] = total[t]


def _layout(policy: RBFPolicy) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(centers, widths, offsets, periods)`` of the policy's grid for the kernels: every
    1-D centre and its width, dimension ``d``'s at ``offsets[d]:offsets[d + 1]``."""
    grid = policy.grid
    sizes = np.asarray(grid.sizes, dtype=np.int64)
    return (np.ascontiguousarray(np.concatenate(grid.centers_1d), dtype=float),
            np.ascontiguousarray(np.repeat(grid.widths, sizes), dtype=float),
            np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            np.ascontiguousarray(grid.periods, dtype=float))


def _owned(a: np.ndarray, dtype: type | None = None) -> np.ndarray:
    """A writable C-ordered copy (one compiled signature, whatever the caller's flags)."""
    return np.array(a, dtype=dtype, order="C")


@functools.cache
def _table_exp() -> bool:
    """True if the kernels' table ``exp`` is numpy's here (probed once per process)."""
    return exp_matches_numpy(table=True)


@functools.cache
def exp_is_numpys() -> bool:
    """True if the scorer's ``exp`` gives :func:`numpy.exp`'s bits here (the table's, or
    the C library's where the table's does not), so that its returns are the numpy
    path's to the bit; False where numpy has its own vectorised ``exp`` (AVX-512),
    and the returns agree to rounding."""
    return _table_exp() or exp_matches_numpy(table=False)


def _discounts(gamma: float, steps: int) -> np.ndarray:
    """``γ^k`` for ``k < steps`` as repeated products (``d ← d γ`` from 1)."""
    out = np.empty(steps)
    d = 1.0
    for k in range(steps):
        out[k] = d
        d *= gamma
    return out


def split(snapshots: int, states: int, threads: int) -> list[tuple[int, int, int]]:
    """Blocks ``(snapshot, first state, end state)`` covering every rollout once.

    One block per snapshot when they are at least :data:`BLOCKS_PER_THREAD`
    per thread; otherwise each snapshot's states are cut into that many nearly
    equal blocks of whole tiles (at least one tile each), so that a single
    policy keeps every thread busy.

    Parameters
    ----------
    snapshots, states : int
        ``S`` and ``M``.
    threads : int
        The threads that will take the blocks.
    """
    want = BLOCKS_PER_THREAD * threads
    parts = 1 if threads <= 1 or snapshots >= want else -(-want // snapshots)
    tiles = -(-states // LANES)
    parts = max(1, min(parts, tiles))
    edges = [min(states, LANES * (tiles * i // parts)) for i in range(parts + 1)]
    return [(s, a, b) for s in range(snapshots) for a, b in itertools.pairwise(edges)
            if b > a]


def compiled_returns(problem: Problem, prototype: Policy, params: np.ndarray,
                     actions: np.ndarray, x0: np.ndarray, steps: int,
                     dynamics: LinearDynamics,
                     wrap: np.ndarray | None = None) -> np.ndarray | None:
    """Discounted returns of every snapshot from every initial state, or None.

    Blocks of rollouts (:func:`split`) run on as many threads as numba's
    setting ``NUMBA_NUM_THREADS`` says (the kernels release the GIL); the
    returns are the same for any number.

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
        a grid axis longer than :data:`~lqrl.evaluation.tiles.MAX_AXIS`, or its
        compiled form does not reproduce
        :meth:`~lqrl.policies.Policy.stacked_inputs` (then with a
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
    grid = (*(_owned(a) for a in _layout(prototype)), _table_exp())
    x0 = _owned(x0, dtype=float)
    weights = _owned(params, dtype=float)
    policy_args = (int(code), _owned(gain, dtype=float),
                   _owned(actions, dtype=float).reshape(-1, m),
                   _owned(prototype.input_low, dtype=float),
                   _owned(prototype.input_high, dtype=float),
                   _owned(problem.input_low, dtype=float),
                   _owned(problem.input_high, dtype=float))
    if steps and not _agrees(problem, prototype, weights, x0, policy_args, grid):
        cls = type(prototype)
        warnings.warn(f"{cls.__module__}.{cls.__qualname__}: the compiled form's inputs "
                      "are not those of stacked_inputs at the initial states; scoring "
                      "by the numpy path", RuntimeWarning, stacklevel=2)
        return None
    if wrap is None:
        wrap = np.zeros(n, dtype=np.bool_)
    model = (*(_owned(a, dtype=float) for a in dynamics),
             _owned(wrap, dtype=np.bool_),
             _owned(problem.Q, dtype=float),
             _owned(problem.R, dtype=float))
    discs = _discounts(problem.gamma, steps)
    out = np.zeros((S, M))

    def run(block: tuple[int, int, int]) -> None:
        s, a, b = block
        code_, gain_, *rest = policy_args
        _rollouts(x0[a:b], out[s, a:b], discs, code_, weights[s], gain_, *rest, *model,
                  *grid)

    threads = int(numba.config.NUMBA_NUM_THREADS)   # read: launches no threads
    blocks = split(S, M, threads)
    if threads > 1 and len(blocks) > 1:    # the blocks, taken by the threads as they finish
        with ThreadPoolExecutor(min(threads, len(blocks))) as pool:
            list(pool.map(run, blocks))
    else:
        for block in blocks:
            run(block)
    return out


def _agrees(problem: Problem, prototype: Policy, weights: np.ndarray, x0: np.ndarray,
            policy_args: tuple, grid: tuple) -> bool:
    """True if the kernels' inputs at ``x0`` are the policy's (first and last snapshot)."""
    pick = sorted({0, weights.shape[0] - 1})
    want = problem.saturate_input(prototype.stacked_inputs(
        weights[pick], np.broadcast_to(x0, (len(pick), *x0.shape))))
    got = np.empty_like(want)
    for i, s in enumerate(pick):
        _inputs(x0, weights[s], *policy_args, *grid, got[i])
    return bool(np.allclose(got, want, rtol=1e-9, atol=1e-12))
