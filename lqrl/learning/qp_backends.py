"""The QP solvers of the monotone improvement (eq. 12): one protocol, a registry by name.

Every improvement solves ``min ½ϑᵀHϑ + gᵀϑ  s.t.  Cϑ <= 0`` in which only ``g``
changes: ``H`` and ``C`` depend on the state samples and ``δ_mon`` alone
(:class:`MonotoneQP`). A backend is made once per fit from that fixed part
(:func:`make_backend`) and asked for each improvement's solution
(:meth:`QPBackend.solve`), so that it can keep its factorizations and warm-start
from the previous solve. :data:`LSPIConfig.qp_solver
<lqrl.learning.config.LSPIConfig>` names the backend:

- ``"qpoases"`` (the default): qpOASES through CasADi, hot-started (the paper's
  solver), with the active-set shortcut in front on small fits;
- ``"daqp"``: DAQP's dual active-set method through its own Python API
  (``daqp.Model``: ``H`` factorized once, ``update(f=g)`` per QP), the fastest on
  the recorded runs;
- ``"osqp"``: OSQP through its own API, ``update(q=g)``, warm-started, polished;
- ``"proxsuite"``: ProxQP (dense) through proxsuite's API, ``update(g=g)``,
  warm-started from the previous result;
- ``"casadi:<plugin>"``: any other CasADi conic plugin (e.g. ``"casadi:highs"``).

The comparison of these on recorded runs is in ``docs/performance.md``
(``benchmarks/qp_libraries.py``). The hand-written methods that the fit puts in
front of a backend (:mod:`lqrl.learning.active_set`: the working-set method on
large fits, the active-set shortcut in front of the CasADi backends on small
ones) follow the same protocol.

This module imports only numpy; each backend imports its library when it is made,
and a missing one is reported with its install command.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from lqrl._validation import fail
from lqrl.errors import DependencyError

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "BackendInfo", "MonotoneQP", "QPBackend",
           "QPSolution", "check_backend_available", "check_backend_name", "is_casadi_backend",
           "make_backend", "quiet_stdout"]

#: The backend used unless another is named: qpOASES, the paper's solver, whose path
#: (with the active-set shortcut) the regression pins hold bit for bit; ``"daqp"`` is
#: faster (``docs/performance.md``).
DEFAULT_BACKEND = "qpoases"

#: Largest constraint violation, relative to ``max(1, max|ϑ|)``, that a library's
#: solution may have; looser ones count as failures.
FEASIBILITY_RTOL = 1e-9


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (qpOASES prints a licence banner once per instance, OSQP a
    note on polishing even when not verbose)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):   # e.g. Jupyter: Python-level redirect
        with contextlib.redirect_stdout(io.StringIO()):
            yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)



@dataclass(frozen=True)
class MonotoneQP:
    """The fixed part of ``min ½xᵀHx + gᵀx  s.t.  Cx <= 0``.

    Attributes
    ----------
    hessian : ndarray, shape (n, n)
        Positive definite ``H`` (dense).
    constraints : scipy.sparse matrix, shape (nc, n)
        ``C`` (CSR).
    """

    hessian: np.ndarray
    constraints: Any

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.hessian.shape[0])

    @property
    def nc(self) -> int:
        """Number of constraints."""
        return int(self.constraints.shape[0])

    def feasible(self, x: np.ndarray, rtol: float = FEASIBILITY_RTOL) -> bool:
        """Whether ``x`` is finite and ``Cx <= rtol · max(1, max|x|)``."""
        if not np.all(np.isfinite(x)):
            return False
        if self.nc == 0:
            return True
        return float((self.constraints @ x).max()) <= rtol * max(1.0, float(np.abs(x).max()))


@dataclass(frozen=True)
class QPSolution:
    """One backend call's answer.

    Attributes
    ----------
    x : ndarray or None
        The solution, shape (n,); None if the backend failed.
    multipliers : ndarray or None
        Nonnegative multipliers of ``Cx <= 0``, shape (nc,) (None if failed or
        not known).
    message : str
        The solver's status.
    reused : bool
        Solved on a remembered working set, without calling a QP solver.
    """

    x: np.ndarray | None
    multipliers: np.ndarray | None = None
    message: str = ""
    reused: bool = False

    @property
    def ok(self) -> bool:
        """Whether there is a solution."""
        return self.x is not None


class QPBackend(Protocol):
    """What the monotone fit needs from a QP solver.

    Made once per fit for one :class:`MonotoneQP` (by :func:`make_backend`); never
    raises from :meth:`solve`: a failure is a :class:`QPSolution` without ``x``.
    """

    name: str

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        """The solution for the linear term ``g``, shape (n,); ``warm_start`` is the
        previous solution (feasible), for backends that start from a point."""

    def reset(self) -> None:
        """Forget what the previous solves left (working sets, iterates): the next
        solve starts cold."""


@dataclass(frozen=True)
class BackendInfo:
    """A registered backend.

    Attributes
    ----------
    name : str
        The name ``LSPIConfig.qp_solver`` selects it by.
    summary : str
        What it is.
    module : str
        The Python module it needs.
    install : str
        The command that installs that module.
    factory : str
        ``"module:attribute"`` of the class made as ``factory(qp, options)``.
    """

    name: str
    summary: str
    module: str
    install: str
    factory: str


#: The registered backends by name (``"casadi:<plugin>"`` names are resolved on top).
BACKENDS: dict[str, BackendInfo] = {info.name: info for info in (
    BackendInfo("qpoases", "qpOASES through CasADi, hot-started (the paper's solver)",
                "casadi", "pip install casadi", "lqrl.learning.qp_casadi:CasadiBackend"),
    BackendInfo("daqp", "DAQP, dual active-set (daqp.Model)", "daqp",
                "pip install 'lqrl[qp]'", "lqrl.learning.qp_libraries:DAQPBackend"),
    BackendInfo("osqp", "OSQP, ADMM with polishing (osqp.OSQP)", "osqp",
                "pip install 'lqrl[qp]'", "lqrl.learning.qp_libraries:OSQPBackend"),
    BackendInfo("proxsuite", "ProxQP dense, proximal augmented Lagrangian (proxsuite)",
                "proxsuite", "pip install 'lqrl[qp]'",
                "lqrl.learning.qp_libraries:ProxQPBackend"),
)}

_CASADI_PREFIX = "casadi:"


def check_backend_name(name: Any, parameter: str = "qp_solver") -> str:
    """``name`` if it names a backend (registered or ``"casadi:<plugin>"``).

    Only the name is checked (nothing is imported): whether the library is
    installed is checked by :func:`make_backend`.

    Raises
    ------
    InvalidParameterError
        ``name`` is not a string or names no backend.
    """
    expected = ("a QP backend: one of " + ", ".join(repr(n) for n in BACKENDS)
                + ", or 'casadi:<plugin>' for a CasADi conic plugin")
    if not isinstance(name, str):
        raise fail(parameter, expected, name)
    if name in BACKENDS or (name.startswith(_CASADI_PREFIX) and len(name) > len(_CASADI_PREFIX)):
        return name
    raise fail(parameter, expected, name)


def is_casadi_backend(name: str) -> bool:
    """Whether ``name`` (a valid backend name) is solved through CasADi."""
    return name == "qpoases" or name.startswith(_CASADI_PREFIX)


def check_backend_available(name: Any, parameter: str = "qp_solver"
                            ) -> tuple[BackendInfo, str]:
    """The registry entry of ``name`` and its solver's name, once its library imports.

    Raises
    ------
    InvalidParameterError
        ``name`` names no backend, or a CasADi plugin CasADi does not have.
    DependencyError
        The backend's library is not installed (the message gives the command).
    """
    check_backend_name(name, parameter)
    if name.startswith(_CASADI_PREFIX):
        info, plugin = BACKENDS["qpoases"], name[len(_CASADI_PREFIX):]
    else:
        info, plugin = BACKENDS[name], name
    try:
        library = importlib.import_module(info.module)
    except ImportError as exc:
        raise DependencyError(f"{parameter}: the QP backend {name!r} needs {info.module} "
                              f"({exc}); install it with `{info.install}`") from exc
    if info.module == "casadi" and not library.has_conic(plugin):
        raise fail(parameter, "a CasADi conic plugin that this CasADi has (e.g. "
                   "'casadi:highs')", name)
    return info, plugin


def make_backend(name: str, qp: MonotoneQP, options: dict[str, Any] | None = None,
                 parameter: str = "solver") -> QPBackend:
    """The backend ``name`` for ``qp``.

    Parameters
    ----------
    name : str
        A registered name or ``"casadi:<plugin>"``.
    qp : MonotoneQP
        The fixed part of the QPs it will solve.
    options : dict, optional
        The library's own settings, replacing lqrl's (for ``"qpoases"`` and
        ``"casadi:*"``: the options of :func:`casadi.conic`).
    parameter : str
        The parameter named in errors.

    Raises
    ------
    InvalidParameterError
        Unknown name, or a CasADi plugin CasADi does not have.
    DependencyError
        The backend's library is not installed (the message gives the command).
    SolverError
        The library refused the QP when the backend was built.
    """
    info, plugin = check_backend_available(name, parameter)
    module, attribute = info.factory.split(":")
    cls = getattr(importlib.import_module(module), attribute)
    if info.module == "casadi":
        return cls(qp, plugin, options, parameter)
    return cls(qp, options)
