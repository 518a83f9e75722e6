"""Two AR.Drones in one diagram: a follower keeps 1.5 m behind the leader.

Composed from the library, not a scenario: each drone has its own inertial
block and motion-capture stream (``instance`` 0 and 1: distinct noise), its
own EKF (3.5)-(3.15) and PD (5.13)-(5.15). The leader flies the 3 m
lemniscate; the follower's reference is the leader's *estimated* state plus
an offset in the leader's heading frame (`FollowReference`).

    uavlab run examples/two_drones.py --duration 30
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from uavlab.blocks.estimators import (
    RigidBody,
    add_fusion_estimator,
    estimator_choice,
)
from uavlab.blocks.logs import (
    ARDRONE_COMMAND,
    log_command,
    log_estimate,
    log_truth,
)
from uavlab.blocks.sensors import add_inertial_sensors, add_motion_capture
from uavlab.metrics import metric, rmse
from uavlab.recording import SignalRecorder
from uavlab.replay import BLUE, ORANGE
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check
from uavlab.systems.controllers.pd import PDGains, PDPositionController
from uavlab.systems.plants.ardrone import ArDrone, ArDroneParams
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)
from uavlab.systems.references.follow import FollowParams, FollowReference

Estimator = estimator_choice()  # the registered names


@dataclass(frozen=True)
class TwoDronesConfig:
    duration: float = 40.0
    seed: int = 0
    estimator: Estimator = "ekf"  # any registered one
    reference: ReferenceConfig = field(default_factory=lambda: ReferenceConfig(
        shape="lemniscate", size=3.0, period=20.0, altitude=1.0,
        ramp_time=4.0))
    follow: FollowParams = field(default_factory=FollowParams)
    drone: ArDroneParams = field(default_factory=ArDroneParams)
    controller: PDGains = field(default_factory=PDGains)
    log_period: float = 0.02


def add_drone(b, name, x0, reference_port, config, instance):
    """One AR.Drone flying on its own sensors, EKF and PD."""
    drone = b.AddNamedSystem(name, ArDrone(config.drone, initial_state=x0))
    state = drone.GetOutputPort("state")
    sensors = add_inertial_sensors(
        b, state, run_seed=config.seed, prefix=f"{name}_",
        instance=instance).merged(add_motion_capture(
            b, state, run_seed=config.seed, prefix=f"{name}_",
            instance=instance))
    sensors.outputs["thrust_torque"] = drone.GetOutputPort("thrust_torque")
    est = add_fusion_estimator(
        b, config.estimator, sensors, body=RigidBody.of(config.drone),
        initial_state=x0, run_seed=config.seed, name=f"{name}_estimator",
        instance=instance)
    pd = b.AddNamedSystem(f"{name}_pd", PDPositionController(config.controller))
    b.Connect(reference_port, pd.GetInputPort("reference"))
    b.Connect(est["estimated_state"], pd.GetInputPort("state"))
    b.Connect(pd.GetOutputPort("command"), drone.GetInputPort("command"))
    return drone, est, pd


def build(config, session):
    b = DiagramBuilder()
    ref = b.AddNamedSystem("reference", ReferenceSource(make_reference(
        config.reference)))
    x0 = np.zeros(12)
    x0[:3] = make_reference(config.reference).evaluate(0.0)[0]
    leader, leader_est, leader_pd = add_drone(
        b, "leader", x0, ref.GetOutputPort("reference"), config, 0)
    follow = b.AddNamedSystem("follow", FollowReference(config.follow))
    b.Connect(leader_est["estimated_state"], follow.GetInputPort(
        "leader_state"))
    x1 = x0.copy()
    x1[:3] += config.follow.offset
    follower, follower_est, _ = add_drone(
        b, "follower", x1, follow.GetOutputPort("reference"), config, 1)
    rec = SignalRecorder(b)
    log_truth(rec, leader.GetOutputPort("state"), config.log_period)
    log_truth(rec, follower.GetOutputPort("state"), config.log_period,
              group="follower_truth")
    rec.add("follower_reference", follow.GetOutputPort("reference"),
            {"position": slice(0, 3)}, period=config.log_period)
    log_estimate(b, rec, "leader_estimate", leader_est, config.log_period)
    log_estimate(b, rec, "follower_estimate", follower_est, config.log_period)
    log_command(rec, leader_pd.GetOutputPort("command"), ARDRONE_COMMAND,
                config.controller.period)
    return BuiltRun(b.Build(), rec, check=truth_check(follower))


def metrics(config, log):
    p_l, p_f = log["truth/position"], log["follower_truth/position"]
    n = min(len(p_l), len(p_f))
    yaw = log["truth/rpy"][:n, 2]
    d = np.asarray(config.follow.offset)
    want = p_l[:n] + np.column_stack([
        np.cos(yaw) * d[0] - np.sin(yaw) * d[1],
        np.sin(yaw) * d[0] + np.cos(yaw) * d[1], np.full(n, d[2])])
    keep = log["truth/t"][:n] >= 5.0
    return {
        "follower_offset_rmse": metric(rmse(p_f[:n][keep] - want[keep]), "m",
                                       note="true follower vs true leader "
                                            "+ offset, after 5 s"),
        "min_separation": metric(float(np.min(np.linalg.norm(
            p_f[:n] - p_l[:n], axis=1))), "m"),
    }


def replay(config, log, rep):
    for group, color in (("truth", BLUE), ("follower_truth", ORANGE)):
        rep.add_trajectory_line(f"{group}_path", log[f"{group}/position"],
                                color)
        rep.add_drone(group, log[f"{group}/t"], log[f"{group}/position"],
                      log[f"{group}/rpy"], arm_length=config.drone.arm_length)


SCENARIO = Scenario("two-drones", "two AR.Drones: a follower keeps an offset "
                    "behind the leader's estimate", TwoDronesConfig, build,
                    metrics, replay=replay)
