"""Closed-loop co-simulation of an exported controller FMU with a plant.

The controller is an FMI 2.0 co-simulation FMU (e.g. from
``lqrl export --format fmu``) stepped through fmpy's :class:`~fmpy.fmi2.FMU2Slave`;
the plant is anything satisfying :class:`~lqrl.plants.Plant`: the problem's
linear model, an FMU (``fmu:PATH[?OPTIONS]`` or a ``.fmu`` path, through
:func:`lqrl.plants.spec.make_plant`) or a plant object. Every sampling period
``dt`` the master sets the controller's inputs to the measured state ``x``,
reads its outputs ``u`` (direct feedthrough), saturates them to the problem's
input box, records the reward ``ρ(x, u)``, steps the plant with ``u`` and
advances the controller with ``fmi2DoStep`` -- the same sequence as
:func:`lqrl.rollout`.

Variables are matched by name: the controller's inputs must be the plant's
state names and its outputs the plant's input names (in any order).
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import tempfile
import zipfile
from collections.abc import Sequence
from ctypes import c_double, c_uint
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np

from lqrl._validation import as_matrix, check_positive, fail
from lqrl.errors import InvalidParameterError, PlantError
from lqrl.io.atomic import atomic_write_text

__all__ = ["ControllerFMU", "cosimulate", "plant_names", "trajectory_figure",
           "write_trajectory"]


class ControllerFMU:
    """A controller FMU (inputs: states, outputs: plant inputs) ready to step.

    Parameters
    ----------
    path : path-like
        An FMI 2.0 co-simulation FMU with a binary for this platform.
    dt : float
        Communication step size (s).

    Attributes
    ----------
    input_names, output_names : tuple of str
        The FMU's Real inputs and outputs, in model-description order.
    problem : str or None
        The problem recorded by ``lqrl export`` (vendor annotation), if any.
    """

    def __init__(self, path: str | os.PathLike[str], dt: float) -> None:
        import fmpy
        from fmpy.fmi2 import FMU2Slave

        p = Path(path).expanduser()
        if not p.is_file():
            raise fail("controller", "an existing controller FMU file", str(path))
        try:
            md = fmpy.read_model_description(str(p))
        except Exception as exc:  # zipfile, lxml and fmpy raise many kinds
            raise fail("controller", "an FMU (zip archive with a valid modelDescription.xml)",
                       f"{str(path)!r} ({type(exc).__name__}: {exc})") from exc
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise fail("controller", "an FMI 2.0 co-simulation FMU",
                       f"{str(path)!r} (FMI {md.fmiVersion})")
        reals = [v for v in md.modelVariables if v.type == "Real"]
        ins = [v for v in reals if v.causality == "input"]
        outs = [v for v in reals if v.causality == "output"]
        self.input_names = tuple(v.name for v in ins)
        self.output_names = tuple(v.name for v in outs)
        self.problem = _vendor_problem(p)
        self.dt = check_positive("dt", dt)
        self._in_vr = (c_uint * len(ins))(*[v.valueReference for v in ins])
        self._out_vr = (c_uint * len(outs))(*[v.valueReference for v in outs])
        self._x = (c_double * len(ins))()
        self._u = (c_double * len(outs))()
        self._dir = tempfile.mkdtemp(prefix="lqrl-controller-")
        self._fmu: Any = None
        try:
            fmpy.extract(str(p), self._dir)
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._dir,
                            modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName="controller")
            fmu.instantiate()
            self._fmu = fmu
        except Exception as exc:
            self.close()
            raise PlantError(f"controller FMU {str(p)!r} could not be loaded: {exc}") from exc
        self._t = 0.0
        self._started = False

    def start(self, t0: float = 0.0) -> None:
        """(Re-)initialise the controller at time ``t0``."""
        fmu = self._fmu
        if self._started:
            fmu.reset()
        fmu.setupExperiment(startTime=t0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self._t, self._started = t0, True

    def act(self, x: Sequence[float]) -> np.ndarray:
        """Set the inputs to ``x``, read the outputs, advance one step; returns the outputs."""
        fmu = self._fmu
        self._x[:] = list(map(float, x))
        fmu.fmi2SetReal(fmu.component, self._in_vr, len(self._x), self._x)
        fmu.fmi2GetReal(fmu.component, self._out_vr, len(self._u), self._u)
        u = np.array(self._u[:])
        fmu.fmi2DoStep(fmu.component, self._t, self.dt, 1)
        self._t += self.dt
        return u

    def close(self) -> None:
        """Terminate and free the instance, delete the extracted folder (idempotent)."""
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                if self._started:
                    fmu.terminate()
                fmu.freeInstance()
            finally:
                fmu.freeLibrary()
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> ControllerFMU:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _vendor_problem(path: Path) -> str | None:
    try:
        with zipfile.ZipFile(path) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (KeyError, OSError, zipfile.BadZipFile, ET.ParseError):
        return None
    node = root.find("./VendorAnnotations/Tool[@name='lqrl']/Policy")
    name = None if node is None else node.get("problem")
    return name or None


def plant_names(plant: Any, problem: Any) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """State and input names of a plant spec (``"problem"``, ``"linear"``, ``"fmu:..."``) or
    plant object.

    ``"problem"``, ``"linear"`` and plant objects use the problem's labels (as the exports
    do); an FMU spec its variable mapping (default the DC motor FMU's).
    """
    from lqrl.export._spec import _names

    if isinstance(plant, str) and plant.startswith("fmu:"):
        from lqrl.plants.fmu import DC_MOTOR_INPUTS, DC_MOTOR_STATES
        from lqrl.plants.spec import parse_fmu_spec

        _, options = parse_fmu_spec(plant)
        return (tuple(options.get("state_names", DC_MOTOR_STATES)),
                tuple(options.get("input_names", DC_MOTOR_INPUTS)))
    return (_names("state_names", None, list(problem.system.state_labels), problem.nstates, "x"),
            _names("input_names", None, list(problem.system.input_labels), problem.ninputs,
                   "u"))


def _plant_spec(plant: Any) -> Any:
    if isinstance(plant, os.PathLike) or (isinstance(plant, str) and plant.endswith(".fmu")
                                          and not plant.startswith("fmu:")):
        return f"fmu:{plant}"
    return plant


def _match(ctrl: ControllerFMU, states: Sequence[str],
           inputs: Sequence[str]) -> tuple[list[int], list[int]]:
    """Permutations: plant state -> controller input, controller output -> plant input."""
    if set(ctrl.input_names) != set(states) or set(ctrl.output_names) != set(inputs) or len(
            ctrl.input_names) != len(states) or len(ctrl.output_names) != len(inputs):
        raise InvalidParameterError(
            "controller/plant: expected the controller's inputs to be the plant's states and "
            "its outputs the plant's inputs (by name), got controller inputs "
            f"{list(ctrl.input_names)} vs plant states {list(states)}, controller outputs "
            f"{list(ctrl.output_names)} vs plant inputs {list(inputs)}; export the controller "
            "with matching --state-names/--input-names or map the plant's variables")
    return ([list(states).index(n) for n in ctrl.input_names],
            [list(ctrl.output_names).index(n) for n in inputs])


def cosimulate(controller: str | os.PathLike[str], plant: Any = "problem", problem: Any = None,
               *, x0: Sequence[float], duration: float,
               state_names: Sequence[str] | None = None,
               input_names: Sequence[str] | None = None) -> dict[str, Any]:
    """Simulate the controller FMU in closed loop with ``plant`` from ``x0``.

    Parameters
    ----------
    controller : path-like
        The controller FMU.
    plant : str, path-like or Plant
        ``"problem"`` (the problem's own plant, the default), ``"linear"`` (its
        linear model), ``"fmu:PATH[?OPTIONS]"`` or a ``.fmu`` path, or a
        :class:`~lqrl.plants.Plant` (not closed here).
    problem : Problem or str, optional
        Sampling period, boxes and reward; default the problem the controller
        FMU records, which must then be a registry problem.
    x0 : sequence of float
        Initial state, inside the state box.
    duration : float
        Simulated time (s); ``round(duration / dt)`` steps.
    state_names, input_names : sequence of str, optional
        The plant's variable names (default :func:`plant_names`).

    Returns
    -------
    dict
        ``t`` (K+1,), ``x`` (K+1, n), ``u`` (K, m), ``r`` (K,) as
        :func:`lqrl.rollout`, plus ``state_names`` and ``input_names``.

    Raises
    ------
    InvalidParameterError
        The controller's variable names do not match the plant's (the message
        lists both sides), ``x0`` outside the box, no problem known.
    PlantError
        An FMU cannot be loaded or fails while stepping.
    """
    from lqrl.plants.spec import make_plant
    from lqrl.problems.registry import get_problem

    if problem is None or isinstance(problem, str):
        name = problem
        if name is None:
            probe = ControllerFMU(controller, 1.0)
            name = probe.problem
            probe.close()
            if name is None:
                raise fail("problem", "a problem (the controller FMU records none)", None)
        problem = get_problem(name)
    steps_dt = float(problem.dt)
    x_init = problem.check_states("x0", as_matrix("x0", np.ravel(x0),
                                                  (problem.nstates,))[None])[0]
    steps = int(round(check_positive("duration", duration) / steps_dt))
    spec = _plant_spec(plant)
    default_states, default_inputs = plant_names(spec, problem)
    states = tuple(state_names) if state_names is not None else default_states
    inputs = tuple(input_names) if input_names is not None else default_inputs
    with ControllerFMU(controller, steps_dt) as ctrl:
        to_ctrl, to_plant = _match(ctrl, states, inputs)
        own = isinstance(spec, str)
        sim = make_plant(spec, problem) if own else spec
        try:
            ctrl.start(0.0)
            x = sim.reset(x_init)
            xs, us, rs = [x], [], []
            for _ in range(steps):
                u = problem.saturate_input(ctrl.act(x[to_ctrl])[to_plant])
                rs.append(problem.reward(x, u))
                x = sim.step(u)
                xs.append(x)
                us.append(u)
        finally:
            if own:
                sim.close()
    return {"t": np.arange(steps + 1) * steps_dt, "x": np.array(xs),
            "u": np.array(us).reshape(steps, problem.ninputs), "r": np.array(rs),
            "state_names": states, "input_names": inputs}


def write_trajectory(trajectory: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``t``, the states, the inputs and the reward as CSV (one row per time).

    The last row (the final state) has empty input and reward cells.
    """
    t, x, u, r = (np.asarray(trajectory[k]) for k in ("t", "x", "u", "r"))
    p = Path(path)
    f = io.StringIO()
    w = csv.writer(f, lineterminator="\n")
    w.writerow(["t", *trajectory["state_names"], *trajectory["input_names"], "reward"])
    for k in range(len(t)):
        tail = [repr(float(v)) for v in u[k]] + [repr(float(r[k]))] if k < len(r) else (
            [""] * (u.shape[1] + 1))
        w.writerow([repr(float(t[k])), *(repr(float(v)) for v in x[k]), *tail])
    atomic_write_text(p, f.getvalue())
    return p


def trajectory_figure(trajectory: dict[str, Any], title: str = "") -> Any:
    """States, inputs and reward against time, one row each (Fig. 2's trajectory panels)."""
    from matplotlib.figure import Figure

    t, x, u, r = (np.asarray(trajectory[k]) for k in ("t", "x", "u", "r"))
    rows = ([(t, x[:, i], n, "plot") for i, n in enumerate(trajectory["state_names"])]
            + [(t[:-1], u[:, j], n, "step") for j, n in enumerate(trajectory["input_names"])]
            + [(t[:-1], r, "reward r [-]", "plot")])
    fig = Figure(figsize=(6.0, 1.9 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), 1, squeeze=False)[:, 0]
    for ax, (tt, yy, label, kind) in zip(axes, rows):
        if kind == "step":
            ax.step(tt, yy, where="post")
        else:
            ax.plot(tt, yy)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1])
    axes[0].set_title(title or f"closed loop from x0 = {np.array2string(x[0], precision=3)}",
                      fontsize="medium")
    axes[-1].set_xlabel("time t [s]")
    return fig
