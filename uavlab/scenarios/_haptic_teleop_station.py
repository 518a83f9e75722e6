"""``haptic-teleop --live``: the Falcon's handle keys, gamepad and plots
(Figs. 4-9 to 4-11), `add_haptic_ground_station`."""

from __future__ import annotations

import math

from uavlab.live.view import VIEW_ASPECT_NO_MAP, frame_live_view


HAPTIC_DRONE_ARM = 0.18  # `LiveDrone`'s default arm, the AR.Drone's [m]

def add_haptic_ground_station(builder, meshcat, handles, live_handle, *,
                              config, title: str = "haptic-teleop"):
    """The page of ``haptic-teleop --live`` (4.5.2): the Falcon's handle
    keys (`uavlab.systems.operators.meshcat_handle.KEYS`) as buttons, and plots
    of the drone's position toward the wall (Fig. 4-9), the feedback
    force (Fig. 4-10), the wall distance and the commands (Fig. 4-11).
    `handles`: `uavlab.diagrams.haptic_teleop.HapticTeleopHandles`; `live_handle`
    the `LiveHandle` (its `handle` the person's MeshcatHandle)."""
    from pydrake.systems.primitives import Multiplexer

    from uavlab.systems.operators import meshcat_handle as mh
    from uavlab import ground_station as gs

    page = gs.open_station(meshcat, title, duration=config.duration,
                           thesis="ch. 4.4, 4.5.2: force feedback (4.27)")
    for name, key, axis, sign in mh.KEYS:
        page.add_control(gs.ControlSpec(
            name, "button", group="handle (Falcon) from the keyboard",
            keys=(key,), doc=f"moves the hand point "
            f"{1000 * live_handle.handle.params.step:g} mm"))
    page.add_control(gs.ControlSpec(
        mh.RELEASE[0], "button", group="handle (Falcon) from the keyboard",
        keys=(mh.RELEASE[1],), doc="hand point back to the centre"))
    page.add_note("Keys W/S A/D R/F move the hand point; the arm impedance "
                  "couples it to the handle, whose force feedback pushes "
                  "back near the wall.")
    reach = 100 * live_handle.handle.params.reach
    page.accept_gamepad(f"right stick: hand point forward/back (up: toward "
                        f"the wall) and left/right, left stick: up/down; a "
                        f"full stick is {reach:g} cm")
    gs.add_relay(builder, meshcat, page)
    mux = builder.AddSystem(Multiplexer([12, 10, 3, 4, 3]))
    mux.set_name("station_signals")
    for i, port in enumerate((
            handles.plant.GetOutputPort("state"),
            handles.haptic_signals.get_output_port(0),
            handles.obstacle_signals.get_output_port(0),
            handles.controller.GetOutputPort("command"),
            live_handle.handle.GetOutputPort("hand_point"))):
        builder.Connect(port, mux.get_input_port(i))
    S, H, O, C, P = 0, 12, 22, 25, 29
    Tr, Row, Plot = gs.Trace, gs.PlotRow, gs.PlotSpec
    deg = 180.0 / math.pi
    face = config.wall.face_x
    hull = config.contact.hull_radius
    f_max = config.device.max_force
    plots = [
        Plot("position", "Position toward the wall (Fig. 4-9)", [
            Row("x toward the wall [m]", [
                Tr("drone x", S + 0, color="#1f77b4"),
                Tr("wall face", (), offset=face, color="#1d232b"),
                Tr("hull touches the wall", (), offset=face - hull,
                   dash="dot", color="#d62728")], min_span=0.5),
            Row("y, z [m]", [Tr("y", S + 1, color="#ff7f0e"),
                             Tr("z", S + 2, color="#2ca02c")],
                min_span=0.5)]),
        Plot("force", f"Haptic feedback force (Fig. 4-10), limit "
             f"{f_max:g} N", [
                 Row("force [N]", [Tr("F_x (toward the wall)", H + 3),
                                   Tr("F_y", H + 4), Tr("F_z", H + 5),
                                   Tr("repulsive term", H + 6, scale=-1.0,
                                      dash="dash")], min_span=1.0)]),
        Plot("distance", "Wall distance d", [
            Row("d [m]", [Tr("true d", O + 0, color="#1d232b"),
                          Tr("d used", O + 1, dash="dash",
                             color="#1f77b4"),
                          Tr("safe distance d_s", (),
                             offset=config.haptic.safe_distance, dash="dot",
                             color="#2ca02c")], min_span=0.5)]),
        Plot("handle", "Handle and hand point", [
            Row("x [cm]", [Tr("handle x_h", H + 0, scale=100.0),
                           Tr("hand point", P + 0, scale=100.0,
                              dash="dash")], min_span=2.0)]),
        Plot("commands", "UAV control inputs (Fig. 4-11)", [
            Row("tilt [deg]", [Tr("θ_d (toward the wall)", C + 1, deg),
                               Tr("φ_d", C + 0, deg)], min_span=2.0),
            Row("ż_d [m/s]", [Tr("ż_d", C + 2, color="#2ca02c")],
                min_span=0.1)]),
    ]
    probes = [gs.add_plot(builder, page, mux.get_output_port(0), plot)
              for plot in plots]
    # The room, framed as a replay is (`frame_live_view`): along x from
    # the wall's back face to where the repulsive force holds a hands-off
    # drone (d = d_s) or the start, whichever is farther; the wall's width
    # and height; seen from behind the pilot's side, above, so that the
    # wall's face and the gap to it show.
    wall = config.wall
    back = min(config.start[0], face - config.haptic.safe_distance) - 0.3
    lower = [back, wall.center_y - 0.5 * wall.width, 0.0]
    upper = [face + wall.thickness, wall.center_y + 0.5 * wall.width,
             max(wall.height, config.start[2] + 0.5)]
    scale = frame_live_view(meshcat, lower, upper,
                            arm_length=HAPTIC_DRONE_ARM,
                            direction=(-1.0, -0.8, 0.7),
                            aspect=VIEW_ASPECT_NO_MAP)
    if scale > 1.0 and live_handle.drone is not None:
        live_handle.drone.set_scale(scale)
        page.add_note(f"3-D view: the drone is drawn x{scale:.2g} to be "
                      "seen.")
    return page, probes
