"""A policy's rows at a tile of states, compiled: what the compiled scorer evaluates.

:mod:`lqrl.evaluation.batch` steps many rollouts at once; at every step it
asks, for a tile of :data:`LANES` states of one snapshot, what the policy's
rows ``y_p = φᵀ(x) w_p`` are. The normalized RBF vector ``φ`` is a product over
the dimensions (:mod:`lqrl.learning.basis`): ``Σ_d N_d`` exponentials per
state, the Kronecker product of all but the last dimension's normalized
factors (``N / N_D`` entries) formed once per step for every row, and the
entries of ``φ`` formed eight at a time inside the contraction with the
weights, never stored.

Every operation is the numpy path's (:meth:`lqrl.policies.Policy.stacked_inputs`),
in its order, so the rows are its rows to the bit on the machines the order
was checked on: the exponents as :meth:`lqrl.learning.basis.RBFGrid.factors`
forms them, the C library's ``exp`` (numpy's on machines without AVX-512; with
it, numpy's own vectorised ``exp`` may differ in the last bit), the 1-D
normalizers summed in numpy's pairwise order, the products ``φᵀ(x) w``
accumulated as :func:`numpy.einsum`'s two-lane, four-way unrolled loop does
(multiply, then add: no fused multiply-add). Exactness matters beyond
rounding: on a plant whose closed loop amplifies differences (an unstable
model under saturated inputs), a difference in the last bit of one input grows
along the rollout and shows in the score.

Every lane of a tile goes through the same instructions (a tile short of
states is padded with copies of one of them) and no lane reads another, so a
state's rows do not depend on the tile it is in nor on the thread that
evaluates it. The passes over the lanes are plain loops that the compiler
vectorises.
"""

from __future__ import annotations

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
from decimal import Decimal, localcontext

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

__all__ = ["LANES", "MAX_AXIS", "exp_matches_numpy", "fma", "table_exp", "tile_rows"]

#: States evaluated together (the lanes of the vector instructions).
LANES = 128
#: Largest 1-D grid size whose normalizer sum the kernel reproduces (numpy's
#: pairwise summation is a plain 8-way unrolled loop up to this length).
MAX_AXIS = 128


def _exp_table(bits: int = 7) -> np.ndarray:
    """``2^(k/N) ≈ H_k (1 + T_k)`` for ``k < N = 2^bits``: ``T_k``'s bits at ``2k`` and
    ``H_k``'s bits less ``k 2^52 / N`` at ``2k + 1`` (the layout of the C library's)."""
    n = 1 << bits
    tab = np.empty(2 * n, dtype=np.uint64)
    with localcontext() as ctx:
        ctx.prec = 60
        for k in range(n):
            v = Decimal(2) ** (Decimal(k) / Decimal(n))
            head = float(v)
            tab[2 * k] = np.float64(float(v / Decimal(head) - 1)).view(np.uint64)
            tab[2 * k + 1] = (int(np.float64(head).view(np.uint64)) - (k << 52) // n) % 2**64
    return tab.view(np.int64)


_TAB = _exp_table()
_INV_LN2_N = float.fromhex("0x1.71547652b82fep0") * 128
_SHIFT = float.fromhex("0x1.8p52")
_NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")
_NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")
_C2, _C3, _C4, _C5 = (float.fromhex(h) for h in (
    "0x1.ffffffffffdbdp-2", "0x1.555555555543cp-3", "0x1.55555cf172b91p-5",
    "0x1.1111167a4d017p-7"))
#: Arguments at or below this take the C library's own ``exp`` (its special cases).
_TABLE_FLOOR = -511.0


@intrinsic
def fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``a * b + c`` rounded once (LLVM's ``llvm.fma``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        from llvmlite import ir

        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _as_float(typingctx, bits):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """The float64 whose bits are the int64 ``bits``."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        from llvmlite import ir

        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def _as_int(typingctx, value):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """The int64 whose bits are the float64 ``value``."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        from llvmlite import ir

        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def table_exp(x: float) -> float:  # pragma: no cover - compiled
    """``exp(x)`` for ``-511 < x <= 0`` by the C library's algorithm (the GNU C library's
    since version 2.28, on a CPU with fused multiply-add).

    ``x = k ln2 / 128 + r``, ``2^(k/128)`` from a table of 128 entries, ``exp(r)``
    by a polynomial of degree 5, every step the library's fused multiply-add:
    no branch, so a loop of it vectorises. Where it is that library's ``exp``,
    the results are its bits (:func:`exp_matches_numpy` checks it)."""
    kd = _INV_LN2_N * x + _SHIFT
    ki = _as_int(kd)
    kd = kd - _SHIFT
    r = fma(kd, _NEG_LN2_LO_N, fma(kd, _NEG_LN2_HI_N, x))
    idx = 2 * (ki & 127)
    tail = _as_float(_TAB[idx])
    scale = _as_float(_TAB[idx + 1] + (ki << 45))
    r2 = r * r
    tmp = fma(r2 * r2, fma(r, _C5, _C4), fma(r2, fma(r, _C3, _C2), tail + r))
    return fma(scale, tmp, scale)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _exps(x: np.ndarray, table: bool, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out = exp(x)`` as the kernels take it (:func:`table_exp` or the C library's)."""
    for i in range(x.size):
        out[i] = table_exp(x[i]) if table else np.exp(x[i])


def exp_matches_numpy(table: bool = True, count: int = 1 << 17, seed: int = 0) -> bool:
    """True if the kernels' ``exp`` gives :func:`numpy.exp`'s bits on a probe of ``count``
    arguments spread over ``(-511, 0]`` (most near 0, where the RBF factors are).

    Parameters
    ----------
    table : bool
        Probe :func:`table_exp` (True) or the C library's ``exp`` as numba calls it.
    count : int
        Arguments probed.
    seed : int
        Their seed.
    """
    rng = np.random.default_rng(seed)
    q = count // 4
    x = np.concatenate([-rng.uniform(0.0, 1.0, q), -rng.uniform(0.0, 40.0, q),
                        -rng.uniform(0.0, 510.0, q), -rng.uniform(0.0, 1e-12, count - 3 * q),
                        [0.0, -0.0, -5e-324, -2.0**-60]])
    out = np.empty_like(x)
    _exps(x, table, out)
    return bool(np.array_equal(out, np.exp(x)))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _factors(xt: np.ndarray, centers: np.ndarray, widths: np.ndarray, offsets: np.ndarray,
             periods: np.ndarray, table: bool, f: np.ndarray, emin: np.ndarray, r8: np.ndarray,
             total: np.ndarray) -> None:  # pragma: no cover - compiled
    """The normalized 1-D factors ``f[i, b]`` of the lanes' states ``xt[d, b]``, as
    :meth:`lqrl.learning.basis.RBFGrid.factors` forms them.

    Per dimension: ``e_i = ((x_d - c_i) / b_i)²`` (the short way round for a
    periodic dimension), ``g_i = exp(min_j e_j - e_i)`` (by :func:`table_exp` if
    ``table``, else the C library's) and ``g_i / Σ_j g_j``,
    the sum in numpy's pairwise order (a plain loop below 8 terms, 8
    interleaved partial sums up to :data:`MAX_AXIS`)."""
    lanes = xt.shape[1]
    for d in range(offsets.size - 1):
        lo, hi, per = offsets[d], offsets[d + 1], periods[d]
        for b in range(lanes):
            emin[b] = np.inf
        for i in range(lo, hi):
            c, wi = centers[i], widths[i]
            if per > 0.0:
                for b in range(lanes):
                    diff = xt[d, b] - c
                    diff = diff - per * np.floor(diff / per + 0.5)
                    q = diff / wi
                    f[i, b] = q * q
            else:
                for b in range(lanes):
                    q = (xt[d, b] - c) / wi
                    f[i, b] = q * q
            for b in range(lanes):
                emin[b] = min(emin[b], f[i, b])
        for i in range(lo, hi):
            if table:
                for b in range(lanes):             # far arguments kept, for the library
                    a = emin[b] - f[i, b]
                    v = table_exp(a)
                    f[i, b] = v if a > _TABLE_FLOOR else a
                for b in range(lanes):
                    if f[i, b] < 0.0:
                        f[i, b] = np.exp(f[i, b])
            else:
                for b in range(lanes):
                    f[i, b] = np.exp(emin[b] - f[i, b])
        _normalize(f, lo, hi, r8, total)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _normalize(f: np.ndarray, lo: int, hi: int, r: np.ndarray,
               total: np.ndarray) -> None:  # pragma: no cover - compiled
    """Divide each column ``f[lo:hi, b]`` by its sum, summed in numpy's pairwise order
    (a plain loop below 8 terms, 8 interleaved partial sums up to 128)."""
    lanes = f.shape[1]
    n = hi - lo
    if n < 8:
        for b in range(lanes):
            total[b] = 0.0
        for i in range(lo, hi):
            for b in range(lanes):
                total[b] += f[i, b]
    else:
        for j in range(8):
            for b in range(lanes):
                r[j, b] = f[lo + j, b]
        i = 8
        while i < n - (n % 8):
            for j in range(8):
                for b in range(lanes):
                    r[j, b] += f[lo + i + j, b]
            i += 8
        for b in range(lanes):
            total[b] = ((r[0, b] + r[1, b]) + (r[2, b] + r[3, b])) + (
                (r[4, b] + r[5, b]) + (r[6, b] + r[7, b]))
        while i < n:
            for b in range(lanes):
                total[b] += f[lo + i, b]
            i += 1
    for b in range(lanes):
        total[b] = 0.0 + total[b]
    for i in range(lo, hi):
        for b in range(lanes):
            f[i, b] = f[i, b] / total[b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _leading(f: np.ndarray, offsets: np.ndarray, one: np.ndarray,
             two: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The Kronecker product (C order) of the factors of every dimension but the last,
    in ``one`` or ``two`` (returned); a single row of ones for one dimension.

    The running product times the next factor, as numpy forms the RBF vector, so
    that one more product with the last factor gives its entries to the bit."""
    lanes = f.shape[1]
    src, dst = one, two
    for b in range(lanes):
        src[0, b] = 1.0
    length = 1
    for d in range(offsets.size - 2):
        lo = offsets[d]
        nd = offsets[d + 1] - lo
        if d == 0:
            for j in range(nd):
                for b in range(lanes):
                    dst[j, b] = f[lo + j, b]
        else:
            for i in range(length):
                for j in range(nd):
                    for b in range(lanes):
                        dst[i * nd + j, b] = src[i, b] * f[lo + j, b]
        length *= nd
        src, dst = dst, src
    return src


@numba.njit(cache=True, nogil=True, error_model="numpy")
def tile_rows(xt: np.ndarray, w: np.ndarray, centers: np.ndarray, widths: np.ndarray,
              offsets: np.ndarray, periods: np.ndarray, table: bool,
              scratch: tuple[np.ndarray, ...], rows: np.ndarray) -> None:  # pragma: no cover
    """``rows[p, b] = φᵀ(x_b) w[p]`` for the :data:`LANES` states ``xt[:, b]``.

    Parameters
    ----------
    xt : ndarray, shape (n, LANES)
        The states, one per column.
    w : ndarray, shape (P, N)
        The rows' weights, flat grid index in C order.
    centers, widths : ndarray, shape (G,)
        Every 1-D centre and its width, ``G = Σ_d N_d``.
    offsets : ndarray of int64, shape (D + 1,)
        The centres of dimension ``d`` at ``offsets[d]:offsets[d + 1]``.
    periods : ndarray, shape (D,)
        Each dimension's period (0 if not periodic).
    table : bool
        Exponentials by :func:`table_exp` (where :func:`exp_matches_numpy`), else by
        the C library.
    scratch : tuple of ndarray
        From :func:`scratch`.
    rows : ndarray, shape (P, LANES)
        The rows (written).
    """
    f, emin, r8, total, lead_a, lead_b, acc = scratch
    _factors(xt, centers, widths, offsets, periods, table, f, emin, r8, total)
    lead = _leading(f, offsets, lead_a, lead_b)
    D = offsets.size - 1
    _contract(f, offsets[D - 1], offsets[D] - offsets[D - 1], lead, w, acc, rows)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def scratch(G: int, N: int, ND: int, P: int) -> tuple[np.ndarray, ...]:  # pragma: no cover
    """The work arrays of :func:`tile_rows` for ``G = Σ_d N_d`` factors, ``N`` RBFs, a
    last axis of ``ND`` and ``P`` rows. Each is its own allocation: a loop that
    stores into one and reads others vectorises (its accesses cannot overlap)."""
    lead = max(1, N // ND)
    return (np.empty((G, LANES)), np.empty(LANES), np.empty((8, LANES)), np.empty(LANES),
            np.empty((lead, LANES)), np.empty((lead, LANES)), np.empty((2 * P, LANES)))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _contract(f: np.ndarray, lo: int, nd: int, lead: np.ndarray, w: np.ndarray,
              acc: np.ndarray, rows: np.ndarray) -> None:  # pragma: no cover - compiled
    """``rows[p, b] = φ[:, b] · w[p]`` with entry ``k`` of ``φ`` formed on the fly as
    ``lead[k // nd, b] · f[lo + k % nd, b]``.

    Each row accumulates as :func:`numpy.einsum` does: two lanes (even, odd
    entries), four pairs per pass, multiply then add, then the pairs left;
    rows three at a time share the entries of ``φ`` (:func:`_pass_three`)."""
    lanes = f.shape[1]
    P, n = w.shape
    for p in range(2 * P):
        for b in range(lanes):
            acc[p, b] = 0.0
    p = 0
    while p < P:
        three = p + 3 <= P
        i = 0
        while i + 8 <= n:
            r0, c0 = divmod(i, nd)
            r1, c1 = divmod(i + 1, nd)
            r2, c2 = divmod(i + 2, nd)
            r3, c3 = divmod(i + 3, nd)
            r4, c4 = divmod(i + 4, nd)
            r5, c5 = divmod(i + 5, nd)
            r6, c6 = divmod(i + 6, nd)
            r7, c7 = divmod(i + 7, nd)
            if three:
                _pass_three(f, lead, w, acc, p, i, lo + c0, lo + c1, lo + c2, lo + c3,
                            lo + c4, lo + c5, lo + c6, lo + c7, r0, r1, r2, r3, r4, r5, r6,
                            r7)
            else:
                _pass_one(f, lead, w, acc, p, i, lo + c0, lo + c1, lo + c2, lo + c3,
                          lo + c4, lo + c5, lo + c6, lo + c7, r0, r1, r2, r3, r4, r5, r6, r7)
            i += 8
        for q in range(p, p + 3 if three else p + 1):
            j = i
            while j < n:
                r0, c0 = divmod(j, nd)
                wq0 = w[q, j]
                if j + 1 < n:
                    r1, c1 = divmod(j + 1, nd)
                    wq1 = w[q, j + 1]
                    for b in range(lanes):
                        acc[2 * q, b] = (lead[r0, b] * f[lo + c0, b]) * wq0 + acc[2 * q, b]
                        acc[2 * q + 1, b] = ((lead[r1, b] * f[lo + c1, b]) * wq1
                                             + acc[2 * q + 1, b])
                else:
                    for b in range(lanes):
                        acc[2 * q, b] = (lead[r0, b] * f[lo + c0, b]) * wq0 + acc[2 * q, b]
                j += 2
            for b in range(lanes):
                rows[q, b] = 0.0 + (acc[2 * q, b] + acc[2 * q + 1, b])
        p += 3 if three else 1


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pass_one(f: np.ndarray, lead: np.ndarray, w: np.ndarray, acc: np.ndarray, p: int,
              i: int, k0: int, k1: int, k2: int, k3: int, k4: int, k5: int, k6: int, k7: int,
              r0: int, r1: int, r2: int, r3: int, r4: int, r5: int, r6: int,
              r7: int) -> None:  # pragma: no cover - compiled
    """Entries ``i`` to ``i + 7`` of row ``p``'s sum (factor rows ``k``, lead rows ``r``)."""
    w0, w1, w2, w3 = w[p, i], w[p, i + 1], w[p, i + 2], w[p, i + 3]
    w4, w5, w6, w7 = w[p, i + 4], w[p, i + 5], w[p, i + 6], w[p, i + 7]
    for b in range(f.shape[1]):
        e0, e2 = lead[r0, b] * f[k0, b], lead[r2, b] * f[k2, b]
        e4, e6 = lead[r4, b] * f[k4, b], lead[r6, b] * f[k6, b]
        acc[2 * p, b] = e0 * w0 + (e2 * w2 + (e4 * w4 + (e6 * w6 + acc[2 * p, b])))
        e1, e3 = lead[r1, b] * f[k1, b], lead[r3, b] * f[k3, b]
        e5, e7 = lead[r5, b] * f[k5, b], lead[r7, b] * f[k7, b]
        acc[2 * p + 1, b] = e1 * w1 + (e3 * w3 + (e5 * w5 + (e7 * w7 + acc[2 * p + 1, b])))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pass_three(f: np.ndarray, lead: np.ndarray, w: np.ndarray, acc: np.ndarray, p: int,
                i: int, k0: int, k1: int, k2: int, k3: int, k4: int, k5: int, k6: int,
                k7: int, r0: int, r1: int, r2: int, r3: int, r4: int, r5: int, r6: int,
                r7: int) -> None:  # pragma: no cover - compiled
    """:func:`_pass_one` of rows ``p`` to ``p + 2`` in one pass (the entries formed once)."""
    a0, a1, a2, a3 = w[p, i], w[p, i + 1], w[p, i + 2], w[p, i + 3]
    a4, a5, a6, a7 = w[p, i + 4], w[p, i + 5], w[p, i + 6], w[p, i + 7]
    b0, b1, b2, b3 = w[p + 1, i], w[p + 1, i + 1], w[p + 1, i + 2], w[p + 1, i + 3]
    b4, b5, b6, b7 = w[p + 1, i + 4], w[p + 1, i + 5], w[p + 1, i + 6], w[p + 1, i + 7]
    c0, c1, c2, c3 = w[p + 2, i], w[p + 2, i + 1], w[p + 2, i + 2], w[p + 2, i + 3]
    c4, c5, c6, c7 = w[p + 2, i + 4], w[p + 2, i + 5], w[p + 2, i + 6], w[p + 2, i + 7]
    for b in range(f.shape[1]):
        e0, e2 = lead[r0, b] * f[k0, b], lead[r2, b] * f[k2, b]
        e4, e6 = lead[r4, b] * f[k4, b], lead[r6, b] * f[k6, b]
        acc[2 * p, b] = e0 * a0 + (e2 * a2 + (e4 * a4 + (e6 * a6 + acc[2 * p, b])))
        acc[2 * p + 2, b] = e0 * b0 + (e2 * b2 + (e4 * b4 + (e6 * b6 + acc[2 * p + 2, b])))
        acc[2 * p + 4, b] = e0 * c0 + (e2 * c2 + (e4 * c4 + (e6 * c6 + acc[2 * p + 4, b])))
        e1, e3 = lead[r1, b] * f[k1, b], lead[r3, b] * f[k3, b]
        e5, e7 = lead[r5, b] * f[k5, b], lead[r7, b] * f[k7, b]
        acc[2 * p + 1, b] = e1 * a1 + (e3 * a3 + (e5 * a5 + (e7 * a7 + acc[2 * p + 1, b])))
        acc[2 * p + 3, b] = e1 * b1 + (e3 * b3 + (e5 * b5 + (e7 * b7 + acc[2 * p + 3, b])))
        acc[2 * p + 5, b] = e1 * c1 + (e3 * c3 + (e5 * c5 + (e7 * c7 + acc[2 * p + 5, b])))
