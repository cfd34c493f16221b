"""Figures like the paper's Fig. 1 (learning curves) and Fig. 2 (policies and
controlled trajectories), drawn with matplotlib's object-oriented API.

The functions take data -- curves, confidence bands, policy maps, trajectories
-- and never learn anything. No display is needed: figures are
:class:`matplotlib.figure.Figure` objects rendered by the Agg (PNG) and PDF
canvases, without pyplot's global state. :func:`save_figure` writes PNG and PDF
files whose bytes depend only on the data.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from lqrl._validation import check_int, fail
from lqrl.io.atomic import atomic_write

__all__ = [
    "COLORS",
    "LABELS",
    "PolicyPanel",
    "learning_curves_figure",
    "policy_map",
    "policy_trajectories_figure",
    "save_figure",
]

#: Colours of the learner variants in every figure.
COLORS: dict[str, str] = {"monotone": "tab:blue", "online": "tab:orange",
                          "monotone-lqr-init": "tab:green"}
#: Legend labels of the learner variants.
LABELS: dict[str, str] = {"monotone": "online LSPI with monotone policies",
                          "online": "original online LSPI",
                          "monotone-lqr-init": "monotone, LQR-seeded"}

Band = tuple[np.ndarray, np.ndarray, np.ndarray]


def learning_curves_figure(times: np.ndarray, bands: Mapping[str, Band],
                           reference: float | None = None,
                           reference_label: str = "saturated LQR",
                           confidence: float = 0.95,
                           ylim: tuple[float, float] | None = None,
                           zoom: tuple[float, float] | None = None) -> Figure:
    """Mean score vs simulated time with confidence bands (the paper's Fig. 1).

    Parameters
    ----------
    times : ndarray, shape (S,)
        Snapshot times (s).
    bands : mapping
        ``{variant: (mean, low, high)}``, each of shape (S,) (see
        :func:`lqrl.reproduction.stats.curve_band`), drawn in this order with
        the colours and labels of :data:`COLORS` and :data:`LABELS` (other
        names get the next default colour and their name); one legend entry
        per curve shows its mean line over its band.
    reference : float, optional
        Score of a reference controller, drawn as a horizontal line.
    reference_label : str
    confidence : float
        Confidence level of the bands (for the legend).
    ylim : (float, float), optional
        Vertical range of the main panel; default all curves and bands.
    zoom : (float, float), optional
        Vertical range of a second panel below the first, showing the same
        curves close to convergence, where the bands of the full range are too
        thin to see.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = np.asarray(times, dtype=float)
    fig = Figure(figsize=(7.0, 4.2 if zoom is None else 7.0), layout="constrained")
    axes = fig.subplots(1 if zoom is None else 2, 1, squeeze=False,
                        gridspec_kw={"height_ratios": [1] if zoom is None else [1.2, 1]})[:, 0]
    for i, ax in enumerate(axes):
        # one legend entry per curve: its band and mean line drawn over each other
        handles: list[Any] = []
        labels: list[str] = []
        for k, (name, (mean, low, high)) in enumerate(bands.items()):
            color = COLORS.get(name, f"C{k}")
            band = ax.fill_between(t, low, high, color=color, alpha=0.25, linewidth=0)
            (line,) = ax.plot(t, mean, color=color, linewidth=1.8)
            handles.append((band, line))
            labels.append(f"{LABELS.get(name, name)}: mean, {confidence:.0%} CI")
        if reference is not None:
            handles.append(ax.axhline(reference, color="black", linestyle="--", linewidth=1.0))
            labels.append(f"{reference_label} ({reference:.1f})")
        ax.set_xlabel("simulated time t [s]")
        ax.set_ylabel("score (mean discounted return) [-]")
        ax.set_xlim(t[0], t[-1])
        ax.grid(True, alpha=0.3)
        if i == 0:
            if ylim is not None:
                ax.set_ylim(*ylim)
            ax.legend(handles, labels, loc="lower right", fontsize="small")
        else:
            ax.set_ylim(*zoom)
    if zoom is not None:
        axes[0].set_title("(a) full range", fontsize="medium")
        axes[1].set_title("(b) close to convergence", fontsize="medium")
    return fig


def policy_map(policy: Callable[[np.ndarray], np.ndarray], low: Sequence[float],
               high: Sequence[float], resolution: int = 201, *,
               axes: tuple[int, int] = (0, 1), at: Sequence[float] | None = None,
               input_index: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One input of a policy on a regular grid over two state axes of a box.

    Parameters
    ----------
    policy : callable
        Maps states (M, n) to inputs (M, m).
    low, high : sequence of n floats
        The state box.
    resolution : int
        Points per axis.
    axes : (int, int)
        The two state axes spanned (default the first two).
    at : sequence of n floats, optional
        The state the other axes are held at (default 0, clipped into the box).
    input_index : int
        Which input is shown.

    Returns
    -------
    x1 : ndarray, shape (resolution,)
    x2 : ndarray, shape (resolution,)
    u : ndarray, shape (resolution, resolution)
        ``u[j, i]`` is the input at ``(x1[i], x2[j])``.
    """
    n = check_int("resolution", resolution, 2)
    lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    i, j = axes
    if not (0 <= i < lo.size and 0 <= j < lo.size and i != j):
        raise fail("axes", f"two different state indices in [0, {lo.size})", axes)
    base = np.clip(np.zeros(lo.size) if at is None else np.asarray(at, dtype=float), lo, hi)
    x1 = np.linspace(lo[i], hi[i], n)
    x2 = np.linspace(lo[j], hi[j], n)
    g1, g2 = np.meshgrid(x1, x2)
    states = np.tile(base, (g1.size, 1))
    states[:, i], states[:, j] = g1.ravel(), g2.ravel()
    u = np.reshape(policy(states), (states.shape[0], -1))[:, input_index]
    return x1, x2, u.reshape(n, n)


@dataclass(frozen=True)
class PolicyPanel:
    """The data of one column of :func:`policy_trajectories_figure`.

    Attributes
    ----------
    title : str
    x1, x2 : ndarray
        Grid axes of the policy map.
    u : ndarray, shape (len(x2), len(x1))
        Policy output on the grid (see :func:`policy_map`).
    trajectory : mapping
        ``t`` (K+1,), ``x`` (K+1, 2), ``u`` (K, m), ``r`` (K,), as returned by
        :func:`lqrl.evaluation.scoring.rollout`.
    discrete : bool
        True when the policy takes discrete actions (colour bar ticks at them).
    actions : sequence of float, optional
        The discrete actions, for the colour bar ticks.
    input_index : int
        The input shown in the heat map and the input row (default 0).
    color : str, optional
        Line colour of the trajectory plots.
    """

    title: str
    x1: np.ndarray
    x2: np.ndarray
    u: np.ndarray
    trajectory: Mapping[str, np.ndarray]
    discrete: bool = False
    actions: Sequence[float] | None = None
    color: str | None = None
    input_index: int = 0


def policy_trajectories_figure(panels: Sequence[PolicyPanel], input_range: tuple[float, float],
                               state_labels: tuple[str, str] = ("angle x1 [rad]",
                                                                "velocity x2 [rad/s]"),
                               input_label: str = "voltage u [V]",
                               state_axes: tuple[int, int] = (0, 1)) -> Figure:
    """Policies as heat maps over the state space, and their controlled
    trajectories (angle, velocity, input, reward vs time), one column per panel.

    Parameters
    ----------
    panels : sequence of PolicyPanel
    input_range : (float, float)
        Colour range of the heat maps and vertical range of the input plots.
    state_labels : (str, str)
        Labels of the two state axes shown.
    input_label : str
    state_axes : (int, int)
        The state axes of the heat maps and of the trajectory rows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ncol = len(panels)
    fig = Figure(figsize=(5.2 * ncol, 11.0), layout="constrained")
    axes = fig.subplots(5, ncol, squeeze=False,
                        gridspec_kw={"height_ratios": [2.6, 1, 1, 1, 1]})
    letters = "abcdefghijklmnopqrstuvwxyz"
    lo, hi = input_range
    for c, panel in enumerate(panels):
        ax = axes[0, c]
        mesh = ax.pcolormesh(panel.x1, panel.x2, panel.u, shading="nearest", cmap="RdBu_r",
                             vmin=lo, vmax=hi, rasterized=True)
        bar = fig.colorbar(mesh, ax=ax, label=input_label)
        if panel.discrete and panel.actions is not None:
            bar.set_ticks(list(panel.actions))
        color = panel.color or "tab:blue"
        tr = panel.trajectory
        x = np.asarray(tr["x"])
        s1, s2 = state_axes
        ax.plot(x[:, s1], x[:, s2], color="black", linewidth=1.2)
        ax.plot(x[0, s1], x[0, s2], "o", color="black", markersize=4)
        ax.set_xlabel(state_labels[0])
        ax.set_ylabel(state_labels[1])
        ax.set_title(f"({letters[c]}) {panel.title}", fontsize="medium")
        t = np.asarray(tr["t"])
        u = np.reshape(np.asarray(tr["u"]), (len(t) - 1, -1))[:, panel.input_index]
        rows = [(t, x[:, s1], state_labels[0], "plot"), (t, x[:, s2], state_labels[1], "plot"),
                (t[:-1], u, input_label, "step"), (t[:-1], np.asarray(tr["r"]), "reward r [-]",
                                                   "plot")]
        for r, (tt, yy, label, kind) in enumerate(rows, start=1):
            a = axes[r, c]
            if kind == "step":
                a.step(tt, yy, where="post", color=color)
                a.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
            else:
                a.plot(tt, yy, color=color)
            a.set_ylabel(label)
            a.grid(True, alpha=0.3)
            a.set_xlim(t[0], t[-1])
            if r == 1:
                a.set_title(f"({letters[ncol + c]}) controlled trajectory, "
                            f"x0 = [{', '.join(f'{v:.3g}' for v in x[0])}]",
                            fontsize="medium")
            if r == len(rows):
                a.set_xlabel("time t [s]")
    return fig


def save_figure(fig: Figure, stem: str | os.PathLike, formats: Sequence[str] = ("png", "pdf"),
                dpi: int = 150) -> list[Path]:
    """Write ``fig`` as ``stem.<format>`` for each format; returns the paths.

    Files are written atomically (:func:`lqrl.io.atomic.atomic_write`) and
    without timestamps, so the same figure gives the same bytes.
    """
    stem = Path(stem)
    out = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        metadata = {"CreationDate": None} if fmt == "pdf" else None
        atomic_write(path, lambda tmp, fmt=fmt, metadata=metadata: fig.savefig(
            tmp, format=fmt, dpi=dpi, metadata=metadata))
        out.append(path)
    return out
