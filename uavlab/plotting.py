"""Small shared helpers for the thesis-style figures (matplotlib, Agg)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


DPI = 110  # the PNGs' resolution


def figure(rows: int = 1, cols: int = 1, *, size=(8.0, 4.5), **kwargs):
    """A new figure and its axes (`Figure.subplots` keywords: ``sharex``,
    ``gridspec_kw``, ...), drawn by Agg without pyplot (no figure
    manager, and pyplot's import is not paid)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI)
    return fig, fig.subplots(rows, cols, squeeze=False, **kwargs)


def save(fig, folder, name: str) -> Path:
    """Writes `fig` as ``folder/name.png`` and closes it (also a pyplot
    figure). Laid out once, at the resolution it is drawn at, and drawn
    once: the tight layout is applied and then removed, so that `savefig`
    does not draw a second time for a layout engine."""
    path = Path(folder) / f"{name}.png"
    fig.set_dpi(DPI)
    fig.tight_layout()
    fig.set_layout_engine(None)  # no placeholder engine: one draw pass
    fig.savefig(path, dpi=DPI)
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close(fig)
    return path


def interp_rows(t_from, values, t_to) -> np.ndarray:
    """`values` (N×k) sampled at `t_from`, linearly interpolated at `t_to`."""
    values = np.asarray(values, float)
    if values.ndim == 1:
        return np.interp(t_to, t_from, values)
    return np.column_stack([np.interp(t_to, t_from, values[:, i])
                            for i in range(values.shape[1])])


def time_axes(axes, t, series, labels, ylabel: str, styles=("-", "--", ":")):
    """Plots each of `series` (list of N×3) against `t` on 3 stacked axes."""
    for i, ax in enumerate(axes):
        for s, label, style in zip(series, labels, styles):
            ax.plot(t, np.asarray(s)[:, i], style, label=label, lw=1.2)
        ax.set_ylabel(f"{'xyz'[i]} {ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
