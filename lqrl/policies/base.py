"""The :class:`Policy` type: one class per kind of policy, owning its parameters.

A policy maps states to inputs (``policy(x)``), gives the discrete action a
learner applies (:meth:`Policy.action_index`, :meth:`Policy.act`), names the
compiled form the per-step loop runs (:meth:`Policy.compiled`), scores many
parameter snapshots in one batch (:meth:`Policy.stacked_inputs`), and writes
and reads itself in the ``policy.npz`` format (:meth:`Policy.save`,
:meth:`Policy.load`). Each kind registers itself by its :attr:`Policy.kind`
string, the ``kind`` key of the file; adding a kind of policy means adding
one subclass in one module.
"""

from __future__ import annotations

import hashlib
import importlib
import io
import os
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from lqrl.errors import ResultsError
from lqrl.io.atomic import atomic_write_bytes
from lqrl.io.npz import read_npz
from lqrl.learning.basis import RBFGrid
from lqrl.policies.pieces import GREEDY, LQR_PLUS, MONOTONE, PolicyPieces, compiled_form

__all__ = ["EXPORTER", "GREEDY", "LQR_PLUS", "MONOTONE", "CompiledPolicy", "Policy",
           "PolicyPieces", "RBFPolicy", "frozen_copy", "nearest_action", "registered_kinds",
           "set_exporter"]

#: The ``policy.npz`` format this lqrl writes (key ``format_version``). Files without the
#: key are of format 1 too (written before it was recorded); a larger number is refused.
FORMAT_VERSION = 1

#: Keys every ``policy.npz`` holds (besides what a kind adds and ``format_version``).
FILE_KEYS = frozenset({"kind", "low", "high", "sizes", "widths", "params", "actions",
                       "input_low", "input_high"})


# GREEDY, MONOTONE, LQR_PLUS: the compiled per-step loop's policy codes
# (:attr:`CompiledPolicy.code`), defined in lqrl.policies.pieces with the pieces they
# are derived from.


class CompiledPolicy(NamedTuple):
    """What the compiled per-step loop needs of a policy.

    Attributes
    ----------
    code : int
        The kernel's policy code (:data:`GREEDY`, :data:`MONOTONE` or
        :data:`LQR_PLUS`; :mod:`lqrl.learning.kernels` runs them).
    params : ndarray, shape (P, N)
        C-contiguous parameters.
    gain : ndarray, shape (m, n)
        The linear state feedback added before saturation (``LQR_PLUS``; zeros
        for the others).
    """

    code: int
    params: np.ndarray
    gain: np.ndarray


def frozen_copy(array: np.ndarray) -> np.ndarray:
    """A read-only, C-contiguous float copy of ``array``: a policy's own parameters, which
    neither the caller's array nor a write through the attribute can change."""
    out = np.array(array, dtype=float, order="C", copy=True)
    out.setflags(write=False)
    return out


def nearest_action(u: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Index of the nearest discrete action for each row of ``u`` (ties to the first).

    Parameters
    ----------
    u : ndarray, shape (M, m) or (m,)
        Inputs.
    actions : ndarray, shape (n_actions, m)
        The discrete actions.

    """
    u2 = np.atleast_2d(u)
    dist = ((u2[:, None, :] - actions[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(dist, axis=1)


class Policy(ABC):
    """A state-feedback policy ``u = h(x)`` with explicit parameters.

    Subclasses set :attr:`kind` and implement :meth:`__call__`,
    :meth:`action_index`, :attr:`parameters`, :meth:`with_parameters`,
    :meth:`stacked_inputs` and the file hooks :meth:`_to_arrays` /
    :meth:`_from_arrays`.
    """

    #: The kind's name: the ``kind`` key of ``policy.npz``.
    kind: ClassVar[str] = ""
    _kinds: ClassVar[dict[str, type[Policy]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("kind"):     # a subclass that inherits its kind does not take it
            Policy._kinds[cls.kind] = cls

    # -- what every policy has ---------------------------------------------------------
    input_low: np.ndarray
    input_high: np.ndarray

    @property
    @abstractmethod
    def nstates(self) -> int:
        """Length of the state vector the policy takes."""

    @property
    def ninputs(self) -> int:
        """Length of the input vector the policy returns."""
        return int(self.input_low.size)

    @property
    @abstractmethod
    def parameters(self) -> np.ndarray:
        """The parameter array, read-only (policies are immutable)."""

    @abstractmethod
    def with_parameters(self, params: np.ndarray) -> Policy:
        """A policy of the same kind and structure with other parameters.

        Parameters
        ----------
        params : ndarray
            New parameters, of the shape of :attr:`parameters`.

        """

    @abstractmethod
    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Inputs for states: shape (m,) for one state (n,), (M, m) for (M, n)."""

    @abstractmethod
    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Index of the discrete action the learner applies at each state of ``x`` (M, n)."""

    def act(self, x: np.ndarray) -> int:
        """Discrete action index at one state (the learner's per-step call).

        Parameters
        ----------
        x : ndarray, shape (n,)
            One state.

        """
        return int(self.action_index(np.asarray(x, dtype=float)[None, :])[0])

    @abstractmethod
    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Inputs of ``S`` parameter snapshots at once.

        Parameters
        ----------
        params : ndarray, shape ``(S, *parameters.shape)``
        x : ndarray, shape (S, M, n)
            States, one batch per snapshot.

        Returns
        -------
        ndarray, shape (S, M, m)
            The inputs each snapshot's policy applies (as :meth:`__call__`).
        """

    def compiled(self) -> CompiledPolicy | None:
        """The form the compiled per-step loop runs, or None (then Python steps).

        The compiled form stands in for the policy's own methods: the learner's
        compiled steps replace :meth:`act`, :meth:`action_index` and
        ``action_index_at_features``, the compiled scorer replaces
        :meth:`stacked_inputs`, and both assume the inputs of :meth:`__call__`.
        It is therefore None for a subclass that overrides any of these methods
        below the class defining ``_compile``: it inherits a compiled form made
        for its parent's inputs, not its own, so its runs take the Python steps
        and its scores the numpy path. A subclass that changes the inputs and
        keeps a compiled form overrides ``_compile`` too, with one that computes
        its inputs.

        Made once per policy (policies are immutable); the loop asks for it at
        every segment.
        """
        try:
            return self._compiled_form
        except AttributeError:
            form = self._compile() if _compile_is_own(type(self)) else None
            self._compiled_form: CompiledPolicy | None = form
            return form

    def _compile(self) -> CompiledPolicy | None:
        """The compiled form (subclasses with a kernel kind override this)."""
        return None

    def pieces(self) -> PolicyPieces | None:
        """What the policy's inputs are made of (:class:`~lqrl.policies.pieces.PolicyPieces`),
        or None: then only its Python methods evaluate it.

        The exports, the compiled loop and the compiled scorer read the pieces,
        never the kind's name. None for a subclass that overrides one of the
        evaluating methods below the class defining ``_pieces`` (it would
        inherit pieces that describe its parent's inputs, as :meth:`compiled`
        explains); a subclass that changes the inputs overrides ``_pieces`` too.
        """
        return self._pieces() if _hook_is_own(type(self), "_pieces") else None

    def _pieces(self) -> PolicyPieces | None:
        """The kind's pieces (subclasses made of them override this)."""
        return None

    def _compiled_from_pieces(self) -> CompiledPolicy | None:
        """The compiled form :func:`~lqrl.policies.pieces.compiled_form` derives from
        :meth:`_pieces` (what a kind's ``_compile`` returns)."""
        form = compiled_form(self._pieces())
        return None if form is None else CompiledPolicy(*form)

    def describe(self) -> str:
        """One line: kind, sizes, the policy's hash."""
        return f"{self.kind} policy, {self.nstates} states -> {self.ninputs} inputs, " \
               f"{self.parameters.size} parameters (sha256 {self.parameter_hash()[:12]})"

    def _identity_arrays(self) -> list[np.ndarray]:
        """The arrays that, with :attr:`kind`, determine what the policy does (hashed by
        :meth:`parameter_hash`); the parameters by default."""
        return [self.parameters]

    def parameter_hash(self) -> str:
        """The policy's identity: SHA-256 (hex) of everything that determines its actions.

        Hashed, in this order: the kind (UTF-8), then each array of the kind's
        identity, its shape (as text) and its values as little-endian float64
        (sizes as int64). For an RBF policy these are the grid's ``low``,
        ``high``, ``sizes`` and ``widths``, the parameters, the discrete actions
        (if any), the input bounds (a monotone policy saturates to them), the
        gain (``lqr-plus-rbf``) and the periods (if a state is periodic). Two
        policies with equal hashes act identically; exported files record it
        (:func:`lqrl.export.policy_hash` is this hash).
        """
        h = hashlib.sha256(self.kind.encode())
        for arr in self._identity_arrays():
            a = np.ascontiguousarray(arr)
            h.update(str(a.shape).encode())
            h.update(a.astype("<i8" if a.dtype.kind in "iu" else "<f8").tobytes())
        return h.hexdigest()

    # -- the policy.npz format -----------------------------------------------------------
    @abstractmethod
    def _to_arrays(self) -> dict[str, np.ndarray]:
        """The file's arrays (every key of :data:`FILE_KEYS` but ``kind``)."""

    @classmethod
    @abstractmethod
    def _from_arrays(cls, data: dict[str, np.ndarray], path: Path) -> Policy:
        """Build the policy from a file's arrays (keys already checked)."""

    def save(self, path: str | os.PathLike) -> Path:
        """Write the policy to ``path`` (``policy.npz`` format), atomically.

        Keys: ``kind``, ``low``, ``high``, ``sizes``, ``widths`` (the RBF grid;
        ``periodic``, one bool per state, only if a state is periodic),
        ``params`` (flat grid index in C order, ``i_1`` slowest), ``actions``
        (``(n_actions, ninputs)``, may be empty), ``input_low``, ``input_high``,
        and ``format_version`` (:data:`FORMAT_VERSION`, an integer).
        """
        buf = io.BytesIO()
        np.savez(buf, kind=np.array(self.kind), format_version=np.array(FORMAT_VERSION),
                 **self._to_arrays())
        target = Path(path)
        atomic_write_bytes(target, buf.getvalue())
        return target

    @staticmethod
    def load(path: str | os.PathLike) -> Policy:
        """Read a ``policy.npz`` (written by :meth:`save` or ``lqrl train``).

        Parameters
        ----------
        path : path-like
            A ``policy.npz`` file.

        """
        p = Path(path)
        data = read_npz(p, "path", "policy.npz")
        if missing := sorted(FILE_KEYS - data.keys()):
            raise ResultsError(f"{p}: missing keys {missing}")
        version = data.get("format_version", np.array(1))
        if np.ndim(version) != 0 or not np.issubdtype(np.asarray(version).dtype, np.integer) \
                or not 1 <= int(version) <= FORMAT_VERSION:
            raise ResultsError(f"{p}: format_version must be an integer from 1 to "
                               f"{FORMAT_VERSION} (this lqrl's), got {version!r}; a newer "
                               "lqrl wrote it")
        kind = str(data["kind"])
        _import_builtin_kinds()
        cls = Policy._kinds.get(kind)
        if cls is None:
            raise ResultsError(f"{p}: kind must be one of {sorted(Policy._kinds)}, got {kind!r}")
        try:
            return cls._from_arrays(data, p)
        except (ValueError, TypeError) as exc:   # InvalidParameterError is a ValueError
            raise ResultsError(f"{p}: not a valid {kind} policy: {exc}") from exc

    def export(self, format: str, out: str | os.PathLike, **options: Any) -> list[Path]:
        """Export the policy as a controller: C source, an FMU or a CasADi function.

        Calls the exporter named by :data:`EXPORTER` (:func:`lqrl.export.export_policy`
        unless another was registered with :func:`set_exporter`); see it for the
        formats and ``options``. Returns the files written.

        Parameters
        ----------
        format : {"c", "fmu", "casadi"}
            The export format.
        out : path-like
            Where to write (a folder for ``c``, a file for the others).
        **options
            Passed on to the exporter (``problem``, names, units, ``model_identifier``).

        """
        return _exporter()(self, format, out, **options)


def registered_kinds() -> dict[str, type[Policy]]:
    """Every registered kind of policy: its :attr:`Policy.kind` and its class.

    lqrl's own kinds and every subclass defined so far that sets a ``kind``
    (a class registers itself when it is defined).
    """
    _import_builtin_kinds()
    return dict(Policy._kinds)


def _import_builtin_kinds() -> None:
    """Register lqrl's own kinds (each module registers its class when imported)."""
    import lqrl.policies.greedy
    import lqrl.policies.lqr_plus
    import lqrl.policies.monotone
    import lqrl.policies.tabulated  # noqa: F401


#: The function :meth:`Policy.export` calls, as ``"module:function"``: the export layer
#: sits above the policies, which name it instead of importing it (an entry point).
EXPORTER: str = "lqrl.export:export_policy"
_exporter_override: list[Callable[..., list[Path]]] = []


def set_exporter(function: Callable[..., list[Path]] | None) -> None:
    """Make :meth:`Policy.export` call ``function(policy, format, out, **options)``
    (None: back to :data:`EXPORTER`)."""
    _exporter_override[:] = [] if function is None else [function]


def _exporter() -> Callable[..., list[Path]]:
    if _exporter_override:
        return _exporter_override[0]
    module, _, name = EXPORTER.partition(":")
    return getattr(importlib.import_module(module), name)


#: The methods a compiled form computes for (see :meth:`Policy.compiled`).
COMPILED_METHODS = ("__call__", "stacked_inputs", "act", "action_index",
                    "action_index_at_features")


def grid_fields(data: dict[str, np.ndarray], path: Path
                ) -> tuple[list[int], tuple[bool, ...] | None]:
    """The grid sizes and the optional periodic flags a ``policy.npz`` records.

    Parameters
    ----------
    data : dict
        The file's arrays.
    path : Path
        The file, named in the error.

    Returns
    -------
    sizes : list of int
    periodic : tuple of bool or None
    """
    sizes = np.asarray(data["sizes"])
    if sizes.ndim != 1 or not np.issubdtype(sizes.dtype, np.integer):
        raise ResultsError(f"{path}: sizes must be a vector of integers, got "
                           f"{sizes.dtype} array {sizes.tolist()}")
    periodic = None
    if "periodic" in data:
        periodic = tuple(bool(v) for v in np.asarray(data["periodic"]).reshape(-1))
    return [int(s) for s in sizes], periodic


def _compile_is_own(cls: type) -> bool:
    """True unless ``cls`` or a class between it and the one defining ``_compile``
    (in the method resolution order) defines one of :data:`COMPILED_METHODS`."""
    return _hook_is_own(cls, "_compile")


def _hook_is_own(cls: type, hook: str) -> bool:
    """True unless ``cls`` or a class between it and the one defining ``hook`` (in the
    method resolution order) defines one of :data:`COMPILED_METHODS`."""
    for klass in cls.__mro__:
        if hook in vars(klass):
            return True
        if any(name in vars(klass) for name in COMPILED_METHODS):
            return False
    return True


class RBFPolicy(Policy):
    """A policy whose parameters weigh normalized RBFs on a grid (:class:`RBFGrid`)."""

    grid: RBFGrid

    @property
    def nstates(self) -> int:
        return self.grid.ndim

    def _grid_arrays(self) -> dict[str, np.ndarray]:
        g = self.grid
        out = {"low": g.low, "high": g.high, "sizes": np.array(g.sizes), "widths": g.widths}
        if any(g.periodic):              # optional key: files without it have none
            out["periodic"] = np.array(g.periodic, dtype=bool)
        return out

    @staticmethod
    def _grid_from(data: dict[str, np.ndarray], path: Path) -> RBFGrid:
        sizes, periodic = grid_fields(data, path)
        return RBFGrid(data["low"], data["high"], sizes, data["widths"], periodic)

    def _identity_arrays(self) -> list[np.ndarray]:
        g = self.grid
        arrays = [g.low, g.high, np.asarray(g.sizes, dtype="<i8"), g.widths, self.parameters]
        actions = getattr(self, "actions", None)
        if actions is not None:
            arrays.append(np.asarray(actions, dtype=float))
        pieces = self._pieces()
        if pieces is None or pieces.output != "argmax":  # argmax ignores the input box
            arrays += [self.input_low, self.input_high]
        gain = getattr(self, "gain", None)
        if gain is not None:
            arrays.append(np.asarray(gain, dtype=float))
        if any(getattr(g, "periodic", ())):
            arrays.append(np.asarray(g.periods, dtype=float))
        return arrays

    def features(self, x: np.ndarray) -> np.ndarray:
        """Normalized RBF values of states ``x`` (M, n) -> (M, N)."""
        return self.grid(np.atleast_2d(np.asarray(x, dtype=float)))

    def _stacked_features(self, x: np.ndarray) -> np.ndarray:
        s = x.shape[0]
        return self.grid(x.reshape(-1, x.shape[-1])).reshape(s, -1, self.grid.size)

