"""Builders for the face-follower experiment (ch. 5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class CameraRig:
    """A drone with the forward camera in front of the walker's room, its
    pose set by hand: for detection tests, benchmarks and Fig. 5-4 frames."""

    diagram: object
    context: object
    walker: object
    camera: object  # RgbdSensorDiscrete
    state_source: object  # ConstantVectorSource of the drone's state

    def render(self, drone_state, t: float = 0.0) -> np.ndarray:
        """RGB (h, w, 3) uint8 frame with the drone at ``drone_state`` (12)
        and the walker at time t."""
        self.context.SetTime(t)
        source_context = self.state_source.GetMyContextFromRoot(self.context)
        self.state_source.get_mutable_source_value(source_context) \
            .SetFromVector(np.asarray(drone_state, dtype=float))
        sensor = self.camera.sensor()
        image = sensor.color_image_output_port().Eval(
            sensor.GetMyContextFromRoot(self.context))
        return np.array(image.data[:, :, :3], copy=True)


def build_camera_rig(walker_params=None, *, lighting: float = 1.0,
                     camera=None) -> CameraRig:
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from systems.plants.drone_geometry import add_drone_geometry
    from systems.plants.walker import WalkerParams, add_room_renderer, \
        add_walker
    from systems.sensors.cameras import FORWARD_CAMERA, add_camera

    walker_params = walker_params or WalkerParams()
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=lighting)
    source = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    walker = add_walker(builder, scene_graph, walker_params)
    drone = add_drone_geometry(builder, scene_graph, source.get_output_port())
    cam = add_camera(builder, scene_graph, drone.frame_id,
                     camera or FORWARD_CAMERA)
    diagram = builder.Build()
    return CameraRig(diagram, diagram.CreateDefaultContext(), walker, cam,
                     source)


def drone_state_facing(face_xyz, distance: float, camera=None) -> np.ndarray:
    """Drone state (12) hovering level with its camera ``distance`` m in
    front of a face at ``face_xyz`` (the face looks along world -x)."""
    from systems.sensors.cameras import FORWARD_CAMERA

    camera = camera or FORWARD_CAMERA
    state = np.zeros(12)
    state[0] = face_xyz[0] - distance - camera.p_BC[0]
    state[1] = face_xyz[1] - camera.p_BC[1]
    state[2] = face_xyz[2] - camera.p_BC[2]
    return state
