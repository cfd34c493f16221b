"""From a learned policy to a controller: C99 source, an FMI 2.0 FMU, a CasADi function.

:func:`export_policy` is the one entry point (``lqrl export`` and
``Policy.export`` call it); :func:`cosimulate` (in :mod:`lqrl.export.cosim`)
runs an exported controller FMU in closed loop with a plant.

==========  ==========================================  ==============================
format      writes                                      see
==========  ==========================================  ==============================
``c``       ``lqrl_policy.c`` + ``lqrl_policy.h``       :mod:`lqrl.export.c_code`
``fmu``     an FMI 2.0 co-simulation ``.fmu``           :mod:`lqrl.export.controller_fmu`
``casadi``  a ``.casadi`` file (``Function.save``)      :mod:`lqrl.export.casadi_fn`
==========  ==========================================  ==============================

Every export records the lqrl version, the policy's parameter hash
(:func:`policy_hash`), the problem's name when one is given, and the state
and input names and units.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lqrl._validation import fail
from lqrl.errors import InvalidParameterError, ResultsError
from lqrl.export._spec import PolicySpec, describe, policy_hash
from lqrl.io.folders import check_output_name
from lqrl.problems.record import ProblemRecord

__all__ = ["FORMATS", "PolicySpec", "describe", "export_policy", "policy_hash",
           "read_policy"]

#: The export formats.
FORMATS: tuple[str, ...] = ("c", "fmu", "casadi")
_SUFFIX = {"fmu": ".fmu", "casadi": ".casadi"}


def read_policy(path: str | os.PathLike[str]) -> tuple[Any, ProblemRecord | str | None]:
    """Load a ``policy.npz``, or the ``policy.npz`` of a ``lqrl train`` output folder.

    Parameters
    ----------
    path : path-like
        A ``policy.npz`` or a ``lqrl train`` folder.

    Returns
    -------
    policy : Policy
    problem : ProblemRecord, str or None
        The problem the folder's ``run.json`` records (its ``problem`` entry: name,
        box, names, units, ``dt``); for a ``run.json`` without one, the problem it
        names (``config.problem``, a registry name); None without a ``run.json``.

    Raises
    ------
    InvalidParameterError
        If ``path`` is neither a file nor a folder holding ``policy.npz``.
    ResultsError
        If the policy file is corrupt.
    """
    from lqrl import load_policy

    p = Path(path)
    problem: ProblemRecord | str | None = None
    if p.is_dir():
        run = p / "run.json"
        if run.is_file():
            problem = _recorded_problem(run)
        p = p / "policy.npz"
    if not p.is_file():
        raise fail("policy", "a policy.npz file or a 'lqrl train' output folder holding one",
                   str(path))
    return load_policy(p), problem


def _recorded_problem(run: Path) -> ProblemRecord | str | None:
    """The problem ``run`` (a ``run.json``) records, or the name it gives, or None."""
    try:
        info = json.loads(run.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ResultsError(f"{run}: not a JSON run record ({exc})") from exc
    if not isinstance(info, dict):
        return None
    if "problem" in info:
        try:
            return ProblemRecord.from_dict(info["problem"])
        except InvalidParameterError as exc:
            raise ResultsError(f"{run}: {exc}") from exc
    name = info.get("config", {}).get("problem") if isinstance(info.get("config"), dict) \
        else None
    return name if isinstance(name, str) else None


def _check_out(fmt: str, out: str | os.PathLike[str]) -> Path:
    target = check_output_name(out)
    if fmt == "c" and target.suffix.lower() in (".c", ".h"):
        raise fail("out", "a folder for lqrl_policy.c and lqrl_policy.h (the c format writes "
                   f"two files), not a file name: e.g. {str(target.with_suffix(''))!r}",
                   str(out))
    if fmt in _SUFFIX and target.suffix != _SUFFIX[fmt]:
        raise fail("out", f"a file name ending in {_SUFFIX[fmt]} for the {fmt} format",
                   str(out))
    parent = target.parent
    if not parent.is_dir():
        raise fail("out", "a path in an existing folder", f"{str(out)!r} (no folder "
                   f"{str(parent)!r})")
    if fmt == "c" and target.exists() and not target.is_dir():
        raise fail("out", "a folder for the C source and header", f"{str(out)!r} (a file)")
    return target


def export_policy(policy: Any, format: str, out: str | os.PathLike[str], *,
                  problem: Any = None, state_names: Sequence[str] | None = None,
                  input_names: Sequence[str] | None = None,
                  state_units: Sequence[str] | None = None,
                  input_units: Sequence[str] | None = None,
                  model_identifier: str = "lqrl_controller") -> list[Path]:
    """Export ``policy`` as C source, an FMU or a CasADi function.

    Parameters
    ----------
    policy : Policy or path-like
        A :class:`~lqrl.policies.GreedyQPolicy` or
        :class:`~lqrl.policies.MonotoneRBFPolicy`, or the path of a
        ``policy.npz`` or of a ``lqrl train`` output folder.
    format : {"c", "fmu", "casadi"}
    out : path-like
        ``c``: a folder (created if its parent exists) receiving
        ``lqrl_policy.c`` and ``lqrl_policy.h``; ``fmu``: a ``.fmu`` file;
        ``casadi``: a ``.casadi`` file (plus a ``.txt`` with the provenance).
    problem : Problem, ProblemRecord or str, optional
        The problem (or its registry name) the policy controls: names, units,
        state box, input box of a greedy policy and the FMU's step size come
        from it. When not given, the problem a train folder's ``run.json``
        records.
    state_names, input_names : sequence of str, optional
        Variable names (default: the problem's labels, else ``x1..xn`` and
        ``u1..um``); the FMU's inputs and outputs carry them.
    state_units, input_units : sequence of str, optional
        Units (default: known for the registry problems, else none).
    model_identifier : str
        The FMU's model identifier (the name of its shared library).

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    InvalidParameterError
        Unknown format, an output path in a missing folder or with the wrong
        suffix, names or units of the wrong count, a problem of other sizes.
    ResultsError
        A corrupt policy file.
    DependencyError
        The FMU cannot be compiled (CMake or a C compiler missing).
    """
    if format not in FORMATS:
        raise fail("format", f"one of {list(FORMATS)}", format)
    if isinstance(policy, (str, os.PathLike)):
        policy, named = read_policy(policy)
        problem = problem if problem is not None else named
    if isinstance(problem, str):
        from lqrl.problems.registry import get_problem

        problem = get_problem(problem)
    target = _check_out(format, out)
    spec = describe(policy, problem, state_names=state_names, input_names=input_names,
                    state_units=state_units, input_units=input_units)
    if format == "c":
        from lqrl.export.c_code import write_c

        return write_c(spec, target)
    if format == "casadi":
        from lqrl.export.casadi_fn import write_casadi

        return write_casadi(spec, target)
    from lqrl.export.controller_fmu import build_controller_fmu

    return [build_controller_fmu(spec, target, model_identifier=model_identifier)]
