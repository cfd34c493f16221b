"""A policy as a symbolic :class:`casadi.Function` ``u = lqrl_policy(x)``.

The graph is built on an ``SX`` symbol and repeats
:class:`~lqrl.learning.basis.RBFGrid` exactly: per dimension the squared
scaled distances, the shift by their minimum (``mmin``), ``exp``, the
normalization, then the Kronecker product (``kron``, C order) and the
contraction with the parameters. A monotone policy saturates with
``fmin``/``fmax``; a greedy one selects the action of the largest Q-value with
a chain of ``if_else`` on strict comparisons, so ties go to the first action.
A tabulated policy is a ``casadi.interpolant`` of kind ``"linear"`` on its grid
(periodic states wrapped first, the others clamped to the box), saturated.
The function can be differentiated (``jacobian``), embedded in an optimal
control problem, code-generated, and saved with :meth:`casadi.Function.save`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from lqrl.errors import DependencyError
from lqrl.export._spec import PolicySpec
from lqrl.io.atomic import atomic_write, atomic_write_text

__all__ = ["FUNCTION_NAME", "policy_function", "write_casadi"]

#: Name of the CasADi function (and of its input ``x`` and output ``u``).
FUNCTION_NAME = "lqrl_policy"


def _casadi() -> Any:
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - casadi is a core dependency
        raise DependencyError(f"the CasADi export needs casadi ({exc}); install it with "
                              "'pip install casadi'") from exc
    return casadi


def _tabulated(ca: Any, spec: PolicySpec, x: Any) -> Any:
    """The interpolated table at ``x``: ``casadi.interpolant(..., "linear", ...)`` on the
    state wrapped along periodic dimensions (their first node repeated one period on)
    and clamped to the box along the others."""
    axes, arg = [], []
    table = np.asarray(spec.params, dtype=float).reshape(spec.ninputs, *spec.sizes)
    for d, nodes in enumerate(spec.centers):
        period = float(spec.periods[d])
        lo = float(nodes[0])
        if period > 0:
            axes.append(np.append(nodes, lo + period).tolist())
            table = np.concatenate([table, np.take(table, [0], axis=d + 1)], axis=d + 1)
            arg.append(x[d] - period * ca.floor((x[d] - lo) / period))
        else:
            axes.append(np.asarray(nodes, dtype=float).tolist())
            arg.append(ca.fmin(ca.fmax(x[d], lo), float(nodes[-1])))
    # casadi's layout: the first dimension fastest, the output index fastest of all
    values = np.moveaxis(table, 0, -1).transpose(
        *reversed(range(spec.nstates)), spec.nstates).ravel()
    interp = ca.interpolant("lqrl_table", "linear", axes, values)
    return interp(ca.vertcat(*arg))


def policy_function(spec: PolicySpec) -> Any:
    """The policy as a ``casadi.Function`` from ``x`` (nstates,) to ``u`` (ninputs,)."""
    ca = _casadi()
    x = ca.SX.sym("x", spec.nstates)
    if spec.features == "table":
        u = ca.fmin(ca.fmax(_tabulated(ca, spec, x), ca.DM(spec.input_low)),
                    ca.DM(spec.input_high))
        return ca.Function(FUNCTION_NAME, [x], [u], ["x"], ["u"], {"cse": True})
    phi = None
    for d, (c, w) in enumerate(zip(spec.centers, spec.widths)):
        diff = x[d] - ca.DM(c)
        period = float(spec.periods[d])
        if period > 0:                       # the short way round the circle
            diff = diff - period * ca.floor(diff / period + 0.5)
        e = diff / float(w)
        e = e * e
        g = ca.exp(ca.mmin(e) - e)
        f = g / ca.sum1(g)
        phi = f if phi is None else ca.kron(phi, f)
    out = ca.mtimes(ca.DM(spec.params), phi)
    if spec.output == "argmax":
        assert spec.actions is not None
        best, u = out[0], ca.DM(spec.actions[0])
        for a in range(1, spec.actions.shape[0]):
            better = out[a] > best
            u = ca.if_else(better, ca.DM(spec.actions[a]), u)
            best = ca.if_else(better, out[a], best)
    else:
        out = ca.mtimes(ca.DM(spec.gain), x) + out
        u = ca.fmin(ca.fmax(out, ca.DM(spec.input_low)), ca.DM(spec.input_high))
    return ca.Function(FUNCTION_NAME, [x], [u], ["x"], ["u"], {"cse": True})


def write_casadi(spec: PolicySpec, out: str | os.PathLike[str]) -> list[Path]:
    """Save the function to ``out`` (a ``.casadi`` file) and its provenance beside it.

    Returns
    -------
    list of pathlib.Path
        ``out`` and ``out`` with the suffix ``.txt`` (the provenance lines).
    """
    fn = policy_function(spec)
    path = Path(out)
    atomic_write(path, lambda tmp: fn.save(str(tmp)))
    info = path.with_suffix(".txt")
    atomic_write_text(info, "\n".join([f"CasADi function {FUNCTION_NAME}: x -> u, saved by "
                                       f"casadi.Function.save; load with casadi.Function.load",
                                       *spec.provenance()]) + "\n")
    return [path, info]
