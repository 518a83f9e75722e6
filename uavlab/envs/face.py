"""``uavlab/FaceFollowing-v0``: keep the AR.Drone 2 m in front of the face.

The closed loop of ``uavlab/diagrams/face_follower.py`` (ch. 5, Fig. 5-2),
composed here from the same blocks, the policy in the face-following
controller's place::

    Walker + room -> drone camera (30 Hz) -> face tracking block (Haar,
    Kalman (5.1)-(5.3), relative position (5.5)-(5.6))
    action (4, [-1, 1]) -> Gain (firmware limits) -> ArDrone -> inertial
    block (IMU, optic flow, ultrasonic) -> Luenberger altitude rate

Observation (8): the face chain's ``relative_position`` (x_w lateral, y_w
depth, z_w vertical [m], the thesis's axes), the optic flow's
``velocity_body`` (2) [m/s], the Luenberger altitude rate [m/s], and the
IMU's yaw [rad] and yaw rate [rad/s] (what the thesis's controller
reads). Never the truth. Reward (`uavlab.envs.base`): the error is the true
relative position minus the set-point ``(0, distance, 0)``. The episode
ends when it exceeds ``max_error`` (the face is lost for good). Renders
the forward camera's frame (``render_mode="rgb_array"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Gain, Multiplexer

from uavlab.blocks.camera_rig import add_drone_camera, initial_drone_state
from uavlab.blocks.face import (
    add_altitude_rate_estimators,
    add_face_tracking,
    add_true_relative_position,
    face_tracker_params,
)
from uavlab.blocks.sensors import add_inertial_sensors
from uavlab.envs.base import DroneGymEnv, command_limits
from uavlab.systems.estimators.lowpass import ChebyshevParams
from uavlab.systems.estimators.luenberger import LuenbergerParams
from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams
from uavlab.systems.plants.walker import (
    WalkerParams,
    add_room_renderer,
    add_walker,
)
from uavlab.systems.sensors.altimeter import UltrasonicParams
from uavlab.systems.sensors.cameras import FORWARD_CAMERA
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams
from uavlab.systems.state import Z
from uavlab.systems.vision.face_detection import FaceDetectionParams


def _altimeter() -> UltrasonicParams:
    """The face-follower scenario's altimeter: the AR.Drone's own
    ultrasound through the navdata (75 Hz, 3 mm noise, 1 mm)."""
    return UltrasonicParams(rate_hz=75.0, noise_std=0.003, resolution=0.001)


@dataclass(frozen=True)
class FaceEnvParams:
    """The face-following task (the ``face-follower`` scenario's defaults).

    duration: episode length [s] (the walker's programme is 49 s).
    time_step: simulated seconds per ``step`` [s].
    distance: set-point depth in front of the face [m] (ch. 5.5: 2 m).
    max_error: true relative-position error that ends the episode [m].
    rate_penalty: weight of the squared action change in the reward.
    camera_rate: forward camera [Hz]; lighting: scales the room's lights.
    face_diameter: d_f assumed by (5.5) [m].
    luenberger_bandwidth: double pole of (5.20) [rad/s].
    """

    duration: float = 50.0
    time_step: float = 0.01
    distance: float = 2.0
    max_error: float = 3.0
    rate_penalty: float = 0.01
    walker: WalkerParams = field(default_factory=WalkerParams)
    camera_rate: float = 30.0
    lighting: float = 1.0
    detection: FaceDetectionParams = field(
        default_factory=FaceDetectionParams)
    face_diameter: float = 0.16
    luenberger_bandwidth: float = 8.0
    drone: ArDroneParams = field(default_factory=ArDroneParams)
    imu: ImuParams = field(default_factory=ImuParams)
    optic_flow: OpticFlowParams = field(default_factory=OpticFlowParams)
    altimeter: UltrasonicParams = field(default_factory=_altimeter)


def build_face_env_diagram(params: FaceEnvParams, run_seed: int):
    """Input ``action``; outputs ``observations`` (8),
    ``relative_position_true`` (3), ``color_image``, ``command`` (4)."""
    p = params
    camera = replace(FORWARD_CAMERA, rate=p.camera_rate)
    b = DiagramBuilder()
    scene_graph = b.AddSystem(SceneGraph())
    add_room_renderer(scene_graph, lighting=p.lighting)
    walker = add_walker(b, scene_graph, p.walker)
    x0 = initial_drone_state(p.walker, p.distance, camera)
    drone = b.AddNamedSystem("ardrone", ArDrone(p.drone, x0))
    state = drone.GetOutputPort("state")
    cam = add_drone_camera(b, scene_graph, state, camera=camera)
    tracker = face_tracker_params(p.detection, camera, distance=p.distance,
                                  face_diameter=p.face_diameter)
    face = add_face_tracking(b, cam["color_image"], camera=camera,
                             detection=p.detection, tracker=tracker,
                             face_diameter=p.face_diameter,
                             run_seed=run_seed)
    truth = add_true_relative_position(
        b, state, walker.GetOutputPort("face_position"), camera=camera)
    sensors = add_inertial_sensors(b, state, run_seed=run_seed, imu=p.imu,
                                   optic_flow=p.optic_flow,
                                   ultrasonic=p.altimeter)
    altitude = add_altitude_rate_estimators(
        b, sensors["altitude"],
        luenberger=LuenbergerParams.from_bandwidth(p.altimeter.period,
                                                   p.luenberger_bandwidth),
        chebyshev=ChebyshevParams(rate=p.altimeter.rate_hz),
        initial_altitude=x0[Z], select="luenberger")
    yaw = b.AddNamedSystem("imu_yaw", Demultiplexer([2, 1]))
    yaw_rate = b.AddNamedSystem("imu_yaw_rate", Demultiplexer([2, 1]))
    b.Connect(sensors["imu_rpy"], yaw.get_input_port())
    b.Connect(sensors["imu_euler_rates"], yaw_rate.get_input_port())
    obs = b.AddNamedSystem("observations", Multiplexer([3, 2, 1, 1, 1]))
    for i, port in enumerate((face["relative_position"],
                              sensors["optic_flow"],
                              altitude["altitude_rate"],
                              yaw.get_output_port(1),
                              yaw_rate.get_output_port(1))):
        b.Connect(port, obs.get_input_port(i))
    scale = b.AddNamedSystem("action_scale",
                             Gain(k=command_limits(p.drone)))
    b.Connect(scale.get_output_port(), drone.GetInputPort("command"))
    b.ExportInput(scale.get_input_port(), "action")
    b.ExportOutput(obs.get_output_port(), "observations")
    b.ExportOutput(truth["relative_position_true"], "relative_position_true")
    b.ExportOutput(cam["color_image"], "color_image")
    b.ExportOutput(scale.get_output_port(), "command")
    diagram = b.Build()
    diagram.set_name("face_following_env")
    return diagram


class FaceFollowingEnv(DroneGymEnv):
    """``uavlab/FaceFollowing-v0`` (module docstring); ``params`` a
    `FaceEnvParams` or its fields as keywords."""

    observation_size = 8

    def __init__(self, params: FaceEnvParams | None = None,
                 render_mode="rgb_array", **fields):
        if params is None:
            params = FaceEnvParams(**fields)
        self._set_point = np.array([0.0, params.distance, 0.0])
        super().__init__(params, render_rgb_port_id="color_image",
                         render_fps=params.camera_rate)

    def _build(self, run_seed: int):
        return build_face_env_diagram(self.params, run_seed)

    def _error(self, diagram, context, observation=None) -> np.ndarray:
        return self._output(diagram, "relative_position_true").Eval(
            context) - self._set_point
