"""A 12-state fusion estimator of ch. 3 chosen by name, wired by signal name.

``add_fusion_estimator(builder, "pf", sources, ...)`` adds the EKF
(3.5)-(3.15), the GPS-bias EKF or the bootstrap particle filter (3.16)-(3.23)
and connects every contract input (:mod:`systems.estimators.contract`) that
``sources`` provides: the inertial block, a position source (the GPS chain,
motion capture or the visual chain) and the plant's ``thrust_torque``. The
measurement noise comes from the sensors' own declarations (the ``params``
of the blocks that made the sources), so an estimator never assumes a noise
the sensor does not have.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from systems.estimators.bias_ekf import (
    BiasEkfParams,
    BiasExtendedKalmanFilter,
    bias_model,
)
from systems.estimators.contract import connect_inputs
from systems.estimators.ekf import ExtendedKalmanFilter
from systems.estimators.fusion_model import FusionModel, MeasurementNoise
from systems.estimators.fusion_system import (
    READINGS_OPTIONAL,
    SENSOR_READINGS,
    FusionParams,
)
from systems.estimators.particle_filter import (
    ParticleFilter,
    ParticleFilterParams,
)

from blocks.block import Block
from blocks.seeding import seeded

# ekf (3.5)-(3.15); bias_ekf (GPS bias as Gauss-Markov states); pf the
# particle filter (3.16)-(3.23) with a spread it keeps; pf_bias the PF with
# the GPS bias Rao-Blackwellised (`ParticleFilterParams.gps_bias`)
FUSION_ESTIMATORS = ("ekf", "bias_ekf", "pf", "pf_bias")


@dataclass(frozen=True)
class RigidBody:
    """What the process model (3.13) knows of the airframe."""

    mass: float
    gravity: float
    inertia: tuple[float, float, float]

    @staticmethod
    def of(params) -> "RigidBody":
        """From any plant params with ``mass``, ``gravity``, ``inertia``
        (`QuadrotorParams`, `ArDroneParams`)."""
        return RigidBody(float(params.mass), float(params.gravity),
                         tuple(float(v) for v in params.inertia))


NOISE_HORIZON_S = 60.0  # slow sensor errors are sized at this age [s]
TYPICAL_SPEED = 1.0  # a flow scale error is sized at this speed [m/s]


def measurement_noise(sensor_params: dict, position_std) -> MeasurementNoise:
    """The (3.12) measurement noise from the sensors' declared figures
    (``sensor_params``: a block's ``params`` with ``imu``, ``optic_flow``,
    ``ultrasonic``, optional ``barometer`` and ``position_period``).

    The filters model each sensor as white noise; the slow errors a
    realistic sensor adds (the flow's bias and scale error, the gyro's and
    the barometer's random walks) are folded into that white std, sized at
    `TYPICAL_SPEED` and `NOISE_HORIZON_S`: an approximation that keeps the
    covariance from claiming what the sensor cannot give. For the thesis
    profile these terms are zero and the noise is the sensors' own.
    """
    imu, flow = sensor_params["imu"], sensor_params["optic_flow"]
    baro = sensor_params.get("barometer")
    noise = MeasurementNoise.from_sensors(
        imu, position_std, flow, sensor_params["ultrasonic"], baro,
        gps_period=sensor_params.get("position_period", 0.2))
    changes = {}
    slow_flow = math.hypot(flow.bias_std,
                           flow.scale_std_at(1.0) * TYPICAL_SPEED)
    if slow_flow > 0:
        changes["flow_base"] = math.hypot(noise.flow_base, slow_flow)
    if imu.gyro_bias_rw_std > 0:
        changes["rates"] = math.hypot(
            imu.gyro_noise_std, imu.gyro_bias_total_std(NOISE_HORIZON_S))
    if baro is not None and baro.drift_rw_std > 0:
        changes["baro"] = baro.total_std(NOISE_HORIZON_S)
    return dataclasses.replace(noise, **changes)


def make_fusion_estimator(kind: str, *, body: RigidBody, sensor_params: dict,
                          fusion: FusionParams, pf: ParticleFilterParams,
                          initial_state, run_seed: int, instance: int = 0,
                          bias_ekf: BiasEkfParams = BiasEkfParams()):
    """The estimator system ``kind`` (one of `FUSION_ESTIMATORS`);
    ``bias_ekf`` the bias EKF's own process noise."""
    if kind not in FUSION_ESTIMATORS:
        raise ValueError(f"estimator must be one of "
                         f"{'|'.join(FUSION_ESTIMATORS)}, got {kind!r}")
    pos = sensor_params["position_noise"]
    args = (body.mass, body.gravity, body.inertia, fusion.period)
    if kind == "ekf":
        return ExtendedKalmanFilter(
            model=FusionModel(*args),
            noise=measurement_noise(sensor_params, pos.total_std),
            params=fusion, initial_state=initial_state)
    if kind == "pf":
        return ParticleFilter(
            model=FusionModel(*args),
            noise=measurement_noise(sensor_params, pos.total_std),
            params=fusion, pf=seeded(pf, run_seed, instance),
            initial_state=initial_state)
    if kind == "pf_bias":
        return ParticleFilter(
            model=FusionModel(*args),
            noise=measurement_noise(sensor_params, pos.white_std),
            params=fusion, gps=pos, initial_state=initial_state,
            pf=seeded(dataclasses.replace(  # its own stream: pf's id + 50
                pf, gps_bias=True, seed=(pf.seed + 50) % 100), run_seed,
                instance))
    return BiasExtendedKalmanFilter(
        model=bias_model(*args, pos),
        noise=measurement_noise(sensor_params, pos.white_std), gps=pos,
        params=fusion, bias_params=bias_ekf, initial_state=initial_state)


def sensor_readings(builder, sources: Block):
    """The filters' optional ``sensor_readings`` input: `SENSOR_READINGS`
    of ``sources`` stacked by one C++ Multiplexer, made once and kept in
    ``sources.outputs`` (so every filter on these sources reads it: one
    read a tick instead of seven each), then the flags of the
    `READINGS_OPTIONAL` sources (a missing one reads NaN, flagged 0).
    None when a required source is missing."""
    port = sources.outputs.get("sensor_readings")
    if port is None and all(n in sources.outputs for n in SENSOR_READINGS
                            if n not in READINGS_OPTIONAL):
        taken = {s.get_name() for s in builder.GetSystems()}
        name, i = "sensor_readings", 1
        while name in taken:
            i += 1
            name = f"sensor_readings_{i}"
        present = [float(n in sources.outputs) for n in READINGS_OPTIONAL]
        mux = builder.AddNamedSystem(name, Multiplexer(
            [*SENSOR_READINGS.values(), len(present)]))
        for i, n in enumerate(SENSOR_READINGS):
            source = sources.outputs.get(n)
            if source is None:
                source = builder.AddNamedSystem(
                    f"{name}_no_{n}", ConstantVectorSource(
                        np.full(SENSOR_READINGS[n], np.nan))).get_output_port()
            builder.Connect(source, mux.get_input_port(i))
        flags = builder.AddNamedSystem(f"{name}_present",
                                       ConstantVectorSource(present))
        builder.Connect(flags.get_output_port(),
                        mux.get_input_port(len(SENSOR_READINGS)))
        port = sources.outputs["sensor_readings"] = mux.get_output_port()
    return port


def add_fusion_estimator(builder, kind: str, sources: Block, *,
                         body: RigidBody, initial_state, run_seed: int,
                         fusion: FusionParams = FusionParams(),
                         pf: ParticleFilterParams = ParticleFilterParams(),
                         bias_ekf: BiasEkfParams = BiasEkfParams(),
                         name: str | None = None,
                         instance: int = 0) -> Block:
    """Adds estimator ``kind`` named ``name`` (default: ``kind``) and wires
    it to ``sources`` (a `Block`, e.g. ``inertial.merged(gps)`` plus
    ``thrust_torque``).

    Signals: ``estimated_state``, ``state_std``, ``valid`` (the contract)
    and ``covariance``.
    """
    estimator = builder.AddNamedSystem(name or kind, make_fusion_estimator(
        kind, body=body, sensor_params=sources.params, fusion=fusion, pf=pf,
        initial_state=initial_state, run_seed=run_seed, instance=instance,
        bias_ekf=bias_ekf))
    sensor_readings(builder, sources)
    connect_inputs(builder, estimator, sources.outputs)
    return Block(
        systems={"estimator": estimator},
        outputs={n: estimator.GetOutputPort(n) for n in
                 ("estimated_state", "state_std", "valid", "covariance")},
        params={"kind": kind})
