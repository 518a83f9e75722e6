"""The `gps-fusion` diagram (ch. 3): spiral under wind, every estimator.

    reference --> SlidingMode --attitude_setpoint--> AttitudePD --> Quadrotor
                    ^  (estimator: ekf | bias_ekf | pf | ... | truth) |  ^
                    |                                                 |  wind
  every estimator <-- inertial block (IMU, flow, sonar, baro) <-+
                         <-- GPS block (receiver -> dropout) <---------+

Built from `blocks`: every registered estimator (`blocks.estimators`, or
those named by ``estimators``) reads the same sensor outputs, so they are
compared on identical data; the one named by ``estimator`` closes
the sliding-mode loop. A second, open-loop ("shadow") sliding-mode
controller with the other law reads the same estimate, so the chattering of
twisting and super-twisting is measured on the same input. The embedded
attitude/altitude PD runs on the sensors (`OnboardState`: attitude and
rates from the IMU, position and velocity from the feedback estimate, whose
altitude holds the ultrasonic and barometer); only ``estimator="truth"``
gives it the true state.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from blocks import Block, seeded
from blocks.estimators import (
    RigidBody,
    add_fusion_estimator,
    check_estimator,
    estimator_names,
)
from blocks.sensors import add_gps, add_inertial_sensors
from systems.controllers.attitude import (
    AttitudeAltitudeController,
    AttitudeGains,
)
from systems.controllers.sliding_mode import (
    SlidingModeController,
    SlidingModeParams,
)
from systems.estimators.bias_ekf import BiasEkfParams
from systems.estimators.fusion_system import FusionParams
from systems.estimators.onboard_state import OnboardState
from systems.estimators.particle_filter import ParticleFilterParams
from systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant
from systems.plants.wind import GustyWind, WindParams
from systems.references import ReferenceConfig, ReferenceSource, make_reference
from systems.sensors.altimeter import BarometerParams, UltrasonicParams
from systems.sensors.gps import GpsParams
from systems.sensors.gps_dropout import GpsDropoutParams
from systems.sensors.imu import ImuParams
from systems.sensors.optic_flow import OpticFlowParams
from systems.state import POSITION, YAW


@dataclass
class GpsFusionHandles:
    builder: DiagramBuilder
    plant: QuadrotorPlant
    reference: ReferenceSource
    controller: SlidingModeController
    shadow: SlidingModeController
    attitude: AttitudeAltitudeController
    wind: GustyWind
    sensors: Block  # inertial + GPS signals
    estimators: dict  # name -> estimator Block


def build_gps_fusion(*, reference: ReferenceConfig, quadrotor: QuadrotorParams,
                     plant_time_step: float, attitude: AttitudeGains,
                     controller: SlidingModeParams, estimator: str,
                     wind: WindParams, imu: ImuParams, gps: GpsParams,
                     dropout: GpsDropoutParams, optic_flow: OpticFlowParams,
                     ultrasonic: UltrasonicParams, barometer: BarometerParams,
                     fusion: FusionParams, pf: ParticleFilterParams,
                     seed: int, sensor_profile: str = "thesis",
                     bias_ekf: BiasEkfParams = BiasEkfParams(),
                     estimators: tuple[str, ...] | None = None
                     ) -> GpsFusionHandles:
    """Adds and wires every system; every noise source seeded from ``seed``.

    ``estimator``: the one closing the loop (a registered name or
    ``truth``); ``estimators``: those run side by side (default: every
    registered one; the feedback estimator is always among them)."""
    check_estimator(estimator, "truth")
    names = estimator_names() if estimators is None else tuple(estimators)
    for name in names:
        check_estimator(name, field="estimators")
    if estimator != "truth" and estimator not in names:
        names += (estimator,)
    b = DiagramBuilder()
    ref = make_reference(reference)
    p0, _, _ = ref.evaluate(0.0)
    x0 = np.zeros(12)
    x0[POSITION] = p0
    x0[YAW] = controller.yaw_d
    source = b.AddNamedSystem("reference", ReferenceSource(ref))
    plant = b.AddNamedSystem("quadrotor", QuadrotorPlant(
        quadrotor, time_step=plant_time_step, initial_state=x0))
    att = b.AddNamedSystem("attitude", AttitudeAltitudeController(
        attitude, quadrotor))
    wind_sys = b.AddNamedSystem("wind", GustyWind(seeded(wind, seed)))
    state = plant.GetOutputPort("state")
    b.Connect(wind_sys.GetOutputPort("force"),
              plant.GetInputPort("external_force"))
    b.Connect(att.GetOutputPort("thrust_torque"),
              plant.GetInputPort("thrust_torque"))

    sensors = add_inertial_sensors(
        b, state, run_seed=seed, imu=imu, optic_flow=optic_flow,
        ultrasonic=ultrasonic, barometer=barometer,
        profile=sensor_profile).merged(
        add_gps(b, state, run_seed=seed, gps=gps, dropout=dropout,
                profile=sensor_profile))
    sensors.outputs["thrust_torque"] = att.GetOutputPort("thrust_torque")
    body = RigidBody.of(quadrotor)
    added = {
        kind: add_fusion_estimator(b, kind, sensors, body=body,
                                   initial_state=x0, run_seed=seed,
                                   fusion=fusion, pf=pf, bias_ekf=bias_ekf)
        for kind in names}

    smc = b.AddNamedSystem("sliding_mode", SlidingModeController(controller))
    other = ("super_twisting" if controller.law == "twisting"
             else "twisting")
    shadow = b.AddNamedSystem("shadow_sliding_mode", SlidingModeController(
        dataclasses.replace(controller, law=other)))
    fb = state if estimator == "truth" else \
        added[estimator]["estimated_state"]
    for c in (smc, shadow):
        b.Connect(fb, c.GetInputPort("estimated_state"))
        b.Connect(source.GetOutputPort("reference"),
                  c.GetInputPort("reference"))
    b.Connect(smc.GetOutputPort("attitude_setpoint"),
              att.GetInputPort("setpoint"))
    if estimator == "truth":
        b.Connect(state, att.GetInputPort("state"))
    else:
        onboard = b.AddNamedSystem("onboard_state", OnboardState())
        b.Connect(fb, onboard.GetInputPort("estimated_state"))
        b.Connect(sensors["imu_rpy"], onboard.GetInputPort("imu_rpy"))
        b.Connect(sensors["imu_euler_rates"],
                  onboard.GetInputPort("imu_euler_rates"))
        b.Connect(onboard.GetOutputPort("state"), att.GetInputPort("state"))
    return GpsFusionHandles(b, plant, source, smc, shadow, att, wind_sys,
                            sensors, added)
