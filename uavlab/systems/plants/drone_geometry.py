"""The AR.Drone's body frame and primitive visuals, shown to a SceneGraph.

A plant written as a plain ``LeafSystem`` (``uavlab/systems/plants/ardrone.py``,
``uavlab/systems/plants/quadrotor.py``) outputs only its 12-vector ``"state"``
``[x y z phi theta psi xd yd zd phid thetad psid]``. ``DroneGeometry`` turns
that state into the pose of a SceneGraph frame, so that cameras
(``uavlab/systems/sensors/cameras.py``) can ride on the drone and a
``MeshcatVisualizer`` can draw it. The visual is built from primitives (no
mesh files, no ``PackageMap`` downloads): a central hull box, two crossed arm
boxes, four rotor discs and a small red nose marking body +x.

Typical use::

    drone = add_drone_geometry(builder, scene_graph,
                               plant.GetOutputPort("state"))
    camera = add_camera(builder, scene_graph, drone.frame_id, FORWARD_CAMERA)

The body frame B follows the project's convention: x forward, y left, z up;
the world pose is ``X_WB = [Rz(psi) Ry(theta) Rx(phi), p_WB]`` (1.5), which is
exactly Drake's ``RollPitchYaw(phi, theta, psi)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from uavlab.systems.plants.visuals import visual_instance
from uavlab.systems.state import PITCH, ROLL, X, Y, YAW, Z

STATE_SIZE = 12


@dataclass(frozen=True)
class DroneGeometryParams:
    """Sizes of the primitive AR.Drone visual [m] and its colours (RGBA).

    The AR.Drone 2.0 measures about 0.52 m x 0.45 m with the indoor hull;
    rotors sit at the ends of a cross of ~0.18 m half-length.
    """

    arm_length: float = 0.18  # hub to rotor axis [m]
    arm_width: float = 0.02
    hull_size: tuple[float, float, float] = (0.17, 0.09, 0.05)
    rotor_radius: float = 0.10
    rotor_thickness: float = 0.01
    hull_rgba: tuple[float, float, float, float] = (0.95, 0.95, 0.95, 1.0)
    arm_rgba: tuple[float, float, float, float] = (0.15, 0.15, 0.15, 1.0)
    rotor_rgba: tuple[float, float, float, float] = (0.2, 0.2, 0.25, 0.8)
    nose_rgba: tuple[float, float, float, float] = (0.85, 0.1, 0.1, 1.0)
    perception: bool = True  # visible to RgbdSensors (e.g. another drone's)

    def __post_init__(self):
        for name in ("arm_length", "arm_width", "rotor_radius",
                     "rotor_thickness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DroneGeometryParams.{name} must be > 0")


@dataclass(frozen=True)
class DroneGeometry:
    """Handles returned by :func:`add_drone_geometry`."""

    system: "DroneGeometrySystem"
    source_id: object  # pydrake.geometry.SourceId
    frame_id: object  # pydrake.geometry.FrameId of the body frame B


def pose_from_state(state) -> RigidTransform:
    """X_WB from a 12-vector quadrotor state (position, then roll-pitch-yaw)."""
    return RigidTransform(
        RollPitchYaw(float(state[ROLL]), float(state[PITCH]),
                     float(state[YAW])),
        [float(state[X]), float(state[Y]), float(state[Z])],
    )


def _instances(params: DroneGeometryParams):
    """(name, shape, X_BG, rgba) of every primitive of the visual."""
    a = params.arm_length
    w = params.arm_width
    arm_span = 2.0 * a
    yield ("hull", Box(*params.hull_size), RigidTransform(), params.hull_rgba)
    for k, yaw in enumerate((math.pi / 4, -math.pi / 4)):
        yield (f"arm{k}", Box(arm_span, w, w),
               RigidTransform(RotationMatrix.MakeZRotation(yaw), [0, 0, 0]),
               params.arm_rgba)
    for k in range(4):
        yaw = math.pi / 4 + k * math.pi / 2
        p = [a * math.cos(yaw), a * math.sin(yaw), 0.5 * w + 0.005]
        yield (f"rotor{k}",
               Cylinder(params.rotor_radius, params.rotor_thickness),
               RigidTransform(p), params.rotor_rgba)
    hx = params.hull_size[0]
    yield ("nose", Box(0.03, 0.04, 0.03),
           RigidTransform([0.5 * hx + 0.015, 0.0, 0.0]), params.nose_rgba)


class DroneGeometrySystem(LeafSystem):
    """Outputs the SceneGraph pose of the drone body frame from its state.

    .. pydrake_system::
        name: DroneGeometrySystem
        input_ports:
        - state
        output_ports:
        - geometry_pose

    ``state`` (12): ``[x y z phi theta psi ...]``; ``geometry_pose``: a
    ``FramePoseVector`` for ``scene_graph.get_source_pose_port(source_id)``.
    """

    def __init__(self, scene_graph: SceneGraph, *, name: str = "drone",
                 params: DroneGeometryParams = DroneGeometryParams()):
        super().__init__()
        self._source_id = scene_graph.RegisterSource(name)
        self._frame_id = scene_graph.RegisterFrame(
            self._source_id, GeometryFrame(f"{name}_body"))
        for part, shape, X_BG, rgba in _instances(params):
            instance = visual_instance(
                X_BG, shape, f"{name}_{part}", rgba=rgba,
                label=_render_label(self._frame_id),
                perception=params.perception)
            scene_graph.RegisterGeometry(self._source_id, self._frame_id,
                                         instance)
        self._state_port = self.DeclareVectorInputPort("state", STATE_SIZE)
        self.DeclareAbstractOutputPort(
            "geometry_pose",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc_pose,
        )

    @property
    def source_id(self):
        return self._source_id

    @property
    def frame_id(self):
        return self._frame_id

    def _calc_pose(self, context, output):
        state = self._state_port.Eval(context)
        poses = output.get_mutable_value()
        poses.set_value(self._frame_id, pose_from_state(state))


def _render_label(frame_id):
    from pydrake.geometry import RenderLabel

    # Labels must be < RenderLabel.kMaxUnreserved; keep one per drone.
    return RenderLabel(1000 + (frame_id.get_value() % 1000))


def add_drone_geometry(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    state_port: OutputPort,
    *,
    name: str = "drone",
    params: DroneGeometryParams = DroneGeometryParams(),
) -> DroneGeometry:
    """Adds a DroneGeometrySystem fed by ``state_port`` (12) and wires its
    poses into ``scene_graph``. Returns the source and body-frame ids."""
    system = builder.AddNamedSystem(
        f"{name}_geometry",
        DroneGeometrySystem(scene_graph, name=name, params=params))
    builder.Connect(state_port, system.get_input_port())
    builder.Connect(system.get_output_port(),
                    scene_graph.get_source_pose_port(system.source_id))
    return DroneGeometry(system=system, source_id=system.source_id,
                         frame_id=system.frame_id)
