"""The `tracking` diagram: reference -> PD position loop -> AR.Drone.

    ReferenceSource --reference--> PDPositionController --command--> ArDrone
                                         ^                             |
                                         +--- state or estimate -------+

``estimator="truth"``: the true state closes the loop (5.13)-(5.15), the
AR.Drone's autopilot inside the plant. Any registered estimator of
`blocks.estimators` (``ekf``, ``bias_ekf``, ``pf``, ``pf_bias``, ...) can
close it instead,
fed by the inertial block (IMU, optic flow, ultrasonic), the motion-capture
stream of 2.3 as its position fix and the autopilot's ``thrust_torque``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from blocks.block import Block
from blocks.estimators import (
    RigidBody,
    add_fusion_estimator,
    check_estimator,
)
from blocks.sensors import add_inertial_sensors, add_motion_capture
from systems.controllers.pd import PDGains, PDPositionController
from systems.estimators.bias_ekf import BiasEkfParams
from systems.estimators.fusion_system import FusionParams
from systems.estimators.particle_filter import ParticleFilterParams
from systems.plants.ardrone import ArDrone, ArDroneParams
from systems.references import ReferenceConfig, ReferenceSource, make_reference
from systems.sensors.altimeter import UltrasonicParams
from systems.sensors.imu import ImuParams
from systems.sensors.mocap import MocapParams
from systems.sensors.optic_flow import OpticFlowParams
from systems.state import POSITION

@dataclass
class TrackingHandles:
    builder: DiagramBuilder
    drone: ArDrone
    controller: PDPositionController
    reference: ReferenceSource
    feedback: object = None  # the output port the controller reads
    estimator: Block | None = None  # the fusion estimator, or None
    sensors: Block | None = None


def initial_state_at(reference) -> np.ndarray:
    """Hovering at the reference's start point, level, at rest."""
    p, _, _ = reference.evaluate(0.0)
    x0 = np.zeros(12)
    x0[POSITION] = p
    return x0


def build_tracking(*, reference: ReferenceConfig, drone: ArDroneParams,
                   controller: PDGains, estimator: str = "truth",
                   seed: int = 0, imu: ImuParams = ImuParams(),
                   optic_flow: OpticFlowParams = OpticFlowParams(),
                   ultrasonic: UltrasonicParams = UltrasonicParams(),
                   mocap: MocapParams = MocapParams(),
                   fusion: FusionParams = FusionParams(),
                   pf: ParticleFilterParams = ParticleFilterParams(),
                   bias_ekf: BiasEkfParams = BiasEkfParams(),
                   sensor_profile: str = "thesis") -> TrackingHandles:
    """Adds the systems to a new builder and wires them; the sensors and the
    estimator only when ``estimator`` names a registered one (not
    ``truth``)."""
    check_estimator(estimator, "truth")
    builder = DiagramBuilder()
    ref = make_reference(reference)
    x0 = initial_state_at(ref)
    source = builder.AddNamedSystem("reference", ReferenceSource(ref))
    plant = builder.AddNamedSystem("ardrone", ArDrone(drone, initial_state=x0))
    pd = builder.AddNamedSystem("pd_controller", PDPositionController(controller))
    h = TrackingHandles(builder, plant, pd, source,
                        feedback=plant.GetOutputPort("state"))
    if estimator != "truth":
        state = plant.GetOutputPort("state")
        h.sensors = add_inertial_sensors(
            builder, state, run_seed=seed, imu=imu, optic_flow=optic_flow,
            ultrasonic=ultrasonic, profile=sensor_profile).merged(
            add_motion_capture(
                builder, state, run_seed=seed, mocap=mocap))
        h.sensors.outputs["thrust_torque"] = plant.GetOutputPort(
            "thrust_torque")
        h.estimator = add_fusion_estimator(
            builder, estimator, h.sensors, body=RigidBody.of(drone),
            initial_state=x0, run_seed=seed, fusion=fusion, pf=pf,
            bias_ekf=bias_ekf)
        h.feedback = h.estimator["estimated_state"]
    builder.Connect(source.GetOutputPort("reference"),
                    pd.GetInputPort("reference"))
    builder.Connect(h.feedback, pd.GetInputPort("state"))
    builder.Connect(pd.GetOutputPort("command"), plant.GetInputPort("command"))
    return h
