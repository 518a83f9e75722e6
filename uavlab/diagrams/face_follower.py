"""The face-follower diagram (ch. 5, Fig. 5-2), built from `blocks`.

``build_face_follower(...)`` wires, at their real rates::

    Walker (+ room) ─┐                         ┌─> true relative position
    ArDrone ─> drone camera block (SceneGraph, forward ColorCamera, 30 Hz)
      ^                                          │ color_image
      │        face-tracking block: Haar detection (Fig. 5-3), Kalman
      │        tracker (5.1)-(5.3), relative position (5.4)-(5.6)
      │              │ relative_position
      │  inertial block: IMU ─────────┤ yaw, yaw rate
      │                  optic flow ──┤ velocity_body
      │                  ultrasonic ─> altitude-rate block: Luenberger
      │                                (5.18)-(5.21), Chebyshev (5.16)-(5.17)
      └──── FaceFollowingController (5.13)-(5.15) <── altitude_rate (selected)

Of the camera's 30 Hz stream only the frames the detector reads are rendered
(every other one at its default 15 Hz: `uavlab.blocks.face.frames_read_every`).
The controller runs at 100 Hz on the latest estimate; the tracker's event
offsets are :mod:`uavlab.blocks.face`'s. Every noise source (optic flow, ultrasonic,
the detector's image noise) is seeded from ``seed`` by
:mod:`uavlab.blocks.seeding`. The builder takes typed parameters only (the
scenario ``uavlab/scenarios/face_follower.py`` derives them from its config).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder

from uavlab.blocks import Block
from uavlab.blocks.camera_rig import (
    add_drone_camera,
    connect_window,
    initial_drone_state,
)
from uavlab.blocks.face import (
    add_altitude_rate_estimators,
    add_face_tracking,
    add_true_relative_position,
    frames_read_every,
)
from uavlab.blocks.sensors import InertialSensorsConfig
from uavlab.blocks.vehicles import ArDroneConfig, add_ardrone
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.face_following import (
    FaceFollowingController,
    FaceFollowingParams,
)
from uavlab.systems.estimators.kalman import FaceTrackerParams
from uavlab.systems.estimators.lowpass import ChebyshevParams
from uavlab.systems.estimators.luenberger import LuenbergerParams
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.plants.walker import (
    WalkerParams,
    add_room_renderer,
    add_walker,
)
from uavlab.systems.sensors.cameras import CameraParams
from uavlab.systems.state import Z
from uavlab.systems.vision.face_detection import FaceDetectionParams


@dataclass
class FaceFollowerHandles:
    builder: DiagramBuilder
    scene_graph: SceneGraph
    plant: ArDrone
    walker: object  # uavlab.systems.plants.walker.Walker
    camera: Block  # geometry, camera; color_image
    face: Block  # detector, tracker, relative_position; see uavlab.blocks.face
    truth: Block  # relative_position_true
    sensors: Block  # optic_flow, altitude, altitude_valid
    altitude: Block  # luenberger, chebyshev; altitude_rate (selected)
    controller: FaceFollowingController


def build_face_follower(*, walker: WalkerParams, lighting: float,
                        camera: CameraParams, detection: FaceDetectionParams,
                        tracker: FaceTrackerParams, face_diameter: float,
                        vehicle: ArDroneConfig,
                        sensors: InertialSensorsConfig,
                        luenberger: LuenbergerParams,
                        chebyshev: ChebyshevParams,
                        control: FaceFollowingParams, altitude_rate: str,
                        seed: int, windowed_camera: bool = False
                        ) -> FaceFollowerHandles:
    """The closed loop of Fig. 5-2: the drone starts hovering with its
    camera ``control.distance`` in front of the walker's face; the
    controller reads the estimator named by ``altitude_rate``
    (``luenberger`` | ``chebyshev``). ``vehicle``, ``sensors``: the
    AR.Drone's and its inertial sensors' sections. ``windowed_camera``: the camera
    renders only the window the detector reads next (its ROI around the
    tracker's prediction; the full frame while no face is tracked:
    `WindowedColorCamera`), else the whole frame."""
    b = Builder()
    scene_graph = b.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=lighting)
    walker_sys = add_walker(b, scene_graph, walker)
    x0 = initial_drone_state(walker, control.distance, camera)
    drone = add_ardrone(b, vehicle, initial_state=x0, run_seed=seed,
                        sensors=sensors)
    plant, state = drone.system("plant"), drone["state"]

    # Only the frames the detector reads are rendered (every n-th).
    cam = add_drone_camera(b, scene_graph, state, camera=camera,
                           read_every=frames_read_every(camera, detection),
                           windowed=windowed_camera)
    face = add_face_tracking(b, cam["color_image"], camera=camera,
                             detection=detection, tracker=tracker,
                             face_diameter=face_diameter, run_seed=seed,
                             image_window_port=cam["image_window"]
                             if windowed_camera else None)
    if windowed_camera:
        connect_window(b, cam, face["render_window"])
    truth = add_true_relative_position(
        b, state, walker_sys.GetOutputPort("face_position"), camera=camera)
    sensors = drone
    altitude = add_altitude_rate_estimators(
        b, sensors["altitude"], luenberger=luenberger, chebyshev=chebyshev,
        initial_altitude=x0[Z], select=altitude_rate)

    controller = b.AddNamedSystem("controller",
                                  FaceFollowingController(control))
    for name, port in (("relative_position", face["relative_position"]),
                       ("velocity_body", sensors["optic_flow"]),
                       ("altitude_rate", altitude["altitude_rate"]),
                       ("imu_rpy", sensors["imu_rpy"]),
                       ("imu_euler_rates", sensors["imu_euler_rates"])):
        b.Connect(port, controller.GetInputPort(name))
    b.Connect(controller.GetOutputPort("command"),
              plant.GetInputPort("command"))
    return FaceFollowerHandles(
        builder=b, scene_graph=scene_graph, plant=plant, walker=walker_sys,
        camera=cam, face=face, truth=truth, sensors=sensors,
        altitude=altitude, controller=controller)
