"""The face follower of ch. 5 outdoors: gusty wind, GPS + bias EKF.

Composed from the library, not a scenario. The AR.Drone keeps 2 m in front
of the walking face as in ``face-follower`` (camera, Haar detection, Kalman
tracker (5.1)-(5.3), depth from face size (5.5)-(5.6), PD (5.13)-(5.15)),
but under the gusty wind of Fig. 3-3 (scaled to the 0.42 kg airframe), and
its altitude rate comes from the GPS-bias EKF of ch. 3 on the IMU, optic
flow, ultrasonic, barometer and GPS, instead of the Luenberger observer. Nothing here reads the true state but the logs.

    uavlab run examples/face_follower_outdoors.py --duration 30
"""

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from uavlab.blocks import seeded
from uavlab.blocks.camera_rig import add_drone_camera, initial_drone_state
from uavlab.blocks.estimators import RigidBody, add_fusion_estimator
from uavlab.blocks.face import add_face_tracking, add_true_relative_position
from uavlab.blocks.logs import log_estimate, log_truth
from uavlab.blocks.sensors import add_gps, add_inertial_sensors
from uavlab.metrics import metric
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check
from uavlab.systems.controllers.face_following import (
    FaceFollowingController,
    FaceFollowingParams,
)
from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams
from uavlab.systems.plants.walker import (
    WalkerParams,
    add_room_renderer,
    add_walker,
)
from uavlab.systems.plants.wind import GustyWind, WindParams
from uavlab.systems.sensors.altimeter import BarometerParams
from uavlab.systems.sensors.cameras import FORWARD_CAMERA


def _light_wind() -> WindParams:
    """Fig. 3-3's wind per kilogram, on the 0.42 kg AR.Drone."""
    k = ArDroneParams().mass / 1.38
    w = WindParams()
    return replace(w, mean=tuple(k * m for m in w.mean),
                   turbulence_std=k * w.turbulence_std,
                   gust_amplitude=k * w.gust_amplitude,
                   max_force=k * w.max_force)


@dataclass(frozen=True)
class OutdoorFaceConfig:
    duration: float = 30.0
    seed: int = 0
    walker: WalkerParams = field(default_factory=WalkerParams)
    wind: WindParams = field(default_factory=_light_wind)
    control: FaceFollowingParams = field(default_factory=FaceFollowingParams)
    drone: ArDroneParams = field(default_factory=ArDroneParams)
    log_period: float = 0.02


def build(config, session):
    b, camera = DiagramBuilder(), FORWARD_CAMERA
    scene_graph = b.AddSystem(SceneGraph())
    add_room_renderer(scene_graph)
    walker = add_walker(b, scene_graph, config.walker)
    x0 = initial_drone_state(config.walker, config.control.distance, camera)
    drone = b.AddNamedSystem("ardrone", ArDrone(config.drone, x0))
    wind = b.AddNamedSystem("wind", GustyWind(seeded(config.wind,
                                                     config.seed)))
    b.Connect(wind.GetOutputPort("force"), drone.GetInputPort(
        "external_force"))
    state = drone.GetOutputPort("state")
    face = add_face_tracking(b, add_drone_camera(
        b, scene_graph, state, camera=camera)["color_image"], camera=camera,
        run_seed=config.seed)
    sensors = add_inertial_sensors(
        b, state, run_seed=config.seed, barometer=BarometerParams()).merged(
        add_gps(b, state, run_seed=config.seed, dropout=None))
    sensors.outputs["thrust_torque"] = drone.GetOutputPort("thrust_torque")
    ekf = add_fusion_estimator(b, "bias_ekf", sensors, initial_state=x0,
                               body=RigidBody.of(config.drone),
                               run_seed=config.seed)
    split = b.AddNamedSystem("estimate_split", Demultiplexer([8, 1, 3]))
    b.Connect(ekf["estimated_state"], split.get_input_port())
    controller = b.AddNamedSystem("controller",
                                  FaceFollowingController(config.control))
    for name, port in (("relative_position", face["relative_position"]),
                       ("velocity_body", sensors["optic_flow"]),
                       ("altitude_rate", split.get_output_port(1)),
                       ("imu_rpy", sensors["imu_rpy"]),
                       ("imu_euler_rates", sensors["imu_euler_rates"])):
        b.Connect(port, controller.GetInputPort(name))
    b.Connect(controller.GetOutputPort("command"),
              drone.GetInputPort("command"))
    truth = add_true_relative_position(
        b, state, walker.GetOutputPort("face_position"), camera=camera)
    rec = SignalRecorder(b)
    log_truth(rec, state, config.log_period)
    log_estimate(b, rec, "bias_ekf", ekf, config.log_period)
    rec.add("relative", truth["relative_position_true"],
            {"true": slice(0, 3)}, period=config.log_period)
    rec.add("relative_estimate", face["relative_position"],
            {"estimate": slice(0, 3)}, period=config.log_period)
    return BuiltRun(b.Build(), rec, check=truth_check(drone))


def metrics(config, log):
    true = log["relative/true"]
    keep = log["relative/t"] > 2.0
    err = true[keep] - np.array([0.0, config.control.distance, 0.0])
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    return {f"following_rms_{a}": metric(float(rms[i]), "m",
                                         note="true relative position "
                                              "minus the set-point")
            for i, a in enumerate(("lateral", "depth", "vertical"))}


SCENARIO = Scenario("face-follower-outdoors", "the face follower under "
                    "gusty wind, climb rate from a GPS + bias EKF",
                    OutdoorFaceConfig, build, metrics)
