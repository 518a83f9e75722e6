"""The page's standard live plots (`uavlab.ground_station.PlotSpec`):
position and reference, tracking error, attitude and its commands."""

from __future__ import annotations

import math


def position_plot(T: int, R: int, estimates=(), *,
                  title: str = "Position and reference (Figs. 4-5, 4-6)",
                  min_spans=(0.1, 0.1, 0.2), note: str = ""):
    """x, y, z rows: the truth at `T`, each ``(label, index)`` of
    `estimates` dotted, the reference at `R` dashed."""
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    rows = []
    for i, axis in enumerate("xyz"):
        traces = [Trace(f"{axis} true", T + i, color="#ff7f0e")]
        for k, (label, index) in enumerate(estimates):
            traces.append(Trace(f"{axis} {label}", index + i, dash="dot",
                                color=("#2ca02c", "#d62728", "#9467bd",
                                       "#8c564b")[k % 4]))
        traces.append(Trace(f"{axis} reference", R + i, dash="dash",
                            color="#1f77b4"))
        rows.append(PlotRow(f"{axis} [m]", traces, min_span=min_spans[i]))
    return PlotSpec("position", title, rows, note=note)


def tracking_error_plot(T: int, R: int, *, title: str, min_span=0.05):
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    return PlotSpec("tracking_error", title, [PlotRow("error [m]", [
        Trace(f"e_{a}", ((T + i, 1.0), (R + i, -1.0)))
        for i, a in enumerate("xyz")], min_span=min_span)])


def attitude_plot(T: int, phi_d: int, theta_d: int, psi_d=None, *,
                  title: str = "Attitude and its commands"):
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    deg = 180.0 / math.pi
    yaw = [Trace("ψ", T + 5, deg, color="#2ca02c")]
    if psi_d is not None:
        yaw.append(Trace("ψ_d", psi_d, deg, "dash", "#7f7f7f"))
    return PlotSpec("attitude", title, [
        PlotRow("roll φ [deg]", [Trace("φ", T + 3, deg, color="#d62728"),
                                 Trace("φ_d", phi_d, deg, "dash",
                                       "#7f7f7f")], min_span=2.0),
        PlotRow("pitch θ [deg]", [Trace("θ", T + 4, deg, color="#1f77b4"),
                                  Trace("θ_d", theta_d, deg, "dash",
                                        "#7f7f7f")], min_span=2.0),
        PlotRow("yaw ψ [deg]", yaw, min_span=2.0)])
