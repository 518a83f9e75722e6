"""A drone's rendered camera in a SceneGraph, and a hand-posed camera rig.

`add_drone_camera` puts one drone's primitive visual and one colour camera
(`add_camera_on_frame`, the camera alone on a given SceneGraph frame) into
a scene: several drones share one SceneGraph (and its renderer), each
with its own ``prefix``, so their systems and SceneGraph sources never clash
(``<prefix>drone_geometry`` registering source ``<prefix>drone``, and
``<prefix><camera.name>_camera``). Its ``color_image`` feeds an image
consumer such as the face-tracking block (:mod:`uavlab.blocks.face`).

`build_camera_rig` makes the face-follower's scene (the room and the walker
of ``uavlab/systems/plants/walker.py``) with the drone placed by hand: for the
detection tests, ``bench/face.py`` and the annotated frames of Fig. 5-4.
`drone_state_facing` / `initial_drone_state` place a drone in front of a
face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavlab.blocks.block import Block
from uavlab.systems.plants.drone_geometry import (
    DroneGeometryParams,
    add_drone_geometry,
)
from uavlab.systems.sensors.cameras import (
    FORWARD_CAMERA,
    CameraParams,
    add_color_camera,
    add_windowed_color_camera,
)
from uavlab.systems.state import X, Y, Z


def add_drone_camera(builder, scene_graph, state_port, *,
                     camera: CameraParams = FORWARD_CAMERA,
                     geometry: DroneGeometryParams = DroneGeometryParams(),
                     prefix: str = "", on_demand: bool = False,
                     windowed: bool = False, read_every: int = 1) -> Block:
    """The drone's visual driven by ``state_port`` (12) and ``camera``
    mounted on it (a `ColorCamera`: colour only, held at ``camera.rate``).

    ``windowed``: a `WindowedColorCamera` instead, which renders at each
    tick only the window of the frame its ``window`` input asks for (the
    full frame while unconnected or not valid); connect its consumer's
    request with `connect_window` (the face detector's ``render_window``:
    it depends on the tracker's state only, so the loop camera -> detector
    -> camera is not algebraic). The block then also gives
    ``image_window`` (where ``color_image`` lies in the frame, for the
    detector's ``image_window``).

    ``read_every`` = n: the consumer reads every n-th frame of the
    ``camera.rate`` stream (a detector at ``camera.rate / n``), and only
    those are rendered (`uavlab.systems.sensors.cameras.read_period`).

    Systems: ``geometry`` (``<prefix>drone_geometry``), ``camera``
    (``<prefix><camera.name>_camera``). Signals: ``color_image``
    (ImageRgba8U), ``camera_pose`` (the camera's pose in the world) and,
    windowed, ``image_window``. ``params``: ``camera`` and ``frame_id``
    (the body's SceneGraph frame, for more sensors on the same drone).
    """
    drone = add_drone_geometry(builder, scene_graph, state_port,
                               name=f"{prefix}drone", params=geometry)
    block = add_camera_on_frame(builder, scene_graph, drone.frame_id,
                                camera, prefix=prefix, on_demand=on_demand,
                                windowed=windowed, read_every=read_every)
    block.systems["geometry"] = drone.system
    return block


def add_camera_on_frame(builder, scene_graph, frame_id, camera: CameraParams,
                        *, prefix: str = "", on_demand: bool = False,
                        windowed: bool = False, read_every: int = 1) -> Block:
    """``camera`` mounted on SceneGraph frame ``frame_id`` (a body some
    other system poses), with the VTK renderer if the scene has none: the
    camera half of `add_drone_camera` (``on_demand``, ``windowed``,
    ``read_every`` as there). System ``camera``
    (``<prefix><camera.name>_camera``); signals ``color_image``,
    ``camera_pose`` (and ``image_window`` windowed); ``params``:
    ``camera``, ``frame_id``."""
    name = f"{prefix}{camera.name}_camera"
    outputs = {}
    if windowed:
        cam = add_windowed_color_camera(builder, scene_graph, frame_id,
                                        camera, name=name,
                                        read_every=read_every)
        outputs["image_window"] = cam.GetOutputPort("image_window")
    else:
        cam = add_color_camera(builder, scene_graph, frame_id, camera,
                               name=name, on_demand=on_demand,
                               read_every=read_every)
    outputs.update(color_image=cam.GetOutputPort("color_image"),
                   camera_pose=cam.GetOutputPort("body_pose_in_world"))
    return Block(systems={"camera": cam}, outputs=outputs,
                 params={"camera": camera, "frame_id": frame_id})


def connect_window(builder, camera_block: Block, window_port) -> None:
    """Connects ``window_port`` (5: ``[x0, y0, x1, y1, valid]``) to a
    windowed camera block's ``window`` input."""
    builder.Connect(window_port,
                    camera_block.system("camera").GetInputPort("window"))


def drone_state_facing(face_xyz, distance: float,
                       camera: CameraParams | None = None) -> np.ndarray:
    """Drone state (12) hovering level with its camera ``distance`` m in
    front of a face at ``face_xyz`` (the face looks along world -x)."""
    camera = camera or FORWARD_CAMERA
    state = np.zeros(12)
    state[X] = face_xyz[0] - distance - camera.p_BC[0]
    state[Y] = face_xyz[1] - camera.p_BC[1]
    state[Z] = face_xyz[2] - camera.p_BC[2]
    return state


def initial_drone_state(walker_params, distance: float,
                        camera: CameraParams | None = None) -> np.ndarray:
    """Hovering, level, the camera ``distance`` m in front of the walker's
    face at t = 0."""
    from uavlab.systems.plants.walker import face_position

    return drone_state_facing(face_position(0.0, walker_params), distance,
                              camera)


@dataclass
class CameraRig:
    """A drone with a camera in the walker's room, its pose set by hand."""

    diagram: object
    context: object
    walker: object
    camera: object  # ColorCamera
    state_source: object  # ConstantVectorSource of the drone's state

    def render(self, drone_state, t: float = 0.0) -> np.ndarray:
        """RGB (h, w, 3) uint8 frame with the drone at ``drone_state`` (12)
        and the walker at time t."""
        self.context.SetTime(t)
        source_context = self.state_source.GetMyContextFromRoot(self.context)
        self.state_source.get_mutable_source_value(source_context) \
            .SetFromVector(np.asarray(drone_state, dtype=float))
        sensor = self.camera.GetSubsystemByName("sensor")
        image = sensor.color_image_output_port().Eval(
            sensor.GetMyContextFromRoot(self.context))
        return np.array(image.data[:, :, :3], copy=True)


def build_camera_rig(walker_params=None, *, lighting: float = 1.0,
                     camera: CameraParams | None = None) -> CameraRig:
    """The face-follower's room and walker (``walker_params``, default
    `WalkerParams`) under ``lighting``, seen by ``camera`` (default the
    forward camera) on a drone posed by `CameraRig.render`."""
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from uavlab.systems.plants.walker import (
        WalkerParams,
        add_room_renderer,
        add_walker,
    )

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=lighting)
    source = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    walker = add_walker(builder, scene_graph, walker_params or WalkerParams())
    rig = add_drone_camera(builder, scene_graph, source.get_output_port(),
                           camera=camera or FORWARD_CAMERA)
    diagram = builder.Build()
    return CameraRig(diagram, diagram.CreateDefaultContext(), walker,
                     rig.system("camera"), source)
