"""Builders for the face-follower experiment (ch. 5, Fig. 5-2).

``build_face_follower(config)`` wires, at their real rates::

    Walker (+ room) ─┐                          ┌─> TrueRelativePosition
    ArDrone ─> DroneGeometry ─> SceneGraph ─> forward ColorCamera (30 Hz)
      ^                                           │
      │        FaceDetection (Fig. 5-3) <─────────┘  <── predicted_circle
      │              │ detections                             │
      │        FaceTracker (5.1)-(5.3) ───────────────────────┘
      │              │ face_circle
      │        RelativePositionEstimator (5.5)-(5.6)
      │              │ relative_position
      │  OpticFlow ──┤ velocity_body   UltrasonicAltimeter ─> AltitudeObserver
      │              │                                  └─> ChebyshevAltitudeRate
      └──── FaceFollowingController (5.13)-(5.15) <── altitude_rate (selected)

Event order within a camera frame: the camera's hold samples the render at
t_k, the detector reads it 1 ms later, the tracker 2 ms later; the controller
runs at 100 Hz on the latest estimate (so the loop sees the ~35 ms of a
real ground station's processing plus up to one control period).

``build_camera_rig`` makes the same scene with the drone placed by hand: for
detection tests, benchmarks and the annotated frames of Fig. 5-4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DETECTION_OFFSET = 0.001  # after the camera hold's sample [s]
TRACKER_OFFSET = 0.002  # after the detector [s]


@dataclass
class FaceFollowerHandles:
    builder: object
    scene_graph: object
    plant: object  # ArDrone
    walker: object
    camera: object  # ColorCamera
    detector: object  # FaceDetection
    tracker: object  # FaceTracker
    relative_position: object  # RelativePositionEstimator
    truth_relative: object  # TrueRelativePosition
    optic_flow: object
    altimeter: object
    observer: object  # Luenberger
    chebyshev: object
    controller: object


def initial_drone_state(walker_params, distance: float, camera) -> np.ndarray:
    """Hovering, level, the camera ``distance`` m in front of the face."""
    from systems.plants.walker import face_position

    return drone_state_facing(face_position(0.0, walker_params), distance,
                              camera)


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


def build_face_follower(config) -> FaceFollowerHandles:
    """The closed loop of Fig. 5-2; ``config`` is a
    ``scenarios.face_follower.FaceFollowerConfig``."""
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from systems.controllers.face_following import FaceFollowingController
    from systems.estimators.kalman import FaceTracker
    from systems.estimators.lowpass import ChebyshevAltitudeRate
    from systems.estimators.luenberger import AltitudeObserver
    from systems.plants.ardrone import ArDrone
    from systems.plants.drone_geometry import add_drone_geometry
    from systems.plants.walker import add_room_renderer, add_walker
    from systems.sensors.altimeter import UltrasonicAltimeter
    from systems.sensors.cameras import add_color_camera
    from systems.sensors.optic_flow import OpticFlow
    from systems.vision.face_detection import FaceDetection
    from systems.vision.relative_position import (
        RelativePositionEstimator,
        TrueRelativePosition,
    )

    camera_params = config.camera_params()
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=config.lighting)
    walker = add_walker(builder, scene_graph, config.walker)
    x0 = initial_drone_state(config.walker, config.control.distance,
                             camera_params)
    plant = builder.AddNamedSystem("ardrone", ArDrone(config.ardrone, x0))
    drone = add_drone_geometry(builder, scene_graph,
                               plant.GetOutputPort("state"))
    camera = add_color_camera(builder, scene_graph, drone.frame_id,
                              camera_params)

    detector = builder.AddNamedSystem("face_detection", FaceDetection(
        config.detection_params(), offset=DETECTION_OFFSET))
    tracker = builder.AddNamedSystem("face_tracker", FaceTracker(
        config.tracker_params(camera_params), offset=TRACKER_OFFSET))
    relative = builder.AddNamedSystem("relative_position",
                                      RelativePositionEstimator(
                                          config.relative_position_params(
                                              camera_params)))
    truth = builder.AddNamedSystem("relative_position_true",
                                   TrueRelativePosition(camera_params))
    builder.Connect(camera.GetOutputPort("color_image"),
                    detector.GetInputPort("color_image"))
    builder.Connect(tracker.GetOutputPort("predicted_circle"),
                    detector.GetInputPort("predicted_circle"))
    builder.Connect(detector.GetOutputPort("detections"),
                    tracker.GetInputPort("detections"))
    builder.Connect(tracker.GetOutputPort("face_circle"),
                    relative.GetInputPort("face_circle"))
    builder.Connect(plant.GetOutputPort("state"), truth.GetInputPort("state"))
    builder.Connect(walker.GetOutputPort("face_position"),
                    truth.GetInputPort("face_position"))

    optic_flow = builder.AddNamedSystem("optic_flow",
                                        OpticFlow(config.optic_flow))
    altimeter = builder.AddNamedSystem("altimeter",
                                       UltrasonicAltimeter(config.altimeter))
    builder.Connect(plant.GetOutputPort("state"),
                    optic_flow.GetInputPort("state"))
    builder.Connect(plant.GetOutputPort("state"),
                    altimeter.GetInputPort("state"))
    observer = builder.AddNamedSystem("luenberger", AltitudeObserver(
        config.luenberger_params(), initial_altitude=float(x0[2])))
    chebyshev = builder.AddNamedSystem("chebyshev", ChebyshevAltitudeRate(
        config.chebyshev_params()))
    for estimator in (observer, chebyshev):
        builder.Connect(altimeter.GetOutputPort("altitude"),
                        estimator.GetInputPort("altitude"))

    controller = builder.AddNamedSystem("controller",
                                        FaceFollowingController(
                                            config.control))
    builder.Connect(relative.GetOutputPort("relative_position"),
                    controller.GetInputPort("relative_position"))
    builder.Connect(optic_flow.GetOutputPort("velocity_body"),
                    controller.GetInputPort("velocity_body"))
    selected = observer if config.altitude_rate == "luenberger" else chebyshev
    builder.Connect(selected.GetOutputPort("altitude_rate"),
                    controller.GetInputPort("altitude_rate"))
    builder.Connect(plant.GetOutputPort("state"),
                    controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("command"),
                    plant.GetInputPort("command"))
    return FaceFollowerHandles(
        builder=builder, scene_graph=scene_graph, plant=plant, walker=walker,
        camera=camera, detector=detector, tracker=tracker,
        relative_position=relative, truth_relative=truth,
        optic_flow=optic_flow, altimeter=altimeter, observer=observer,
        chebyshev=chebyshev, controller=controller)


@dataclass
class CameraRig:
    """A drone with the forward camera in the walker's room, its pose set
    by hand: for detection tests, benchmarks and Fig. 5-4 frames."""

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
                     camera=None) -> CameraRig:
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from systems.plants.drone_geometry import add_drone_geometry
    from systems.plants.walker import (
        WalkerParams,
        add_room_renderer,
        add_walker,
    )
    from systems.sensors.cameras import FORWARD_CAMERA, add_color_camera

    walker_params = walker_params or WalkerParams()
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=lighting)
    source = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    walker = add_walker(builder, scene_graph, walker_params)
    drone = add_drone_geometry(builder, scene_graph, source.get_output_port())
    cam = add_color_camera(builder, scene_graph, drone.frame_id,
                           camera or FORWARD_CAMERA)
    diagram = builder.Build()
    return CameraRig(diagram, diagram.CreateDefaultContext(), walker, cam,
                     source)
