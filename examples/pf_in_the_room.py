"""The chapter-3 particle filter localising the AR.Drone in the ch. 4 room.

Composed from the library, not a scenario: the drone flies a 1 m circle in
the textured room on the PD (5.13)-(5.15); the visual localization block
(forward camera, monocular SLAM, visual EKF) gives a metric position fix,
and the bootstrap particle filter (3.16)-(3.23) fuses that fix with the IMU,
optic flow, ultrasonic and the autopilot's thrust, closing the loop. The
visual EKF's own estimate is logged beside it, and both are scored against
the truth with their own standard deviations (NEES).

    uavlab run examples/pf_in_the_room.py --set estimator=bias_ekf
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder

from uavlab.blocks.estimators import (
    RigidBody,
    add_fusion_estimator,
    estimator_choice,
)
from uavlab.blocks.logs import log_estimate, log_reference, log_truth
from uavlab.blocks.sensors import add_inertial_sensors
from uavlab.blocks.visual import RoomParams, add_room, add_visual_localization
from uavlab.metrics import metric, position_errors, rmse
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check
from uavlab.systems.controllers.pd import PDGains, PDPositionController
from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)

Estimator = estimator_choice()  # the registered names


@dataclass(frozen=True)
class PfRoomConfig:
    duration: float = 30.0
    seed: int = 0
    estimator: Estimator = "pf"  # any registered one
    reference: ReferenceConfig = field(default_factory=lambda: ReferenceConfig(
        shape="circle", radius=1.0, period=15.0, altitude=1.0, ramp_time=4.0,
        start_time=2.0))
    room: RoomParams = field(default_factory=RoomParams)
    drone: ArDroneParams = field(default_factory=ArDroneParams)
    controller: PDGains = field(default_factory=PDGains)
    log_period: float = 0.02


def build(config, session):
    b = DiagramBuilder()
    scene_graph = b.AddSystem(SceneGraph())
    add_room(scene_graph, config.room, wall_yaw=np.pi / 2)
    ref = make_reference(config.reference)
    x0 = np.zeros(12)
    x0[:3], x0[5] = ref.evaluate(0.0)[0], np.pi / 2  # camera at the wall
    drone = b.AddNamedSystem("ardrone", ArDrone(config.drone, x0))
    state = drone.GetOutputPort("state")
    geometry = add_drone_geometry(b, scene_graph, state)
    inertial = add_inertial_sensors(b, state, run_seed=config.seed)
    visual = add_visual_localization(
        b, scene_graph, drone_frame_id=geometry.frame_id, inertial=inertial,
        initial_state=x0, run_seed=config.seed)
    sources = inertial.merged(visual)  # position_fix from the visual chain
    sources.outputs["thrust_torque"] = drone.GetOutputPort("thrust_torque")
    est = add_fusion_estimator(b, config.estimator, sources, initial_state=x0,
                               body=RigidBody.of(config.drone),
                               run_seed=config.seed)
    source = b.AddNamedSystem("reference", ReferenceSource(ref))
    pd = b.AddNamedSystem("pd", PDPositionController(
        PDGains(**{**config.controller.__dict__, "psi_d": np.pi / 2})))
    b.Connect(source.get_output_port(), pd.GetInputPort("reference"))
    b.Connect(est["estimated_state"], pd.GetInputPort("state"))
    b.Connect(pd.GetOutputPort("command"), drone.GetInputPort("command"))
    rec = SignalRecorder(b)
    log_truth(rec, state, config.log_period)
    log_reference(rec, source.get_output_port(), config.log_period)
    log_estimate(b, rec, config.estimator, est, config.log_period)
    log_estimate(b, rec, "visual_ekf", visual, config.log_period)
    return BuiltRun(b.Build(), rec, check=truth_check(drone))


def metrics(config, log):
    out = {}
    for name in (config.estimator, "visual_ekf"):
        t, err = position_errors(log, name)
        std = log[f"{name}/position_std"]
        keep = t > 3.0
        nees = np.sum((err[keep] / std[keep]) ** 2, axis=1)
        out[f"{name}_rmse"] = metric(rmse(err[keep]), "m")
        out[f"{name}_position_nees"] = metric(
            float(np.mean(nees)), "", note="3 for a consistent filter")
    _, track = position_errors(log, "truth", "reference")
    out["tracking_rmse"] = metric(rmse(track), "m")
    return out


SCENARIO = Scenario("pf-in-the-room", "the ch. 3 particle filter on the ch. 4 "
                    "visual position fix, closing a PD loop in the room",
                    PfRoomConfig, build, metrics)
