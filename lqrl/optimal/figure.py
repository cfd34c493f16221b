"""Heat maps of a 2-state DP solution: the value and the tabulated policy."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lqrl._validation import fail

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from lqrl.optimal.result import OptimalResult

__all__ = ["solution_figure"]


def solution_figure(result: OptimalResult, state_labels: Sequence[str] | None = None,
                    input_label: str = "u") -> Figure:
    """Two panels over the state box: the optimal value and the first input of the policy.

    Parameters
    ----------
    result : OptimalResult
        A solution of a 2-state problem.
    state_labels : sequence of 2 str, optional
        Axis labels (default ``x1``, ``x2``).
    input_label : str
        The policy panel's colour-bar label.

    Raises
    ------
    InvalidParameterError
        For a solution of another number of states.
    """
    from matplotlib.figure import Figure

    if result.grid.ndim != 2:
        raise fail("result", "a solution of a 2-state problem for the heat maps",
                   f"{result.grid.ndim} states")
    labels = list(state_labels) if state_labels is not None else ["x1", "x2"]
    x1, x2 = result.axes
    policy = result.policy.table[0].reshape(result.grid.sizes)
    fig = Figure(figsize=(10, 4), layout="constrained")
    for ax, data, title, cbar in zip(fig.subplots(1, 2), (result.value, policy),
                                     ("optimal value V*", "DP policy (greedy input)"),
                                     ("V*", input_label)):
        mesh = ax.pcolormesh(x1, x2, np.asarray(data).T, shading="nearest",
                             cmap="viridis" if cbar == "V*" else "coolwarm", rasterized=True)
        fig.colorbar(mesh, ax=ax, label=cbar)
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_title(title)
    return fig
