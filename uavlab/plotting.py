"""Small shared helpers for the thesis-style figures (matplotlib, Agg)."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import numpy as np


DPI = 110  # the PNGs' resolution
_claiming = False  # inside `claiming()`


def load_matplotlib() -> None:
    """Imports what `figure` and `save` draw with (Agg, no pyplot), so
    that a process forked after this does not import it again."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.backends.backend_agg  # noqa: F401 - savefig's
    import matplotlib.figure  # noqa: F401


@contextlib.contextmanager
def claiming():
    """Inside, `save` draws a figure only when this process creates its
    file (an exclusive create): processes running the same plots (a
    scenario's `shared_plots`) draw each figure once between them; the
    others only close it."""
    global _claiming
    _claiming, before = True, _claiming
    try:
        yield
    finally:
        _claiming = before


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
    does not draw a second time for a layout engine. Inside `claiming`,
    only when no other process has created the file."""
    path = Path(folder) / f"{name}.png"
    try:
        with open(path, "xb" if _claiming else "wb") as file:
            fig.set_dpi(DPI)
            fig.tight_layout()
            fig.set_layout_engine(None)  # no placeholder engine: one draw
            fig.savefig(file, dpi=DPI, format="png")
    except FileExistsError:  # claimed: another process draws it
        pass
    finally:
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
