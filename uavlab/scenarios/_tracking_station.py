"""``tracking --live``: the ground station around an AR.Drone
trajectory-tracking loop (PD (5.13)-(5.15)), `add_tracking_ground_station`:
every part of `uavlab.live` wired; the ``tracking`` scenario's live mode is
one call to it."""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from uavlab.live.adapters import CommandSwitch, ControlLaw, TunableLaw
from uavlab.live.controls import LiveSlider, PilotParams
from uavlab.live.flight import (
    GroundStation,
    add_flight_loop,
    flight_controls,
    open_flight_page,
)
from uavlab.live.page_plots import (
    attitude_plot,
    position_plot,
    tracking_error_plot,
)
from uavlab.live.scene_plot import LivePlot
from uavlab.systems.operators.meshcat_drawing import LiveDrone


TRACKING_GAINS = ("k_px", "k_dx", "k_py", "k_dy", "k_pz", "k_ppsi")


def regulation_only(law: Callable) -> Callable:
    """The law with the reference's velocity and acceleration zeroed: the
    thesis's set-point PD (5.13) instead of tracking with feed-forward."""
    def regulate(state, reference, gains):
        return law(state, list(reference[:3]) + [0.0] * 6, gains)
    return regulate



def _gain_docs(gains, tunable) -> dict:
    """``{gain: (doc, unit)}`` from the gains dataclass's docstring."""
    try:
        from uavlab.config_doc import fields

        found = {f.key: f for f in fields(type(gains))}
        return {name: (found[name].doc, found[name].unit)
                for name in tunable if name in found}
    except Exception:  # noqa: BLE001 - docs are a courtesy
        return {}


def _same_port(a, b) -> bool:
    return (a.get_system() is b.get_system()
            and int(a.get_index()) == int(b.get_index()))



def tracking_plots(estimated: bool):
    """The page's plots of a tracking ground station (on the 37-vector
    [truth (12), feedback (12), reference (9), command (4)])."""
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    T, F, R, C = 0, 12, 24, 33
    deg = 180.0 / math.pi
    position = position_plot(
        T, R, [("estimated", F)] if estimated else (),
        note="z axis spans >= 0.2 m: millimetre offsets are not magnified.")
    attitude = attitude_plot(T, C + 0, C + 1)
    commands = PlotSpec("commands", "Autopilot commands (Fig. 4-8)", [
        PlotRow("tilt [deg]", [Trace("φ_d roll", C + 0, deg),
                               Trace("θ_d pitch", C + 1, deg)],
                min_span=2.0),
        PlotRow("ż_d [m/s]", [Trace("ż_d climb rate", C + 2,
                                    color="#2ca02c")], min_span=0.1),
        PlotRow("ψ̇_d [deg/s]", [Trace("ψ̇_d yaw rate", C + 3, deg,
                                      color="#9467bd")], min_span=5.0)])
    error = tracking_error_plot(
        T, R, title="Tracking error, true - reference (Fig. 4-7)")
    plots = [position, error, attitude, commands]
    if estimated:
        plots.insert(2, PlotSpec(
            "estimator_error", "Estimator error, estimate - true", [
                PlotRow("error [m]", [
                    Trace(f"{a} error", ((F + i, 1.0), (T + i, -1.0)))
                    for i, a in enumerate("xyz")], min_span=0.02)]))
    return plots


def add_tracking_ground_station(builder, meshcat, *, state_port,
                                reference_port, command_port, gains,
                                tunable: Sequence[str] = TRACKING_GAINS,
                                pilot: PilotParams = PilotParams(),
                                replaces=None,
                                show_drone: bool = True,
                                truth_port=None, station=True,
                                title: str = "tracking",
                                duration: float | None = None,
                                thesis: str = "") -> GroundStation:
    """The live ground station around an AR.Drone tracking loop.

    Adds sliders for the PD gains (5.13)-(5.15) in `tunable` (each from 0
    to 4x its configured value) and x/y/z reference offsets (+-2 m), a
    control-law selector (0: PD with feed-forward, 1: set-point PD (5.13))
    and a Switch control law (C) button stepping it, a flight selector
    driven by Take off (T) / Land (L) buttons, the manual-piloting
    fallback, and the plots. Connects `state_port` (12, what the
    controller reads) and `reference_port` (9) to it and its command to
    `command_port` (the drone's 4-input); `replaces`, the output port of
    the scenario's own controller already connected to `command_port`, is
    disconnected from it first.

    `station`: True (default) puts every control and the plots (position
    and reference, tracking error, estimator error when `truth_port`, the
    true state, differs from `state_port`, attitude, commands) on the
    ground station page of `meshcat` (`uavlab.ground_station`); a
    `GroundStationServer` uses that one; False draws the two in-scene
    `LivePlot` panels of Meshcat instead (no page).
    """
    from pydrake.systems.primitives import Multiplexer

    from uavlab.systems.controllers.pd import pd_position_command

    if replaces is not None:
        builder.Disconnect(replaces, command_port)
    period = getattr(gains, "period", 0.01)
    gain_sliders = []
    for name in tunable:
        v = float(getattr(gains, name))
        top = max(4.0 * v, 1.0)
        gain_sliders.append(LiveSlider(name, 0.0, top, v, step=top / 400))
    law_names = ("PD + feed-forward", "set-point PD (5.13)")
    sliders, selectors, buttons = flight_controls(gain_sliders, law_names)
    loop = add_flight_loop(builder, meshcat, reference_port,
                           sliders=sliders, selectors=selectors,
                           buttons=buttons, n_gains=len(tunable),
                           pilot=pilot, period=period)
    parameters, reference = loop.parameters, loop.reference

    controller = builder.AddSystem(TunableLaw(
        [ControlLaw("PD + feed-forward", pd_position_command, gains),
         ControlLaw("set-point PD (5.13)",
                    regulation_only(pd_position_command), gains)],
        tunable, period=period))
    controller.set_name("live_controller")
    builder.Connect(state_port, controller.GetInputPort("state"))
    builder.Connect(reference.GetOutputPort("reference"),
                    controller.GetInputPort("reference"))
    builder.Connect(loop.gains, controller.GetInputPort("gains"))
    builder.Connect(loop.law, controller.GetInputPort("law"))

    switch = builder.AddSystem(CommandSwitch(4))
    switch.set_name("live_command_switch")
    builder.Connect(controller.GetOutputPort("command"),
                    switch.GetInputPort("auto_command"))
    builder.Connect(parameters.GetOutputPort("pilot_command"),
                    switch.GetInputPort("pilot_command"))
    builder.Connect(parameters.GetOutputPort("manual"),
                    switch.GetInputPort("manual"))
    builder.Connect(switch.GetOutputPort("command"), command_port)

    plots = []
    page = None
    if station is not False:
        from uavlab import ground_station as gs

        page = open_flight_page(
            builder, meshcat, loop, station, title=title, duration=duration,
            thesis=thesis, law_names=law_names,
            gain_group="gains (5.13)-(5.15)",
            docs=_gain_docs(gains, tunable))
        truth = truth_port if truth_port is not None else state_port
        estimated = not _same_port(truth, state_port)
        mux = builder.AddSystem(Multiplexer([12, 12, 9, 4]))
        mux.set_name("station_signals")
        for i, port in enumerate((truth, state_port,
                                  reference.GetOutputPort("reference"),
                                  switch.GetOutputPort("command"))):
            builder.Connect(port, mux.get_input_port(i))
        for plot in tracking_plots(estimated):
            plots.append(gs.add_plot(builder, page, mux.get_output_port(0),
                                     plot))
        meshcat.SetCameraPose(np.array([-2.2, -3.2, 2.4]),
                              np.array([0.0, 0.0, 1.0]))
    else:
        mux = builder.AddSystem(Multiplexer([12, 9]))
        builder.Connect(state_port, mux.get_input_port(0))
        builder.Connect(reference.GetOutputPort("reference"),
                        mux.get_input_port(1))
        position_plot_ = builder.AddSystem(LivePlot(
            meshcat, title="position", size=21,
            signals={"x": 0, "x_ref": 12, "z": 2, "z_ref": 14, "y": 1,
                     "y_ref": 13},
            origin=(-2.0, 3.0, 0.3)))
        builder.Connect(mux.get_output_port(0),
                        position_plot_.GetInputPort("signal"))
        command_plot = builder.AddSystem(LivePlot(
            meshcat, title="command", size=4,
            signals={"phi_d": 0, "theta_d": 1, "zdot_d": 2, "psidot_d": 3},
            origin=(-2.0, 3.0, 2.6)))
        builder.Connect(switch.GetOutputPort("command"),
                        command_plot.GetInputPort("signal"))
        plots = [position_plot_, command_plot]
        # Look at the flight area and, behind it, the two plot panels.
        meshcat.SetCameraPose(np.array([0.0, -6.0, 3.0]),
                              np.array([0.0, 1.5, 1.4]))
    drone = None
    if show_drone:
        drone = builder.AddSystem(LiveDrone(meshcat))
        builder.Connect(truth_port if truth_port is not None
                        else state_port, drone.GetInputPort("state"))
    return GroundStation(parameters, reference, controller, switch,
                         plots, drone, page)
