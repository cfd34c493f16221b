"""The learning curve in a Jupyter notebook, redrawn in place at every snapshot.

:class:`LiveCurve` is a :class:`~lqrl.watch.RunWatcher` that draws the
snapshot scores against simulated time with matplotlib and shows the figure
through IPython's display machinery as a PNG image: one output area, updated
in place (no new dependency, no interactive backend needed). Outside IPython it only
collects the points (``curve.times``, ``curve.scores``).

Examples
--------
In a notebook cell::

    live = LiveCurve(reference=lqr_score)
    learner = lqrl.MonotoneOnlineLSPI(problem)
    result = learner.learn(60.0, seed=0, callback=snapshot_callback(learner, live))
"""

from __future__ import annotations

import io
from typing import Any

from lqrl.watch.base import RunWatcher

__all__ = ["LiveCurve"]


class LiveCurve(RunWatcher):
    """Redraw the learning curve in place at every reported snapshot.

    Parameters
    ----------
    dt : float
        Sampling period (s), to turn steps into simulated time; set by
        :meth:`on_start` when the run reports it (``run_experiment``).
    reference : float, optional
        A score drawn as a dashed line (e.g. the saturated LQR's).
    title : str
        The axes' title.
    display : bool
        Show the figure through IPython (default: when running inside IPython).
    """

    def __init__(self, dt: float = 0.005, reference: float | None = None, *,
                 title: str = "learning curve", display: bool | None = None) -> None:
        from matplotlib.figure import Figure

        self.dt = float(dt)
        self.times: list[float] = []
        self.scores: list[float] = []
        self.references: dict[str, float] = {} if reference is None else {"reference": reference}
        self.figure = Figure(figsize=(6.4, 3.6), layout="constrained")
        self.axes = self.figure.subplots()
        self.title = title
        self._handle: Any = None
        self._display = _in_ipython() if display is None else bool(display)

    def on_start(self, *, dt: float, references: dict[str, float] | None = None,
                 description: str = "") -> None:
        """Take the run's sampling period and reference lines."""
        self.dt = float(dt)
        self.references.update(references or {})

    def on_reference(self, name: str, value: float) -> None:
        """Add a reference line."""
        self.references[name] = float(value)

    def on_snapshot(self, step: int, *, epsilon: float | None = None,
                    score: float | None = None, score_plant: float | None = None) -> None:
        """Add the snapshot's score on the model (or else on the plant) and redraw."""
        value = score if score is not None else score_plant
        if value is None:
            return
        self.times.append(step * self.dt)
        self.scores.append(float(value))
        self.redraw()

    def redraw(self) -> None:
        """Draw the points so far and update the notebook's output in place."""
        ax = self.axes
        ax.clear()
        order = sorted(range(len(self.times)), key=self.times.__getitem__)
        ax.plot([self.times[i] for i in order], [self.scores[i] for i in order], marker=".",
                label="score")
        for (name, value), style in zip(self.references.items(), ("--", ":", "-.")):
            ax.axhline(value, color="k", linestyle=style, label=name)
        ax.set_xlabel("simulated time [s]")
        ax.set_ylabel("score")
        ax.set_title(self.title)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
        if not self._display:
            return
        from IPython.display import Image, display

        image = Image(data=self.png(), format="png")
        if self._handle is None:
            self._handle = display(image, display_id=True)
        else:
            self._handle.update(image)

    def png(self) -> bytes:
        """The figure as PNG bytes (what the notebook shows)."""
        buffer = io.BytesIO()
        self.figure.savefig(buffer, format="png", dpi=100)
        return buffer.getvalue()


def _in_ipython() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    return get_ipython() is not None
