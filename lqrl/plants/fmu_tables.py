"""Many transitions of an FMU plant at once: batch steps and transition tables.

A solver that needs the transition of many states (value iteration over a
grid) asks an FMU plant for :meth:`~lqrl.plants.fmu.FMUPlant.transition_table`
or, where the next state is a function of the plant's state and input alone,
:meth:`~lqrl.plants.fmu.BatchFMUPlant.batch_step`. :class:`FMUTransitions`
makes them on a second instance of the FMU (the *twin*, built by the plant's
:meth:`~lqrl.plants.fmu.FMUPlant.factory` on first use and closed with the
plant), so the plant's own instance and run are untouched, through the
twin's public steps: its compiled form (:meth:`compiled_fmu`, the functions
of :mod:`lqrl.plants.fmu_compiled`), or ``reset`` and ``step`` per pair.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lqrl._validation import fail
from lqrl.errors import PlantError

if TYPE_CHECKING:
    from lqrl.plants.capabilities import CompiledFMU
    from lqrl.plants.fmu import FMUPlant

__all__ = ["FMUTransitions", "checked_rows"]


def checked_rows(option: str, rows: np.ndarray, width: int, low: np.ndarray,
                 high: np.ndarray, box: str) -> np.ndarray:
    """``rows`` as a C-contiguous (M, width) float array inside ``[low, high]``.

    Parameters
    ----------
    option : str
        The parameter named in the error.
    rows : array_like
        The rows to check.
    width : int
        The length of every row.
    low, high : ndarray
        The box.
    box : str
        What the rows must lie inside, for the error (e.g. "states inside the
        state box").

    Raises
    ------
    InvalidParameterError
        A wrong shape, or rows outside the box or not finite (the first three named).
    """
    a = np.ascontiguousarray(np.atleast_2d(np.asarray(rows, dtype=float)))
    if a.ndim != 2 or a.shape[1] != width:
        raise fail(option, f"an array of shape (M, {width})", f"shape {a.shape}")
    outside = np.any((a < low) | (a > high) | ~np.isfinite(a), axis=1)
    if outside.any():
        raise fail(option, box, a[outside][:3])
    return a


class FMUTransitions:
    """Batch steps and transition tables of ``plant``, made on its twin.

    Parameters
    ----------
    plant : FMUPlant
        The plant whose transitions are asked for.
    """

    def __init__(self, plant: FMUPlant) -> None:
        self._plant = plant
        self._twin: FMUPlant | None = None
        #: (row, level) of the pair a failing table stopped at
        self._pair = (0, 0)

    def twin(self) -> FMUPlant:
        """The second instance (opened on first use)."""
        if self._twin is None:
            self._twin = self._plant.factory()()
        return self._twin

    def close(self) -> None:
        """Close the twin (idempotent)."""
        twin, self._twin = self._twin, None
        if twin is not None:
            twin.close()

    def _states(self, x: np.ndarray) -> np.ndarray:
        low, high = self._plant.state_bounds
        return checked_rows("x", x, low.size, low, high, "states inside the state box")

    def _inputs(self, option: str, u: np.ndarray, what: str) -> np.ndarray:
        low, high = self._plant.input_bounds
        return checked_rows(option, u, low.size, low, high,
                            f"{what} inside [{low.tolist()}, {high.tolist()}]")

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        """:meth:`lqrl.plants.fmu.BatchFMUPlant.batch_step`."""
        from lqrl.plants import fmu_compiled as fc

        x = self._states(x)
        u = np.ascontiguousarray(np.atleast_2d(u), dtype=float)
        m = self._plant.input_bounds[0].size
        if u.shape != (len(x), m):
            raise fail("x, u", f"arrays of shapes (M, {x.shape[1]}) and (M, {m})",
                       f"shapes {x.shape} and {u.shape}")
        self._inputs("u", u, "inputs")
        twin = self.twin()
        fmu = twin.compiled_fmu(u[:1])
        if fmu is None:
            raise PlantError(f"{twin!r} cannot be stepped in compiled code")
        out, err = np.empty_like(x), np.zeros(4)
        done = fc.batch(fmu.handle, x, u, float(t), fmu.dt, fmu.state_low, fmu.state_high,
                        fmu.hidden_start, out, err)
        if done < len(x):
            fmu.clock[:] = (float(t), 0.0)
            raise twin.compiled_failure(err)
        return out

    def table(self, x: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """:meth:`lqrl.plants.fmu.FMUPlant.transition_table`."""
        x = self._states(x)
        levels = self._inputs("levels", levels, "input levels")
        twin = self.twin()
        out = np.empty((len(x), len(levels), x.shape[1]))
        fmu = twin.compiled_fmu(levels)
        self._pair = (0, 0)
        try:
            if fmu is None:
                for r, row in enumerate(x):
                    for lv, u in enumerate(levels):
                        self._pair = (r, lv)
                        twin.reset(row)
                        out[r, lv] = twin.step(u)
            else:
                self._compiled(twin, fmu, x, levels, out)
        except PlantError as exc:
            r, lv = self._pair
            raise PlantError(f"{exc} (the transition of state {x[r].tolist()} under input "
                             f"{levels[lv].tolist()})") from exc
        return out

    def source(self) -> str:
        """:attr:`lqrl.plants.fmu.FMUPlant.transition_table_source`."""
        plant = self._plant
        fmu = plant.compiled_fmu(plant.input_bounds[0][None, :])
        if fmu is None:
            how = "transition table: reset and step per pair"
        elif plant.interface == "me":
            how = "transition table: compiled, continuous states restored per level"
        elif fmu.state_functions is not None and fmu.state_functions[0]:
            how = "transition table: compiled, FMU state restored per level"
        else:
            how = "transition table: compiled, re-initialised per pair"
        if plant.hidden_states:
            how += f"; hidden states {', '.join(plant.hidden_states)} at their reset values"
        return how

    def _compiled(self, twin: FMUPlant, fmu: CompiledFMU, x: np.ndarray, levels: np.ndarray,
                  out: np.ndarray) -> None:
        """The table on the twin, in compiled code."""
        from lqrl.plants import fmu_compiled as fc

        err, n_levels = np.zeros(4), len(levels)
        fmu.clock[:] = 0.0
        if twin.interface == "cs":
            functions = (fmu.state_functions if fmu.state_functions is not None
                         else np.zeros(3, dtype=np.int64))
            done = fc.table_cs(fmu.handle, functions, x, levels, 0.0, fmu.dt, fmu.state_low,
                               fmu.state_high, fmu.hidden_start, out, err)
            if done < len(x) * n_levels:
                self._pair = divmod(done, n_levels)
                raise self._failure(twin, err, x[done // n_levels])
            return
        for r, row in enumerate(x):
            first = 0
            while first < n_levels:        # again from the level after an event
                self._pair = (r, first)
                twin.reset(row)
                err[:] = 0.0
                done = first + fc.levels_me(fmu.handle, row, levels[first:], 0.0, fmu.dt,
                                            fmu.state_low, fmu.state_high, fmu.memory,
                                            fmu.scratch, out[r, first:], err)
                if done < n_levels and int(err[1]) != fc.F_REINITIALISE:
                    self._pair = (r, done)
                    raise self._failure(twin, err, row)
                first = done

    @staticmethod
    def _failure(twin: FMUPlant, err: np.ndarray, row: np.ndarray) -> PlantError:
        """The error of a failing compiled table: an FMU that did not take the row as
        its initial state fails :meth:`reset` the same way; any other failure is the
        one the plant's step raises."""
        from lqrl.plants import fmu_abi as fa

        if int(err[1]) == fa.F_NOT_TAKEN:
            twin.reset(row)                # raises the reset's error
            return PlantError(f"the FMU did not take the initial state {row.tolist()}")
        exc = twin.compiled_failure(err)
        return exc if isinstance(exc, PlantError) else PlantError(str(exc))
