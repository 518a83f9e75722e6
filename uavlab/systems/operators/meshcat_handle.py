"""Live haptic teleoperation from a browser: keys or a gamepad stand in
for the Falcon's handle, and the feedback force is drawn on the drone.

A browser cannot push back on a keyboard, so the person sets where the hand
*means* to be (the intended hand point of `uavlab.systems.operators.pilot`) and
the same arm impedance couples that point to the simulated handle: the
device's feedback force moves the handle, and so the drone's command,
against the person's input, as it would move a real hand.

- Keys (buttons with key codes, read from `inputs_of(meshcat)`, the
  Meshcat's `uavlab.systems.operators.control_panel`: in ``--live`` the ground
  station page's, never Meshcat's own): W/S forward/back, A/D left/right,
  R/F up/down, each press (or key repeat) moves the hand point by
  ``step``; Space lets go (hand point back to the centre).
- Gamepad (browser standard mapping, mode 2): right stick pitch/roll, left
  stick vertical; a full stick is ``reach``. Once a stick leaves its dead
  zone the gamepad takes over from the keys.
- `ForceDisplay`: an arrow from the drone along the feedback force (length
  ``metres_per_newton`` per N), a read-out slider with its magnitude and one
  with the wall distance, at 30 Hz.

Tests drive this without a browser through the panel's ``Click`` and
``SetGamepad`` (``inputs_of(meshcat)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.operators.control_panel import inputs_of
from uavlab.systems.operators.meshcat_drawing import LiveDrone
from uavlab.systems.operators.pilot import arm_force
from uavlab.systems.validation import (
    ConfigError,
    require_nonnegative,
    require_positive,
)

ARROW_RGBA = Rgba(0.9, 0.1, 0.1, 0.9)

# (button name, key code, axis, direction); the name says the key.
KEYS = (
    ("handle forward (W)", "KeyW", 0, 1.0),
    ("handle back (S)", "KeyS", 0, -1.0),
    ("handle left (A)", "KeyA", 1, 1.0),
    ("handle right (D)", "KeyD", 1, -1.0),
    ("handle up (R)", "KeyR", 2, 1.0),
    ("handle down (F)", "KeyF", 2, -1.0),
)
RELEASE = ("let go of the handle (Space)", "Space")
FORCE_READOUT = "feedback force |F| [N]"
DISTANCE_READOUT = "wall distance d [m]"


@dataclass(frozen=True)
class MeshcatHandleParams:
    """Browser input standing in for the handle."""

    step: float = 0.004  # hand point per key press [m]
    reach: float = 0.08  # full stick / farthest hand point [m]
    dead_zone: float = 0.1  # gamepad stick dead zone (of a full stick)
    poll_rate: float = 30.0  # reading Meshcat [Hz]
    arm_stiffness: float = 50.0  # as `PilotParams` [N/m]
    arm_damping: float = 3.0  # [N s/m]

    def __post_init__(self):
        require_positive(self, ("step", "reach", "poll_rate"), finite=True)
        if not 0 <= self.dead_zone < 1:
            raise ConfigError("dead_zone", "must be in [0, 1)")
        require_nonnegative(self, ("arm_stiffness", "arm_damping"),
                            finite=True)


def gamepad_hand_point(axes, params: MeshcatHandleParams):
    """Standard-mapping stick axes -> hand point [m], or None when every
    stick is inside the dead zone (or there are fewer than 4 axes)."""
    if len(axes) < 4:
        return None
    if max(abs(a) for a in axes[:4]) <= params.dead_zone:
        return None
    # Stick up and stick right are negative and positive in the browser.
    r = params.reach
    return [-axes[3] * r, -axes[2] * r, -axes[1] * r]


class MeshcatHandle(LeafSystem):
    """The person at the browser, holding the handle through the arm.

    .. pydrake_system::
        name: MeshcatHandle
        input_ports:
        - handle_state
        output_ports:
        - hand_force
        - hand_point

    ``handle_state`` (6): the device's handle position and velocity;
    ``hand_force`` (3, N): the arm impedance's force on it;
    ``hand_point`` (3, m): where the person means the hand to be.
    """

    def __init__(self, meshcat, params: MeshcatHandleParams =
                 MeshcatHandleParams()):
        super().__init__()
        self._inputs = inputs_of(meshcat)  # the page's panel in --live
        self._params = params
        self._handle = self.DeclareVectorInputPort("handle_state", 6)
        for name, key, _, _ in KEYS:
            self._inputs.AddButton(name, key)
        self._inputs.AddButton(*RELEASE)
        # [hand point (3), clicks seen per key (6), release clicks seen]
        self._state = self.DeclareDiscreteState(np.zeros(3 + len(KEYS) + 1))
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / params.poll_rate, 0.0, self._poll)
        self.DeclareVectorOutputPort(
            "hand_force", 3, self._calc_hand_force,
            prerequisites_of_calc={self.xd_ticket(), self._handle.ticket()})
        self.DeclareVectorOutputPort(
            "hand_point", 3, self._calc_hand_point,
            prerequisites_of_calc={self.xd_ticket()})

    @property
    def params(self) -> MeshcatHandleParams:
        return self._params

    def _poll(self, context, discrete_state):
        mc, params = self._inputs, self._params
        x = context.get_discrete_state(self._state).get_value().copy()
        point = list(x[0:3])
        for k, (name, _, axis, sign) in enumerate(KEYS):
            clicks = mc.GetButtonClicks(name)
            point[axis] += sign * params.step * (clicks - x[3 + k])
            x[3 + k] = clicks
        released = mc.GetButtonClicks(RELEASE[0])
        if released > x[-1]:
            point = [0.0, 0.0, 0.0]
        x[-1] = released
        pad = mc.GetGamepad()
        if pad.index is not None:
            from_pad = gamepad_hand_point(list(pad.axes), params)
            if from_pad is not None:
                point = from_pad
        r = params.reach
        x[0:3] = [min(r, max(-r, p)) for p in point]
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_hand_force(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        h = self._handle.Eval(context)
        output.SetFromVector(arm_force(x[0:3], h[0:3], h[3:6],
                                       self._params.arm_stiffness,
                                       self._params.arm_damping))

    def _calc_hand_point(self, context, output: BasicVector):
        output.SetFromVector(
            context.get_discrete_state(self._state).get_value()[0:3])


def force_arrow_pose(position, force, metres_per_newton: float):
    """Pose of an arrow's shaft (z along `force`, centred on its middle)
    starting at `position`, and its length [m]; None for a zero force."""
    f = np.asarray(force, float)
    norm = float(np.linalg.norm(f))
    if not (norm > 1e-6 and math.isfinite(norm)):
        return None, 0.0
    direction = f / norm
    length = norm * metres_per_newton
    R = RotationMatrix.MakeFromOneVector(direction, 2)
    centre = np.asarray(position, float) + 0.5 * length * direction
    return RigidTransform(R, centre), length


def _set_arrow_objects(meshcat, path: str, radius: float) -> None:
    meshcat.SetObject(f"{path}/shaft/geometry", Cylinder(radius, 1.0),
                      ARROW_RGBA)
    meshcat.SetObject(f"{path}/tip", Sphere(2.0 * radius), ARROW_RGBA)


def _arrow_at(meshcat, path, position, force, metres_per_newton,
              time=None) -> None:
    X, length = force_arrow_pose(position, force, metres_per_newton)
    kwargs = {} if time is None else {"time_in_recording": time}
    if X is None:  # a zero force: a vanishing arrow at the drone
        X, length = RigidTransform(np.asarray(position, float)), 1e-4
    meshcat.SetTransform(f"{path}/shaft", X, **kwargs)
    meshcat.SetProperty(f"{path}/shaft", "scale", [1.0, 1.0, length],
                        **kwargs)
    tip = X.translation() + 0.5 * length * X.rotation().col(2)
    meshcat.SetTransform(f"{path}/tip", RigidTransform(tip), **kwargs)


def record_force_arrow(replay, path: str, t_force, positions, forces, *,
                       t_positions=None, metres_per_newton: float = 0.08,
                       radius: float = 0.015) -> None:
    """Animates the feedback-force arrow in a `uavlab.replay.Replay`.

    `positions` (N x 3, the drone) are sampled at `t_positions` (default
    `t_force`) and interpolated to the force's times.
    """
    mc = replay.meshcat
    _set_arrow_objects(mc, path, radius)
    t_force = np.asarray(t_force, float)
    positions = np.asarray(positions, float)
    forces = np.asarray(forces, float)
    if t_positions is None:
        t_positions = t_force
    if t_force.size == 0:
        return
    frames = np.arange(t_force[0], t_force[-1] + 1e-9,
                       1.0 / replay.frames_per_second)
    idx = np.clip(np.searchsorted(t_force, frames), 0, t_force.size - 1)
    p = np.column_stack([np.interp(frames, t_positions, positions[:, i])
                         for i in range(3)])
    for k, time in enumerate(frames):
        _arrow_at(mc, path, p[k], forces[idx[k]], metres_per_newton,
                  float(time))


class ForceDisplay(LeafSystem):
    """The feedback force as an arrow on the drone and as read-out values.

    .. pydrake_system::
        name: ForceDisplay
        input_ports:
        - force
        - drone_state
        - distance
    """

    def __init__(self, meshcat, *, path: str = "/feedback_force",
                 metres_per_newton: float = 0.08, period: float = 1 / 30,
                 max_force: float = 8.9):
        super().__init__()
        self._meshcat = meshcat
        self.path = path
        self._scale = metres_per_newton
        self._force = self.DeclareVectorInputPort("force", 3)
        self._drone = self.DeclareVectorInputPort("drone_state", 12)
        self._distance = self.DeclareVectorInputPort("distance", 1)
        _set_arrow_objects(meshcat, path, 0.015)
        meshcat.AddSlider(FORCE_READOUT, 0.0, max_force, 0.01, 0.0)
        meshcat.AddSlider(DISTANCE_READOUT, -1.0, 20.0, 0.01, 0.0)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context):
        f = self._force.Eval(context)
        s = self._drone.Eval(context)
        mc = self._meshcat
        if np.all(np.isfinite(f)) and np.all(np.isfinite(s[0:3])):
            _arrow_at(mc, self.path, s[0:3], f, self._scale)
            mc.SetSliderValue(FORCE_READOUT, float(np.linalg.norm(f)))
        d = float(self._distance.Eval(context)[0])
        if math.isfinite(d):
            mc.SetSliderValue(DISTANCE_READOUT, min(20.0, max(-1.0, d)))


@dataclass
class LiveHandle:
    """What the scenario wires in live mode."""

    meshcat: object
    handle: MeshcatHandle
    display: ForceDisplay | None = None
    drone: LiveDrone | None = None  # drawn at the drone's state

    def connect(self, handles) -> None:
        """Adds the force display and the drone/wall to the live scene,
        wired to a `uavlab.diagrams.haptic_teleop.HapticTeleopHandles`."""
        builder = handles.builder
        mc = self.meshcat
        wall = handles.true_distance.wall
        mc.SetObject("/wall", Box(*wall.size), Rgba(0.75, 0.7, 0.65, 1.0))
        mc.SetTransform("/wall", RigidTransform(list(wall.center)))
        self.display = builder.AddNamedSystem(
            "force_display",
            ForceDisplay(mc, max_force=handles.device.params.max_force))
        state = handles.plant.GetOutputPort("state")
        builder.Connect(handles.device.GetOutputPort("force"),
                        self.display.GetInputPort("force"))
        builder.Connect(state, self.display.GetInputPort("drone_state"))
        builder.Connect(handles.obstacle.GetOutputPort("distance"),
                        self.display.GetInputPort("distance"))
        self.drone = builder.AddNamedSystem("live_drone", LiveDrone(mc))
        builder.Connect(state, self.drone.GetInputPort("state"))


def add_live_handle(config, meshcat) -> LiveHandle:
    """The browser operator for `uavlab.scenarios.haptic_teleop` (arm impedance
    from ``config.pilot``)."""
    params = MeshcatHandleParams(
        reach=config.pilot.reach, arm_stiffness=config.pilot.arm_stiffness,
        arm_damping=config.pilot.arm_damping)
    return LiveHandle(meshcat=meshcat, handle=MeshcatHandle(meshcat, params))
