"""A policy as dependency-free C99: ``void lqrl_policy(const double *x, double *u)``.

The source is written from a template (no code generator involved) and
mirrors :class:`~lqrl.learning.basis.RBFGrid` operation by operation: per
state dimension the squared scaled distances ``e_i = ((x_d - c_i) / b_d)²``,
the shift by their minimum, ``g_i = exp(min e - e_i)`` and the normalization
``g_i / Σ g``; the RBF vector is the Kronecker product of these factors (C
order, first dimension slowest), contracted with the parameters. The shift
keeps the largest factor at ``exp(0) = 1``, so the result is exact far outside
the state box, where unshifted Gaussians would all underflow to zero.

A monotone policy then saturates ``φᵀ(x) ϑ_j`` to ``[input_low_j,
input_high_j]``; a greedy policy returns the discrete action with the largest
``φᵀ(x) θ_a``, the first one on a tie (as :func:`numpy.argmax`). A tabulated
policy is its table with the multilinear interpolation of
:class:`~lqrl.policies.grid.StateGrid` (the ``2^D`` corners of the state's cell,
wrapped along periodic states, clamped to the box along the others), saturated. Parameters
are written with 17 significant digits, which round-trip exactly. The code
needs only ``<math.h>`` (``exp``) and compiles with
``gcc -std=c99 -Wall -Wextra -Werror -pedantic``. States must be finite; the
function does not check them.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from lqrl.export._spec import PolicySpec
from lqrl.io.atomic import atomic_write_text

__all__ = ["HEADER_NAME", "SOURCE_NAME", "c_header", "c_source", "write_c"]

#: File names written by :func:`write_c`.
HEADER_NAME = "lqrl_policy.h"
SOURCE_NAME = "lqrl_policy.c"


def _num(v: float) -> str:
    text = repr(float(v))
    return text if any(ch in text for ch in ".en") else text + ".0"


def _box_arrays(spec: PolicySpec) -> str:
    """The C definitions of the state and input boxes every exported policy carries."""
    rows = [("lqrl_state_low", "LQRL_NSTATES", spec.state_low),
            ("lqrl_state_high", "LQRL_NSTATES", spec.state_high),
            ("lqrl_input_low", "LQRL_NINPUTS", spec.input_low),
            ("lqrl_input_high", "LQRL_NINPUTS", spec.input_high)]
    return "\n".join(f"const double {name}[{size}] = {{\n{_array(values)}\n}};"
                      for name, size, values in rows)


def _array(values: Iterable[float], per_line: int = 4, indent: str = "    ") -> str:
    vals = [_num(v) for v in values]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return ",\n".join(indent + line for line in lines)


def _comment(spec: PolicySpec, title: str) -> str:
    lines = [title, "", *spec.provenance()]
    return "/*\n" + "\n".join(f" * {s}".rstrip() for s in lines) + "\n */\n"


def c_header(spec: PolicySpec) -> str:
    """The header: sizes, bounds and the prototype of ``lqrl_policy``."""
    names = ", ".join(spec.state_names)
    inames = ", ".join(spec.input_names)
    head = _comment(spec, "lqrl policy: generated C99 header (edit the policy, not this file)")
    return head + f"""
#ifndef LQRL_POLICY_H
#define LQRL_POLICY_H

#ifdef __cplusplus
extern "C" {{
#endif

/* Number of states x and inputs u. */
#define LQRL_NSTATES {spec.nstates}
#define LQRL_NINPUTS {spec.ninputs}

/* State box (state order: {names}). */
extern const double lqrl_state_low[LQRL_NSTATES];
extern const double lqrl_state_high[LQRL_NSTATES];
/* Input box (input order: {inames}); lqrl_policy's outputs lie inside it. */
extern const double lqrl_input_low[LQRL_NINPUTS];
extern const double lqrl_input_high[LQRL_NINPUTS];

/*
 * The policy u = h(x).
 * x: LQRL_NSTATES finite states ({names}); any value, also outside the box.
 * u: LQRL_NINPUTS inputs ({inames}), written.
 * Pure function: no state, no allocation, thread-safe.
 */
void lqrl_policy(const double *x, double *u);

#ifdef __cplusplus
}}
#endif

#endif /* LQRL_POLICY_H */
"""


def _tabulated_source(spec: PolicySpec) -> str:
    """The source of a tabulated policy: multilinear interpolation of the table."""
    sizes = spec.sizes
    head = _comment(spec, "lqrl policy: generated C99 source (edit the policy, not this file)")
    table = ",\n".join("    {\n" + _array(row, indent="        ") + "\n    }"
                       for row in spec.params)
    return head + f"""
#include <math.h>

#include "{HEADER_NAME}"

#define NDIM {spec.nstates}
#define NNODES {int(np.prod(sizes))}
#define NCORNERS {1 << spec.nstates}

{_box_arrays(spec)}

/* Grid: nodes per dimension, first node, step, period (0: not periodic). */
static const int SIZES[NDIM] = {{ {", ".join(map(str, sizes))} }};
static const double FIRST[NDIM] = {{
{_array(c[0] for c in spec.centers)}
}};
static const double STEPS[NDIM] = {{
{_array(spec.widths)}
}};
static const double PERIODS[NDIM] = {{
{_array(spec.periods)}
}};

/* The input at each node, one row per input, flat node index in C order
   (first state dimension slowest). */
static const double TABLE[LQRL_NINPUTS][NNODES] = {{
{table}
}};

void lqrl_policy(const double *x, double *u) {{
    int lower[NDIM];
    double frac[NDIM];
    double out[LQRL_NINPUTS];
    int d, c, j;
    for (d = 0; d < NDIM; ++d) {{ /* the cell and the weight of its upper node */
        double t = (x[d] - FIRST[d]) / STEPS[d], i;
        if (PERIODS[d] > 0.0) {{
            t = fmod(t, (double)SIZES[d]);
            if (t < 0.0) t += (double)SIZES[d];
            i = floor(t);
            if (i > SIZES[d] - 1) i = SIZES[d] - 1;
        }} else {{
            if (t < 0.0) t = 0.0;
            if (t > SIZES[d] - 1) t = SIZES[d] - 1;
            i = floor(t);
            if (i > SIZES[d] - 2) i = SIZES[d] - 2;
        }}
        lower[d] = (int)i;
        t -= i;
        frac[d] = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    }}
    for (j = 0; j < LQRL_NINPUTS; ++j) out[j] = 0.0;
    for (c = 0; c < NCORNERS; ++c) {{ /* corner bits: first dimension most significant */
        double w = 1.0;
        long flat = 0;
        for (d = 0; d < NDIM; ++d) {{
            int bit = (c >> (NDIM - 1 - d)) & 1;
            int node = lower[d] + bit;
            if (node >= SIZES[d]) node = 0; /* periodic: round the circle */
            w *= bit ? frac[d] : 1.0 - frac[d];
            flat = flat * SIZES[d] + node;
        }}
        for (j = 0; j < LQRL_NINPUTS; ++j) out[j] += w * TABLE[j][flat];
    }}
    for (j = 0; j < LQRL_NINPUTS; ++j) {{
        double v = out[j];
        if (v < lqrl_input_low[j]) v = lqrl_input_low[j];
        if (v > lqrl_input_high[j]) v = lqrl_input_high[j];
        u[j] = v;
    }}
}}
"""


def c_source(spec: PolicySpec) -> str:
    """The source implementing ``lqrl_policy`` (includes :data:`HEADER_NAME`)."""
    if spec.features == "table":
        return _tabulated_source(spec)
    sizes = spec.sizes
    offsets = np.concatenate([[0], np.cumsum(sizes)])[:-1]
    n_rbf = int(np.prod(sizes))
    n_rows = spec.params.shape[0]
    greedy = spec.output == "argmax"
    head = _comment(spec, "lqrl policy: generated C99 source (edit the policy, not this file)")
    parts = [head, f"""
#include <math.h>

#include "{HEADER_NAME}"

#define NDIM {spec.nstates}
#define NRBF {n_rbf}
#define NCENTERS {int(sum(sizes))}
#define NROWS {n_rows} /* {'discrete actions' if greedy else 'inputs'} */

{_box_arrays(spec)}

/* RBF grid: sizes, offsets into CENTERS, centres per dimension, widths. */
static const int SIZES[NDIM] = {{ {", ".join(map(str, sizes))} }};
static const int OFFSETS[NDIM] = {{ {", ".join(str(int(o)) for o in offsets)} }};
static const double CENTERS[NCENTERS] = {{
{_array(np.concatenate(spec.centers))}
}};
static const double WIDTHS[NDIM] = {{
{_array(spec.widths)}
}};
static const double PERIODS[NDIM] = {{ /* 0: not periodic */
{_array(spec.periods)}
}};

/* Parameters, one row per {'discrete action (theta)' if greedy else 'input (vartheta)'},
   flat RBF index in C order (first state dimension slowest). */
static const double PARAMS[NROWS][NRBF] = {{
"""]
    parts.append(",\n".join("    {\n" + _array(row, indent="        ") + "\n    }"
                            for row in spec.params))
    parts.append("\n};\n")
    if not greedy:
        parts.append("\n/* The state feedback added before saturation (L x + phi^T vartheta). */\n"
                     "static const double GAIN[LQRL_NINPUTS][NDIM] = {\n")
        parts.append(",\n".join("    { " + ", ".join(_num(v) for v in row) + " }"
                                for row in spec.gain))
        parts.append("\n};\n")
    if greedy:
        assert spec.actions is not None
        parts.append("\n/* The discrete actions. */\n"
                     "static const double ACTIONS[NROWS][LQRL_NINPUTS] = {\n")
        parts.append(",\n".join("    { " + ", ".join(_num(v) for v in a) + " }"
                                for a in spec.actions))
        parts.append("\n};\n")
    parts.append("""
/* Normalized 1-D RBF factors per dimension, shifted by the smallest exponent. */
static void rbf_factors(const double *x, double *f) {
    int d, i;
    for (d = 0; d < NDIM; ++d) {
        const double *c = CENTERS + OFFSETS[d];
        double *fd = f + OFFSETS[d];
        double emin = 0.0, sum = 0.0;
        for (i = 0; i < SIZES[d]; ++i) {
            double diff = x[d] - c[i], e;
            if (PERIODS[d] > 0.0) diff -= PERIODS[d] * floor(diff / PERIODS[d] + 0.5);
            e = diff / WIDTHS[d];
            e = e * e;
            fd[i] = e;
            if (i == 0 || e < emin) emin = e;
        }
        for (i = 0; i < SIZES[d]; ++i) {
            fd[i] = exp(emin - fd[i]);
            sum += fd[i];
        }
        for (i = 0; i < SIZES[d]; ++i) fd[i] /= sum;
    }
}

/* out[r] = sum_k phi_k(x) PARAMS[r][k], phi the Kronecker product of the factors. */
static void contract(const double *f, double *out) {
    int idx[NDIM];
    int d, k, r;
    for (d = 0; d < NDIM; ++d) idx[d] = 0;
    for (r = 0; r < NROWS; ++r) out[r] = 0.0;
    for (k = 0; k < NRBF; ++k) {
        double phi = f[OFFSETS[0] + idx[0]];
        for (d = 1; d < NDIM; ++d) phi *= f[OFFSETS[d] + idx[d]];
        for (r = 0; r < NROWS; ++r) out[r] += phi * PARAMS[r][k];
        for (d = NDIM - 1; d >= 0; --d) { /* next grid index, last dimension fastest */
            if (++idx[d] < SIZES[d]) break;
            idx[d] = 0;
        }
    }
}

void lqrl_policy(const double *x, double *u) {
    double f[NCENTERS];
    double out[NROWS];
    int j;
    rbf_factors(x, f);
    contract(f, out);
""")
    if greedy:
        parts.append("""    {
        int a, best = 0;
        for (a = 1; a < NROWS; ++a) {
            if (out[a] > out[best]) best = a; /* ties: the first action */
        }
        for (j = 0; j < LQRL_NINPUTS; ++j) u[j] = ACTIONS[best][j];
    }
}
""")
    else:
        parts.append("""    for (j = 0; j < LQRL_NINPUTS; ++j) {
        double lx = 0.0, v;
        int d;
        for (d = 0; d < NDIM; ++d) lx += GAIN[j][d] * x[d];
        v = lx + out[j];
        if (v < lqrl_input_low[j]) v = lqrl_input_low[j];
        if (v > lqrl_input_high[j]) v = lqrl_input_high[j];
        u[j] = v;
    }
}
""")
    return "".join(parts)


def write_c(spec: PolicySpec, out: str | os.PathLike[str]) -> list[Path]:
    """Write :data:`SOURCE_NAME` and :data:`HEADER_NAME` into the folder ``out``, each
    atomically (:mod:`lqrl.io.atomic`).

    Returns
    -------
    list of pathlib.Path
        The source and the header written.
    """
    folder = Path(out)
    folder.mkdir(exist_ok=True)
    src, hdr = folder / SOURCE_NAME, folder / HEADER_NAME
    atomic_write_text(hdr, c_header(spec))
    atomic_write_text(src, c_source(spec))
    return [src, hdr]
