"""``gps-fusion --live``: the same flight controls as tracking's
(`uavlab.live.flight`) around gps-fusion's sliding-mode loop
(`TunableSlidingMode`: the twisting gains and the law live), every
estimator's error beside the GPS fix's, and the map (Fig. 2-5) of the
reference, true, GPS-measured and estimated tracks;
`add_gps_ground_station`."""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from pydrake.geometry import Rgba

from uavlab.live.controls import LiveSlider
from uavlab.live.flight import (
    GroundStation,
    add_flight_loop,
    flag,
    flight_controls,
    open_flight_page,
)
from uavlab.live.page_plots import (
    attitude_plot,
    position_plot,
    tracking_error_plot,
)
from uavlab.live.view import frame_live_view
from uavlab.systems.controllers.sliding_mode import SlidingModeController
from uavlab.systems.operators.meshcat_drawing import LiveDrone


# The twisting gains of (4.4)-(4.6), (4.28) on the page; k1 and k2 act on
# x and y (with the embedded altitude PD, ``vertical="external"``, the z
# channel is feed-forward only and its gains unused).
SLIDING_GAINS = ("k1 (x, y) [1/s]", "k2 (x, y) [1/s]", "r1 [m/s^2]",
                 "r2 [m/s^2]", "epsilon [m]")
SLIDING_GAIN_DOCS = {
    SLIDING_GAINS[0]: ("sigma = e + k1 int(e), (4.4) (Table 4.1)", "1/s"),
    SLIDING_GAINS[1]: ("damping of sigma_dot, (4.6)", "1/s"),
    SLIDING_GAINS[2]: ("gain of sat(sigma/epsilon), > r2 + a (4.17)",
                       "m/s^2"),
    SLIDING_GAINS[3]: ("gain of sat(sigma_dot/epsilon), > a (4.13)",
                       "m/s^2"),
    SLIDING_GAINS[4]: ("saturation width replacing sgn, (4.28)", "m"),
}
SLIDING_LAWS = ("twisting", "super_twisting")
ESTIMATOR_LABELS = {"ekf": "EKF", "pf": "PF", "bias_ekf": "bias EKF",
                    "pf_bias": "bias PF"}
# the gps-fusion figures' colours (tab: palette), on the page and the map
ESTIMATOR_COLORS = {"ekf": "#d62728", "pf": "#2ca02c",
                    "bias_ekf": "#9467bd", "pf_bias": "#8c564b"}


class TunableSlidingMode(SlidingModeController):
    """`SlidingModeController` (4.4)-(4.21) whose twisting gains and
    law come from input ports (the live sliders and selector).

    Every control period the configured `SlidingModeParams` are
    replaced by the inputs (``gains``: k1 and k2 of x and y, r1, r2,
    epsilon; ``law``: 0 twisting, 1 super-twisting, with its
    configured gains) and the law of the parent runs on them, so the
    command is a function of the inputs and the controller's own
    state only. Switching law keeps int(e); super-twisting's integral
    v starts where it was.

    .. pydrake_system::
        name: TunableSlidingMode
        input_ports:
        - estimated_state
        - reference
        - angle_offset (optional)
        - gains (5)
        - law (1)
        output_ports:
        - attitude_command
        - attitude_setpoint
        - ardrone_command
        - virtual_control
    """

    def __init__(self, params):
        super().__init__(params)
        self.configured = params
        self._gains_in = self.DeclareVectorInputPort(
            "gains", len(SLIDING_GAINS))
        self._law_in = self.DeclareVectorInputPort("law", 1)
        self._key = None

    def params_for(self, gains, law_index):
        """The `SlidingModeParams` of these input values."""
        base = self.configured
        k1, k2, r1, r2, eps = (float(g) for g in gains)
        tw = base.twisting
        law = SLIDING_LAWS[min(len(SLIDING_LAWS) - 1,
                               max(0, int(round(float(law_index)))))]
        return dataclasses.replace(
            base, law=law, twisting=dataclasses.replace(
                tw, k1=(k1, k1, tw.k1[2]), k2=(k2, k2, tw.k2[2]),
                r1=max(0.0, r1), r2=max(0.0, r2),
                epsilon=max(eps, 1e-3)))

    def _update(self, context, discrete_state):
        key = (tuple(self._gains_in.Eval(context)),
               float(self._law_in.Eval(context)[0]))
        if key != self._key:  # rebuilt (and validated) on a change only
            self._key, self.params = key, self.params_for(*key)
        super()._update(context, discrete_state)


def gps_plots(estimators: Sequence[str], feedback: str, *, hover: float):
    """The page's plots of the gps-fusion ground station, on the vector
    [truth (12), feedback (12), reference (9), set-point (5),
    thrust-torque (4), each estimator's state (12), GPS error (3), GPS
    valid (1)]."""
    from uavlab.ground_station import PlotRow, PlotSpec, Trace

    T, F, R, C, U, E = 0, 12, 24, 33, 38, 42
    G = E + 12 * len(estimators)
    V = G + 3
    deg = 180.0 / math.pi
    fb = ESTIMATOR_LABELS.get(feedback, feedback)
    position = position_plot(
        T, R, [] if feedback == "truth" else [(f"{fb} (feedback)", F)],
        title=f"Position, reference and the {fb} feedback "
              "(Figs. 3-6, 3-10)", min_spans=(0.5, 0.5, 0.5))
    rows = []
    for i, axis in enumerate("xyz"):
        traces = [Trace(f"{axis} {ESTIMATOR_LABELS.get(n, n)}",
                        ((E + 12 * k + i, 1.0), (T + i, -1.0)),
                        color=ESTIMATOR_COLORS.get(n, ""))
                  for k, n in enumerate(estimators)]
        traces.append(Trace(f"{axis} GPS fix", G + i, dash="dot",
                            color="#999999"))
        rows.append(PlotRow(f"{axis} error [m]", traces, min_span=0.5))
    rows.append(PlotRow("GPS fix (1 valid, 0 lost)",
                        [Trace("GPS valid", V, color="#1d232b")],
                        min_span=1.0))
    estimator_error = PlotSpec(
        "estimator_error", "Estimator position error, estimate - true "
        "(Figs. 3-4, 3-11), and the GPS fix's error", rows,
        note="All estimators run on the same measurements; the feedback "
             f"one ({fb}) closes the loop.")
    error = tracking_error_plot(
        T, R, title="Tracking error, true - reference (Fig. 3-7)",
        min_span=0.2)
    attitude = attitude_plot(T, C + 0, C + 1, C + 2,
                             title="Orientation and its set-point "
                                   "(Fig. 3-5)")
    commands = PlotSpec("commands", "Sliding-mode set-point (4.18)-(4.21) "
                        "and the embedded PD's thrust", [
                            PlotRow("tilt [deg]", [
                                Trace("φ_d roll", C + 0, deg),
                                Trace("θ_d pitch", C + 1, deg)],
                                min_span=2.0),
                            PlotRow("thrust T [N]", [
                                Trace("T", U + 0, color="#2ca02c"),
                                Trace("hover m g", (), offset=hover,
                                      dash="dot", color="#7f7f7f")],
                                min_span=1.0)])
    return [position, estimator_error, error, attitude, commands]


def add_gps_ground_station(builder, meshcat, handles, *, config,
                           station=True) -> GroundStation:
    """The live ground station of ``gps-fusion`` (ch. 3, 4.3.1).

    `handles`: `uavlab.diagrams.gps_fusion.GpsFusionHandles`; `config`: the
    scenario's `GpsFusionConfig` (``controller``, ``estimator``,
    ``reference``, ``quadrotor``, ``duration``, ``map_origin``).

    The scenario's sliding-mode controller is removed and a
    `TunableSlidingMode` on the same feedback takes its place (the
    handles' ``controller`` is stale afterwards: use the returned
    ``controller``), on a `LiveReference` that the shadow controller
    reads too. The page has the twisting gains, reference offsets (+-5 m),
    the law selector and switch, take-off and landing (a landed
    reference holds z = 0: the embedded altitude PD sets it down) —
    no manual piloting: the outdoor platform's set-point is an attitude
    and an altitude, not the AR.Drone's stick command; the plots of
    `gps_plots`; the map (Fig. 2-5) with the reference, true, GPS-measured
    and every estimator's track on geodetic axes around
    ``config.map_origin``; the status of the flight, the law and the GPS
    fix. The 3-D view shows the drone (enlarged to be seen) and the
    planned path, framed like a replay."""
    from pydrake.systems.primitives import Multiplexer

    from uavlab.systems.references import make_reference
    from uavlab import ground_station as gs

    c, h = config, handles
    smc = c.controller
    law = SLIDING_LAWS.index(smc.law) if smc.law in SLIDING_LAWS else 0
    gain_values = (smc.twisting.k1[0], smc.twisting.k2[0], smc.twisting.r1,
                   smc.twisting.r2, smc.twisting.epsilon)
    gain_sliders = []
    for name, v in zip(SLIDING_GAINS, gain_values):
        low = 0.05 if name.startswith("epsilon") else 0.0
        top = max(4.0 * float(v), 1.0)
        gain_sliders.append(LiveSlider(name, low, top, float(v),
                                       step=top / 400))
    sliders, selectors, buttons = flight_controls(
        gain_sliders, SLIDING_LAWS, law=law, offset_range=5.0,
        offset_step=0.1)
    source = h.reference.GetOutputPort("reference")
    loop = add_flight_loop(builder, meshcat, source, sliders=sliders,
                           selectors=selectors, buttons=buttons,
                           n_gains=len(SLIDING_GAINS), pilot=None,
                           period=smc.period)
    flown = loop.reference.GetOutputPort("reference")

    state = h.plant.GetOutputPort("state")
    feedback = (state if c.estimator == "truth"
                else h.estimators[c.estimator]["estimated_state"])
    builder.RemoveSystem(h.controller)
    controller = builder.AddSystem(TunableSlidingMode(smc))
    controller.set_name("live_sliding_mode")
    builder.Connect(feedback, controller.GetInputPort("estimated_state"))
    builder.Connect(flown, controller.GetInputPort("reference"))
    builder.Connect(loop.gains, controller.GetInputPort("gains"))
    builder.Connect(loop.law, controller.GetInputPort("law"))
    builder.Connect(controller.GetOutputPort("attitude_setpoint"),
                    h.attitude.GetInputPort("setpoint"))
    builder.Disconnect(source, h.shadow.GetInputPort("reference"))
    builder.Connect(flown, h.shadow.GetInputPort("reference"))

    result = GroundStation(loop.parameters, loop.reference, controller,
                           None, command_output="attitude_setpoint")
    if station is False:
        return result
    s = h.sensors
    fb = ESTIMATOR_LABELS.get(c.estimator, c.estimator)
    page = open_flight_page(
        builder, meshcat, loop, station,
        title=f"gps-fusion: {smc.law} on {fb} feedback",
        duration=c.duration,
        thesis="ch. 3, 4.3.1: EKF/PF on GPS, sliding mode (4.4)-(4.21)",
        law_names=SLIDING_LAWS,
        gain_group="twisting gains (4.4)-(4.6), (4.28)",
        docs=SLIDING_GAIN_DOCS,
        status={"GPS": (s["position_fix_valid"], flag(("lost", "fix")))})
    page.add_note("Super-twisting runs its configured gains; the sliders "
                  "tune the twisting law. Land sets the reference to the "
                  "ground; Take off climbs back to it.")
    names = tuple(h.estimators)
    sizes = [12, 12, 9, 5, 4] + [12] * len(names) + [3, 1]
    mux = builder.AddSystem(Multiplexer(sizes))
    mux.set_name("station_signals")
    ports = ([state, feedback, flown,
              controller.GetOutputPort("attitude_setpoint"),
              h.attitude.GetOutputPort("thrust_torque")]
             + [h.estimators[n]["estimated_state"] for n in names]
             + [s["gps_error"], s["position_fix_valid"]])
    for i, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(i))
    hover = c.quadrotor.mass * c.quadrotor.gravity
    result.plots = [gs.add_plot(builder, page, mux.get_output_port(0), plot)
                    for plot in gps_plots(names, c.estimator, hover=hover)]

    # The map (Fig. 2-5): the GPS fix with its valid flag (4 entries).
    tracks = [gs.MapTrack("reference", "reference", color="#1f77b4"),
              gs.MapTrack("true", "true", color="#ff7f0e"),
              gs.MapTrack("GPS fixes", "measured", color="#7f7f7f",
                          mode="markers")]
    tracks += [gs.MapTrack(ESTIMATOR_LABELS.get(n, n), "estimated",
                           color=ESTIMATOR_COLORS.get(n, ""))
               for n in names]
    page.add_map(c.map_origin, tracks)
    fix = builder.AddSystem(Multiplexer([3, 1]))
    fix.set_name("station_gps_fix")
    builder.Connect(s["position_fix"], fix.get_input_port(0))
    builder.Connect(s["position_fix_valid"], fix.get_input_port(1))
    track_ports = {"reference": flown, "true": state,
                   "GPS fixes": fix.get_output_port(0)}
    track_ports.update({ESTIMATOR_LABELS.get(n, n):
                        h.estimators[n]["estimated_state"] for n in names})
    probe = builder.AddSystem(gs.MapProbe(
        page, sizes={k: p.size() for k, p in track_ports.items()},
        period=0.2))
    probe.set_name("station_map")
    for name, port in track_ports.items():
        builder.Connect(port, gs.map_port(probe, name))
    result.plots.append(probe)
    result.station = page

    # The 3-D view: the planned path from the ground up, framed like a
    # replay, and the drone enlarged to be seen at that distance.
    ref = make_reference(c.reference)
    times = np.linspace(0.0, c.duration, 400)
    path = np.array([ref.evaluate(float(t))[0] for t in times], float)
    meshcat.SetLine("/reference", path.T, 2.0, Rgba(0.12, 0.47, 0.71, 1.0))
    lower, upper = path.min(axis=0), path.max(axis=0)
    lower[2] = max(0.0, lower[2] - 1.0)  # a little ground under the path
    arm = c.quadrotor.arm_length
    scale = frame_live_view(meshcat, lower, upper, arm_length=arm)
    result.drone = builder.AddSystem(LiveDrone(meshcat, arm_length=arm))
    result.drone.set_name("live_drone")
    builder.Connect(state, result.drone.GetInputPort("state"))
    if scale > 1.0:
        result.drone.set_scale(scale)
        page.add_note(f"3-D view: the drone is drawn x{scale:.2g} to be "
                      "seen.")
    return result
