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
    """Read a checkpoint written by :func:`save_state`."""
    path = Path(path)
    data = read_npz(path, "checkpoint", "checkpoint")
    try:
        header = json.loads(str(data.pop("header")))
    except (ValueError, KeyError) as exc:
        raise ResultsError(f"checkpoint: expected an lqrl checkpoint, got {str(path)!r}, which "
                           "is not a readable checkpoint .npz file") from exc
    if header.get("format") != _FORMAT:
        raise ResultsError(f"checkpoint: expected format {_FORMAT!r}, got "
                           f"{header.get('format')!r} in {str(path)!r}")
    extras: dict[str, Any] = dict(header["extras"])
    extras.update({k[len("extra_"):]: v for k, v in data.items() if k.startswith("extra_")})
    return LearnerState(
        algorithm=header["algorithm"], next_step=int(header["next_step"]),
        rng_state=header["rng_state"], n_transitions=int(header["n_transitions"]),
        params_last_step=int(header["params_last_step"]), times=list(header["times"]),
        n_improvements=int(header["n_improvements"]), steps_done=int(header["steps_done"]),
        extras=extras, meta=header["meta"], **{name: data[name] for name in _ARRAYS},
    )
