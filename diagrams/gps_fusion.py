"""The `gps-fusion` diagram (ch. 3): spiral under wind, three estimators.

    reference --> SlidingMode --attitude_setpoint--> AttitudePD --> Quadrotor
                    ^  (feedback: ekf | pf | bias_ekf | truth)        |  ^
                    |                                                 |  wind
       EKF, bias EKF, PF <-- IMU, optic flow, ultrasonic, barometer <-+
                         <-- GPS -> dropout <---------------------------+

All three estimators read the same sensor outputs, so they are compared on
identical data; the one named by ``feedback`` closes the sliding-mode loop.
A second, open-loop ("shadow") sliding-mode controller with the other law
reads the same estimate, so the chattering of twisting and super-twisting is
measured on the same input. The embedded attitude/altitude PD reads the true
state (its IMU and ultrasonic loop is much faster than the position loop).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from systems.controllers.attitude import (
    AttitudeAltitudeController,
    AttitudeGains,
)
from systems.controllers.sliding_mode import (
    SlidingModeController,
    SlidingModeParams,
)
from systems.estimators.bias_ekf import BiasExtendedKalmanFilter, bias_model
from systems.estimators.ekf import ExtendedKalmanFilter
from systems.estimators.fusion_model import FusionModel, MeasurementNoise
from systems.estimators.fusion_system import FusionParams
from systems.estimators.particle_filter import (
    ParticleFilter,
    ParticleFilterParams,
)
from systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant
from systems.plants.wind import GustyWind, WindParams
from systems.references import ReferenceConfig, ReferenceSource, make_reference
from systems.sensors.altimeter import (
    Barometer,
    BarometerParams,
    UltrasonicAltimeter,
    UltrasonicParams,
)
from systems.sensors.gps import Gps, GpsParams
from systems.sensors.gps_dropout import GpsDropout, GpsDropoutParams
from systems.sensors.imu import Imu, ImuParams
from systems.sensors.optic_flow import OpticFlow, OpticFlowParams

ESTIMATORS = ("ekf", "pf", "bias_ekf")


@dataclass
class GpsFusionHandles:
    builder: DiagramBuilder
    plant: QuadrotorPlant
    reference: ReferenceSource
    controller: SlidingModeController
    shadow: SlidingModeController
    attitude: AttitudeAltitudeController
    wind: GustyWind
    imu: Imu
    gps: Gps
    dropout: GpsDropout
    optic_flow: OpticFlow
    ultrasonic: UltrasonicAltimeter
    barometer: Barometer
    estimators: dict  # name -> estimator system


def reseeded(params, seed: int):
    """``params`` with its own seed offset by the run's seed."""
    return dataclasses.replace(params, seed=int(seed) * 1000 + params.seed)


def build_gps_fusion(*, reference: ReferenceConfig, quadrotor: QuadrotorParams,
                     plant_time_step: float, attitude: AttitudeGains,
                     controller: SlidingModeParams, feedback: str,
                     wind: WindParams, imu: ImuParams, gps: GpsParams,
                     dropout: GpsDropoutParams, optic_flow: OpticFlowParams,
                     ultrasonic: UltrasonicParams, barometer: BarometerParams,
                     fusion: FusionParams, pf: ParticleFilterParams,
                     seed: int) -> GpsFusionHandles:
    """Adds and wires every system; sensor and filter seeds from ``seed``."""
    if feedback not in ESTIMATORS + ("truth",):
        raise ValueError(f"feedback must be one of {ESTIMATORS + ('truth',)}")
    b = DiagramBuilder()
    ref = make_reference(reference)
    p0, _, _ = ref.evaluate(0.0)
    x0 = np.zeros(12)
    x0[0:3] = p0
    x0[5] = controller.yaw_d
    source = b.AddNamedSystem("reference", ReferenceSource(ref))
    plant = b.AddNamedSystem("quadrotor", QuadrotorPlant(
        quadrotor, time_step=plant_time_step, initial_state=x0))
    att = b.AddNamedSystem("attitude", AttitudeAltitudeController(
        attitude, quadrotor))
    wind_sys = b.AddNamedSystem("wind", GustyWind(reseeded(wind, seed)))
    imu_sys = b.AddNamedSystem("imu", Imu(reseeded(imu, seed)))
    gps_sys = b.AddNamedSystem("gps", Gps(reseeded(gps, seed)))
    drop = b.AddNamedSystem("gps_dropout",
                            GpsDropout(reseeded(dropout, seed)))
    flow = b.AddNamedSystem("optic_flow",
                            OpticFlow(reseeded(optic_flow, seed)))
    sonar = b.AddNamedSystem("ultrasonic",
                             UltrasonicAltimeter(reseeded(ultrasonic, seed)))
    baro = b.AddNamedSystem("barometer", Barometer(reseeded(barometer, seed)))

    state = plant.GetOutputPort("state")
    for s in (att, imu_sys, gps_sys, flow, sonar, baro):
        b.Connect(state, s.GetInputPort("state"))
    b.Connect(wind_sys.GetOutputPort("force"),
              plant.GetInputPort("external_force"))
    b.Connect(att.GetOutputPort("thrust_torque"),
              plant.GetInputPort("thrust_torque"))
    b.Connect(gps_sys.GetOutputPort("position"),
              drop.GetInputPort("position"))

    # the filters: measurement noise from the sensor models' declarations
    gps_noise = gps_sys.noise
    m_args = (quadrotor.mass, quadrotor.gravity, quadrotor.inertia,
              fusion.period)

    def noise(gps_std):
        return MeasurementNoise.from_sensors(imu, gps_std, optic_flow,
                                             ultrasonic, barometer,
                                             gps_period=gps.period)

    pf_params = reseeded(pf, seed)
    estimators = {
        "ekf": ExtendedKalmanFilter(
            model=FusionModel(*m_args), noise=noise(gps_noise.total_std),
            params=fusion, initial_state=x0),
        "pf": ParticleFilter(
            model=FusionModel(*m_args), noise=noise(gps_noise.total_std),
            params=fusion, pf=pf_params, initial_state=x0),
        "bias_ekf": BiasExtendedKalmanFilter(
            model=bias_model(*m_args, gps_noise),
            noise=noise(gps_noise.white_std), gps=gps_noise,
            params=fusion, initial_state=x0),
    }
    for name, est in estimators.items():
        b.AddNamedSystem(name, est)
        wiring = {
            "thrust_torque": att.GetOutputPort("thrust_torque"),
            "imu_rpy": imu_sys.GetOutputPort("rpy"),
            "imu_euler_rates": imu_sys.GetOutputPort("euler_rates"),
            "optic_flow": flow.GetOutputPort("velocity_body"),
            "altitude": sonar.GetOutputPort("altitude"),
            "altitude_valid": sonar.GetOutputPort("valid"),
            "barometer": baro.GetOutputPort("altitude"),
            "gps_position": drop.GetOutputPort("position"),
            "gps_valid": drop.GetOutputPort("valid"),
        }
        for port, src in wiring.items():
            b.Connect(src, est.GetInputPort(port))

    smc = b.AddNamedSystem("sliding_mode", SlidingModeController(controller))
    other = ("super_twisting" if controller.law == "twisting"
             else "twisting")
    shadow = b.AddNamedSystem("shadow_sliding_mode", SlidingModeController(
        dataclasses.replace(controller, law=other)))
    fb = state if feedback == "truth" else \
        estimators[feedback].GetOutputPort("estimated_state")
    for c in (smc, shadow):
        b.Connect(fb, c.GetInputPort("estimated_state"))
        b.Connect(source.GetOutputPort("reference"),
                  c.GetInputPort("reference"))
    b.Connect(smc.GetOutputPort("attitude_setpoint"),
              att.GetInputPort("setpoint"))
    return GpsFusionHandles(b, plant, source, smc, shadow, att, wind_sys,
                            imu_sys, gps_sys, drop, flow, sonar, baro,
                            estimators)
