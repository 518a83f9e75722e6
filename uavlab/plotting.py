"""Small shared helpers for the thesis-style figures (matplotlib, Agg)."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np


DPI = 110  # the PNGs' resolution
_claims = None  # inside `claiming`: where this process claims figures


def load_matplotlib() -> None:
    """Imports what `figure` and `save` draw with (Agg, no pyplot), so
    that a process forked after this does not import it again."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.backends.backend_agg  # noqa: F401 - savefig's
    import matplotlib.figure  # noqa: F401


class _Claims:
    """The claims of one process: the n-th `figure` is its own when it
    creates ``folder/n`` first."""

    def __init__(self, folder):
        self.folder, self.count = Path(folder), 0

    def next(self) -> bool:
        self.count += 1
        try:
            os.close(os.open(self.folder / str(self.count),
                             os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return True
        except FileExistsError:
            return False


class _Elsewhere:
    """A figure (and its axes) that another process draws: takes any
    attribute, call and index and does nothing; loops over it are empty;
    `save` skips it."""

    def __getattr__(self, name):
        return self

    def __call__(self, *args, **kwargs):
        return self

    def __getitem__(self, key):
        return self

    def __iter__(self):
        return iter(())

    def __len__(self):
        return 0


ELSEWHERE = _Elsewhere()


@contextlib.contextmanager
def claiming(folder):
    """Processes running the same plots (a scenario's `shared_plots`),
    each inside ``claiming(folder)`` with the same empty `folder`, draw
    each figure once between them: the n-th `figure` call is made by the
    process that claims it first, the others get `ELSEWHERE` (so a
    shared plots function may only draw on its figures, never read
    from them); and `save` writes a file only if no other process has
    created it (for a figure made otherwise)."""
    global _claims
    _claims, before = _Claims(folder), _claims
    try:
        yield
    finally:
        _claims = before


def figure(rows: int = 1, cols: int = 1, *, size=(8.0, 4.5), **kwargs):
    """A new figure and its axes (`Figure.subplots` keywords: ``sharex``,
    ``gridspec_kw``, ...), drawn by Agg without pyplot (no figure
    manager, and pyplot's import is not paid); inside `claiming`,
    ``(ELSEWHERE, ELSEWHERE)`` when another process makes it."""
    if _claims is not None and not _claims.next():
        return ELSEWHERE, ELSEWHERE
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI)
    return fig, fig.subplots(rows, cols, squeeze=False, **kwargs)


def save(fig, folder, name: str) -> Path:
    """Writes `fig` as ``folder/name.png`` and closes it (also a pyplot
    figure). Laid out at the resolution it is drawn at, and drawn once:
    the tight layout is applied (two passes, so that every label is
    inside the figure) and then removed, so that `savefig` does not draw
    a second time for a layout engine. Inside `claiming`,
    only when no other process has created the file."""
    path = Path(folder) / f"{name}.png"
    if fig is ELSEWHERE:
        return path
    try:
        with open(path, "xb" if _claims is not None else "wb") as file:
            fig.set_dpi(DPI)
            # twice: the first pass resizes the axes, which can change
            # their ticks (more fit) and so the width of their labels; the
            # second lays those out (Fig. 4-8's z-rate label was cut)
            fig.tight_layout()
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
