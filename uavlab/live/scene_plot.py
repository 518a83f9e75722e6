"""`LivePlot`: plots inside the 3-D scene, for a Meshcat without the page
(``add_tracking_ground_station(..., station=False)``); the page's Plotly
plots replace them in ``--live``. Meshcat has no plot widget, so a rolling
window of chosen signals is drawn as 3-D polylines on a vertical panel
beside the flight area (time along world x, value along world z,
auto-scaled; grey grid lines at the scale's nice ticks), redrawn at 10 Hz,
and each signal's current value is shown in a read-out slider in the
control panel (named "plot <title>: <signal>", with the signal's colour in
its name)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from uavlab.config import ConfigError


PLOT_COLORS = ((0.85, 0.15, 0.10), (0.10, 0.45, 0.85), (0.10, 0.65, 0.20),
               (0.95, 0.55, 0.10), (0.55, 0.25, 0.75), (0.10, 0.70, 0.75))
COLOR_NAMES = ("red", "blue", "green", "orange", "purple", "cyan")


def nice_ticks(lo: float, hi: float, count: int = 4) -> list[float]:
    """Round tick values (1, 2, 5 x 10^k apart) covering [lo, hi]."""
    span = hi - lo
    if not span > 0:
        return [lo]
    raw = span / count
    k = 10 ** math.floor(math.log10(raw))
    step = min((m * k for m in (1, 2, 5, 10) if m * k >= raw),
               default=10 * k)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step) + 1)]


def plot_polyline(times, values, t_now, *, window, lo, hi, width, height):
    """Panel coordinates (u along time, v along value) of one signal."""
    u = (np.asarray(times) - (t_now - window)) / window * width
    v = (np.asarray(values) - lo) / (hi - lo) * height
    return u, v


class LivePlot(LeafSystem):
    """A rolling plot of chosen entries of a vector signal, in the scene.

    Samples every `sample_period` into a window held in discrete state
    (times, then values row by row); redraws every `draw_period` in a
    publish event: one Meshcat polyline per signal on a panel whose
    lower-left corner is at `origin` (time along world x over `width`,
    value along world z over `height`, auto-scaled to the window's range),
    plus read-out sliders with the current values.

    .. pydrake_system::
        name: LivePlot
        input_ports:
        - signal
    """

    def __init__(self, meshcat, *, title: str, size: int,
                 signals: dict[str, int], window: float = 10.0,
                 sample_period: float = 0.05, draw_period: float = 0.1,
                 origin=(-2.0, 3.0, 0.5), width: float = 4.0,
                 height: float = 2.0, readouts: bool = True,
                 readout_range: float = 1e3):
        super().__init__()
        if not signals:
            raise ConfigError("live.plot.signals", "needs >= 1 signal")
        bad = [n for n, i in signals.items() if not 0 <= i < size]
        if bad:
            raise ConfigError(f"live.plot.{bad[0]}",
                              f"index outside the signal's {size} entries")
        self._meshcat = meshcat
        self.title = title
        self.labels = tuple(signals)
        self._columns = np.array(list(signals.values()), int)
        self.samples = int(round(window / sample_period)) + 1
        self.window = window
        self.width, self.height = float(width), float(height)
        self.path = f"/live_plots/{title}"
        self._origin = np.asarray(origin, float)
        self.readout_names = tuple(
            f"plot {title}: {label} ({COLOR_NAMES[i % len(COLOR_NAMES)]})"
            for i, label in enumerate(self.labels)) if readouts else ()
        self._readout_range = float(readout_range)
        self._signal = self.DeclareVectorInputPort("signal", size)
        n, k = self.samples, len(self.labels)
        initial = np.full(n + n * k, np.nan)
        self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0,
                                                self._sample)
        self.DeclarePeriodicPublishEvent(draw_period, 0.0, self._draw)
        self._draw_panel()

    def _draw_panel(self) -> None:
        mc = self._meshcat
        mc.Delete(self.path)
        mc.SetObject(f"{self.path}/panel",
                     Box(self.width, 0.01, self.height),
                     Rgba(1.0, 1.0, 1.0, 0.85))
        mc.SetTransform(f"{self.path}/panel", RigidTransform(
            self._origin + [self.width / 2, 0.02, self.height / 2]))
        corners = np.array([[0, 0], [self.width, 0],
                            [self.width, self.height], [0, self.height],
                            [0, 0]], float)
        mc.SetLine(f"{self.path}/frame", self._to_world(corners[:, 0],
                                                        corners[:, 1]),
                   2.0, Rgba(0.2, 0.2, 0.2, 1.0))
        for name in self.readout_names:
            mc.DeleteSlider(name, strict=False)
            mc.AddSlider(name, -self._readout_range, self._readout_range,
                         1e-3, 0.0)

    def _to_world(self, u, v) -> np.ndarray:
        """3 x N world points of panel coordinates, just in front of it."""
        u, v = np.asarray(u, float), np.asarray(v, float)
        return np.vstack([self._origin[0] + u,
                          np.full(u.shape, self._origin[1] - 0.01),
                          self._origin[2] + v])

    def _sample(self, context, discrete_state):
        n, k = self.samples, len(self.labels)
        x = context.get_discrete_state_vector().value()
        values = self._signal.Eval(context)[self._columns]
        new = np.empty_like(x)
        new[:n - 1] = x[1:n]
        new[n - 1] = context.get_time()
        rows = x[n:].reshape(n, k)
        new_rows = new[n:].reshape(n, k)
        new_rows[:n - 1] = rows[1:]
        new_rows[n - 1] = values
        discrete_state.set_value(new)

    def window_data(self, context):
        """(times (M,), values (M, k)) of the samples held so far."""
        n, k = self.samples, len(self.labels)
        x = context.get_discrete_state_vector().value()
        keep = np.isfinite(x[:n])
        return x[:n][keep], x[n:].reshape(n, k)[keep]

    def _draw(self, context):
        times, values = self.window_data(context)
        if times.size < 2:
            return
        mc = self._meshcat
        finite = values[np.isfinite(values)]
        lo, hi = ((float(finite.min()), float(finite.max()))
                  if finite.size else (-1.0, 1.0))
        if hi - lo < 1e-6:
            lo, hi = lo - 0.5, hi + 0.5
        pad = 0.08 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        t_now = float(times[-1])
        for i, label in enumerate(self.labels):
            u, v = plot_polyline(times, values[:, i], t_now,
                                 window=self.window, lo=lo, hi=hi,
                                 width=self.width, height=self.height)
            ok = np.isfinite(v)
            if ok.sum() >= 2:
                r, g, b = PLOT_COLORS[i % len(PLOT_COLORS)]
                mc.SetLine(f"{self.path}/signal{i}",
                           self._to_world(u[ok], v[ok]), 3.0,
                           Rgba(r, g, b, 1.0))
        ticks = nice_ticks(lo, hi)
        starts = self._to_world([0.0] * len(ticks),
                                [(y - lo) / (hi - lo) * self.height
                                 for y in ticks])
        ends = starts.copy()
        ends[0] += self.width
        mc.SetLineSegments(f"{self.path}/grid", starts, ends, 1.0,
                           Rgba(0.6, 0.6, 0.6, 1.0))
        for name, value in zip(self.readout_names, values[-1]):
            if math.isfinite(value):
                mc.SetSliderValue(name, float(value))
