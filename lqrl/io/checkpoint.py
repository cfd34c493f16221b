"""Checkpoints of a learning run: save its full state, restore it, continue.

A checkpoint is taken at the start of a trial, where nothing of the plant's
state is needed (every trial starts with a reset). It holds ``Γ``, ``z``, the
current policy parameters, the transitions since the last improvement, the
snapshots, the step counter, the random generator's state and, for the
monotone learner, the improvement samples, the QP statistics and the last QP's
targets. The file is a NumPy ``.npz`` archive written atomically (temporary
file, then :func:`os.replace`), so a run killed while writing keeps the
previous checkpoint.

Restoring rebuilds the CasADi conic and re-solves the last QP once, so that
qpOASES hot-starts the next improvement from the same active set as the
uninterrupted run did.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lqrl.errors import ResultsError
from lqrl.io.atomic import atomic_write_bytes
from lqrl.io.npz import read_npz

__all__ = ["LearnerState", "load_state", "save_state"]

_FORMAT = "lqrl-checkpoint-1"


@dataclass
class LearnerState:
    """Everything needed to continue a synchronous learning run.

    Attributes
    ----------
    algorithm : str
    next_step : int
        The step index at which the run continues (a trial start).
    rng_state : dict
        ``Generator.bit_generator.state`` at ``next_step``.
    gamma_matrix, z : ndarray
        The LSTD-Q accumulator.
    n_transitions : int
    params : ndarray
        The current policy parameters; ``params_last_step`` the last step they used.
    params_last_step : int
    pending_x, pending_a, pending_x_next : ndarray
        Transitions made since the last improvement.
    times : list of float
    snaps : ndarray
        Snapshot times and parameters so far.
    n_improvements, steps_done : int
    extras : dict
        Learner-specific arrays and values (monotone: samples, QP state).
    meta : dict
        Free-form description (configuration, seed) for the caller.
    """

    algorithm: str
    next_step: int
    rng_state: dict[str, Any]
    gamma_matrix: np.ndarray
    z: np.ndarray
    n_transitions: int
    params: np.ndarray
    params_last_step: int
    pending_x: np.ndarray
    pending_a: np.ndarray
    pending_x_next: np.ndarray
    times: list[float]
    snaps: np.ndarray
    n_improvements: int
    steps_done: int
    extras: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


_ARRAYS = ("gamma_matrix", "z", "params", "pending_x", "pending_a", "pending_x_next", "snaps")


def save_state(state: LearnerState, path: str | os.PathLike) -> Path:
    """Write ``state`` to ``path`` atomically; returns the path."""
    path = Path(path)
    arrays = {name: np.asarray(getattr(state, name)) for name in _ARRAYS}
    extra_arrays = {f"extra_{k}": np.asarray(v) for k, v in state.extras.items()
                    if isinstance(v, np.ndarray)}
    extra_values = {k: v for k, v in state.extras.items() if not isinstance(v, np.ndarray)}
    header = {
        "format": _FORMAT, "algorithm": state.algorithm, "next_step": state.next_step,
        "rng_state": state.rng_state, "n_transitions": state.n_transitions,
        "params_last_step": state.params_last_step, "times": list(state.times),
        "n_improvements": state.n_improvements, "steps_done": state.steps_done,
        "extras": extra_values, "meta": state.meta,
    }
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays, **extra_arrays)
    return atomic_write_bytes(path, buf.getvalue())


def load_state(path: str | os.PathLike) -> LearnerState:
    """Read a checkpoint written by :func:`save_state`.

    Every field is checked before anything is returned: the header's keys and
    their types, the generator state (a ``PCG64`` state dict), the array shapes
    against each other (``Γ`` square, ``z`` and the parameters of matching
    lengths, the pending transitions of one length) and finiteness.

    Raises
    ------
    ResultsError
        Naming the file and the field that is missing or wrong.
    """
    path = Path(path)
    data = read_npz(path, "checkpoint", "checkpoint")
    try:
        header = json.loads(str(data.pop("header")))
    except (ValueError, KeyError) as exc:
        raise ResultsError(f"checkpoint: expected an lqrl checkpoint, got {str(path)!r}, which "
                           "is not a readable checkpoint .npz file") from exc
    if not isinstance(header, dict) or header.get("format") != _FORMAT:
        got = header.get("format") if isinstance(header, dict) else type(header).__name__
        raise ResultsError(f"checkpoint: expected format {_FORMAT!r}, got "
                           f"{got!r} in {str(path)!r}")
    _check_header(header, path)
    missing = [name for name in _ARRAYS if name not in data]
    if missing:
        raise ResultsError(f"checkpoint: expected the arrays {', '.join(missing)} in "
                           f"{str(path)!r}, which are missing")
    _check_arrays(data, path)
    if len(header["times"]) != len(data["snaps"]):
        raise _bad(path, "times", f"one time per snapshot ({len(data['snaps'])})",
                   f"{len(header['times'])} times")
    extras: dict[str, Any] = dict(header["extras"])
    extras.update({k[len("extra_"):]: v for k, v in data.items() if k.startswith("extra_")})
    return LearnerState(
        algorithm=header["algorithm"], next_step=int(header["next_step"]),
        rng_state=header["rng_state"], n_transitions=int(header["n_transitions"]),
        params_last_step=int(header["params_last_step"]), times=list(header["times"]),
        n_improvements=int(header["n_improvements"]), steps_done=int(header["steps_done"]),
        extras=extras, meta=header["meta"], **{name: data[name] for name in _ARRAYS},
    )


#: Header fields and the check each must pass.
_INTEGERS = ("next_step", "n_transitions", "params_last_step", "n_improvements", "steps_done")


def _bad(path: Path, name: str, expected: str, got: Any) -> ResultsError:
    text = got if isinstance(got, str) else repr(got)
    if len(text) > 80:
        text = text[:77] + "..."
    return ResultsError(f"checkpoint: {name} in {str(path)!r}: expected {expected}, got {text}")


def _check_header(header: dict[str, Any], path: Path) -> None:
    """The header's fields have the types :func:`save_state` writes."""
    for name in ("algorithm", "rng_state", "extras", "meta", "times", *_INTEGERS):
        if name not in header:
            raise _bad(path, name, "a value", "none (the field is missing)")
    if not isinstance(header["algorithm"], str):
        raise _bad(path, "algorithm", "an algorithm name", header["algorithm"])
    for name in _INTEGERS:
        v = header[name]
        if isinstance(v, bool) or not isinstance(v, int) or v < (-1 if name ==
                                                                 "params_last_step" else 0):
            raise _bad(path, name, "a non-negative integer", v)
    for name in ("extras", "meta"):
        if not isinstance(header[name], dict):
            raise _bad(path, name, "a JSON object", header[name])
    if not isinstance(header["meta"].get("config", {}), dict):
        raise _bad(path, "meta.config", "a JSON object", header["meta"]["config"])
    times = header["times"]
    if not isinstance(times, list) or not all(
            isinstance(t, (int, float)) and not isinstance(t, bool) and np.isfinite(t)
            for t in times):
        raise _bad(path, "times", "a list of finite numbers", times)
    _check_rng(header["rng_state"], path)


def _check_rng(state: Any, path: Path) -> None:
    """A ``PCG64`` state dict as ``Generator.bit_generator.state`` returns it."""
    expected = "a PCG64 generator state {'bit_generator': 'PCG64', 'state': {'state', 'inc'}, ...}"
    if not isinstance(state, dict) or state.get("bit_generator") != "PCG64":
        raise _bad(path, "rng_state", expected, state)
    inner = state.get("state")
    if not isinstance(inner, dict) or not all(
            isinstance(inner.get(k), int) and not isinstance(inner.get(k), bool)
            and 0 <= inner[k] < 2 ** 128 for k in ("state", "inc")):
        raise _bad(path, "rng_state", expected, state)
    try:
        np.random.PCG64().state = state
    except (TypeError, ValueError, KeyError) as exc:
        raise _bad(path, "rng_state", expected, str(exc)) from exc


def _check_arrays(data: dict[str, np.ndarray], path: Path) -> None:
    """Shapes against each other, numeric and finite."""
    for name, arr in data.items():
        if arr.dtype.kind not in "biuf":
            if name.startswith("extra_") and arr.dtype.kind in "U":  # QP messages
                continue
            raise _bad(path, name, "a numeric array", f"dtype {arr.dtype}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise _bad(path, name, "finite values", f"{int(np.sum(~np.isfinite(arr)))} "
                       "NaN or infinite entries")
    g, z, params = data["gamma_matrix"], data["z"], data["params"]
    if g.ndim != 2 or g.shape[0] != g.shape[1] or g.shape[0] < 1:
        raise _bad(path, "gamma_matrix", "a square matrix", f"shape {g.shape}")
    if z.shape != (g.shape[0],):
        raise _bad(path, "z", f"shape ({g.shape[0]},) to match gamma_matrix {g.shape}",
                   f"shape {z.shape}")
    if params.size < 1:
        raise _bad(path, "params", "a non-empty array", f"shape {params.shape}")
    px, pa, pn = data["pending_x"], data["pending_a"], data["pending_x_next"]
    if pa.ndim != 1 or px.shape != pn.shape or (pa.size and (
            px.ndim != 2 or px.shape[0] != pa.size)):
        raise _bad(path, "pending_x", f"one row per pending action ({pa.size}) and the shape "
                   "of pending_x_next", f"shapes {px.shape}, {pa.shape}, {pn.shape}")
    if pa.size and (pa.dtype.kind not in "iu" or pa.min() < 0):
        raise _bad(path, "pending_a", "non-negative action indices", pa.min())
    snaps = data["snaps"]
    if snaps.shape[1:] != params.shape:
        raise _bad(path, "snaps", f"one array of the parameters' shape {params.shape} per "
                   "snapshot", f"shape {snaps.shape}")
