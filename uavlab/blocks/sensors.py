"""Sensor blocks: the inertial set, the GPS chain, motion capture.

Each reads the plant's 12-state ``state`` port and gives the estimator
contract's signal names (:mod:`uavlab.systems.estimators.contract`); every sensor
is seeded from the run's seed by :func:`uavlab.blocks.seeding.seeded`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from uavlab.systems.sensors.altimeter import (
    Barometer,
    BarometerParams,
    UltrasonicAltimeter,
    UltrasonicParams,
)
from uavlab.systems.sensors.gps import Gps, GpsNoise, GpsParams
from uavlab.systems.sensors.gps_dropout import GpsDropout, GpsDropoutParams
from uavlab.systems.sensors.imu import Imu, ImuParams
from uavlab.systems.sensors.mocap import Mocap, MocapParams
from uavlab.systems.sensors.optic_flow import OpticFlow, OpticFlowParams
from uavlab.systems.sensors.profiles import profile_params

from uavlab.blocks.block import Block, Section
from uavlab.blocks.seeding import seeded


@dataclass(frozen=True)
class SensorsConfig:
    """The sensor-error profile of a run (``--set sensors.profile=...``).

    ``thesis``: the sensors as the scenario's parameters give them (the
    thesis-faithful white noise and biases). ``realistic``: every realistic
    error model of :mod:`uavlab.systems.sensors.profiles` switched on (bias random
    walks, scale errors, flow and sonar dropouts, spikes, barometer drift,
    GPS satellites and HDOP), over the scenario's own values.
    """

    profile: Literal["thesis", "realistic"] = "thesis"


@dataclass(frozen=True)
class InertialSensorsConfig(Section):
    """The inertial sensors' section (`apply_inertial_sensors`; systems
    named as the fields).

    imu, optic_flow, ultrasonic: the embedded sensors of ch. 2 / 3.3.
    barometer: the barometric altimeter (outdoors); null: none.
    sensors: the error profile over them (``sensors.profile=realistic``).
    """

    imu: ImuParams = field(default_factory=ImuParams)
    optic_flow: OpticFlowParams = field(default_factory=OpticFlowParams)
    ultrasonic: UltrasonicParams = field(default_factory=UltrasonicParams)
    barometer: BarometerParams | None = None
    sensors: SensorsConfig = field(default_factory=SensorsConfig)


@dataclass(frozen=True)
class GpsConfig(Section):
    """The GPS chain's section (`apply_gps`; systems ``gps``,
    ``gps_dropout``).

    gps: the receiver (urban-canyon error, or a replay file).
    dropout: its outages (every ``period_s`` plus random ones).
    sensors: the error profile (shared with `InertialSensorsConfig`).
    """

    gps: GpsParams = field(default_factory=GpsParams)
    dropout: GpsDropoutParams = field(default_factory=GpsDropoutParams)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)


@dataclass(frozen=True)
class MocapConfig(Section):
    """The motion-capture section (`apply_motion_capture`; system
    ``mocap``).

    mocap: the Optitrack stream of 2.3 (rate, noise, latency).
    sensors: the error profile (``realistic``: latency and jitter).
    """

    mocap: MocapParams = field(default_factory=MocapParams)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)


def _prepared(params, profile: str, run_seed: int, instance: int):
    """The profile applied, then the seeding rule."""
    return seeded(profile_params(profile, params=params), run_seed, instance)


def add_inertial_sensors(builder, state_port, *, run_seed: int,
                         imu: ImuParams | None = ImuParams(),
                         optic_flow: OpticFlowParams | None = OpticFlowParams(),
                         ultrasonic: UltrasonicParams | None =
                         UltrasonicParams(),
                         barometer: BarometerParams | None = None,
                         profile: str = "thesis",
                         prefix: str = "", instance: int = 0) -> Block:
    """The embedded sensors of ch. 2 / 3.3: IMU, downward optic flow,
    ultrasonic altimeter and (optionally) barometer; ``None`` leaves one out.

    Systems are named ``<prefix>imu``, ``<prefix>optic_flow``,
    ``<prefix>ultrasonic``, ``<prefix>barometer``. Signals: ``imu_rpy``,
    ``imu_euler_rates``, ``imu_acceleration``, ``imu_angular_velocity``,
    ``optic_flow``, ``altitude``, ``altitude_valid``, ``barometer``.
    ``optic_flow_valid`` is 0 while the flow is lost (realistic profile).
    ``params`` holds the parameters by role after the ``profile``
    (`SensorsConfig`) and the seeding rule (the estimators' noise models
    read them).
    """
    block = Block()
    if imu is not None:
        imu = _prepared(imu, profile, run_seed, instance)
        s = _add(builder, block, f"{prefix}imu", "imu", Imu(imu), state_port)
        block.outputs.update(
            imu_rpy=s.GetOutputPort("rpy"),
            imu_euler_rates=s.GetOutputPort("euler_rates"),
            imu_acceleration=s.GetOutputPort("acceleration"),
            imu_angular_velocity=s.GetOutputPort("angular_velocity"))
        block.params["imu"] = imu
    if optic_flow is not None:
        optic_flow = _prepared(optic_flow, profile, run_seed, instance)
        s = _add(builder, block, f"{prefix}optic_flow", "optic_flow",
                 OpticFlow(optic_flow), state_port)
        block.outputs["optic_flow"] = s.GetOutputPort("velocity_body")
        block.outputs["optic_flow_valid"] = s.GetOutputPort("valid")
        block.params["optic_flow"] = optic_flow
    if ultrasonic is not None:
        ultrasonic = _prepared(ultrasonic, profile, run_seed, instance)
        s = _add(builder, block, f"{prefix}ultrasonic", "ultrasonic",
                 UltrasonicAltimeter(ultrasonic), state_port)
        block.outputs.update(altitude=s.GetOutputPort("altitude"),
                             altitude_valid=s.GetOutputPort("valid"))
        block.params["ultrasonic"] = ultrasonic
    if barometer is not None:
        barometer = _prepared(barometer, profile, run_seed, instance)
        s = _add(builder, block, f"{prefix}barometer", "barometer",
                 Barometer(barometer), state_port)
        block.outputs["barometer"] = s.GetOutputPort("altitude")
        block.params["barometer"] = barometer
    return block


def apply_inertial_sensors(builder, config: InertialSensorsConfig,
                           state_port, *, run_seed: int, prefix: str = "",
                           instance: int = 0) -> Block:
    """`add_inertial_sensors` with the fields of ``config``."""
    return add_inertial_sensors(
        builder, state_port, run_seed=run_seed, imu=config.imu,
        optic_flow=config.optic_flow, ultrasonic=config.ultrasonic,
        barometer=config.barometer, profile=config.sensors.profile,
        prefix=prefix, instance=instance)


def apply_gps(builder, config: GpsConfig, state_port, *, run_seed: int,
              prefix: str = "", instance: int = 0) -> Block:
    """`add_gps` with the fields of ``config``."""
    return add_gps(builder, state_port, run_seed=run_seed, gps=config.gps,
                   dropout=config.dropout, profile=config.sensors.profile,
                   prefix=prefix, instance=instance)


def apply_motion_capture(builder, config: MocapConfig, state_port, *,
                         run_seed: int, prefix: str = "",
                         instance: int = 0) -> Block:
    """`add_motion_capture` with the fields of ``config``."""
    return add_motion_capture(builder, state_port, run_seed=run_seed,
                              mocap=config.mocap,
                              profile=config.sensors.profile, prefix=prefix,
                              instance=instance)


def add_gps(builder, state_port, *, run_seed: int,
            gps: GpsParams = GpsParams(),
            dropout: GpsDropoutParams | None = GpsDropoutParams(),
            profile: str = "thesis", prefix: str = "",
            instance: int = 0) -> Block:
    """The GPS chain of ch. 3.3.2: the receiver (synthetic urban-canyon
    error, or a CSV/NMEA replay when ``gps.path`` is set) and the outages
    (``dropout``; ``None`` keeps every fix).

    Signals: ``position_fix``, ``position_fix_valid`` (after the outages),
    ``gps_position`` (every fix), ``gps_error`` (the fix's error: for plots,
    never for an estimator), ``gps_hdop``, ``gps_satellites``,
    ``gps_reported_accuracy`` (fix quality), ``gps_glitch`` and
    ``gps_glitch_count`` (the injected glitches). ``params``: ``gps``, ``dropout`` and
    ``position_noise`` (the receiver's declared `GpsNoise`) and
    ``position_period`` [s].
    """
    gps = _prepared(gps, profile, run_seed, instance)
    block = Block()
    receiver = _add(builder, block, f"{prefix}gps", "gps", Gps(gps),
                    state_port)
    block.outputs.update(
        gps_position=receiver.GetOutputPort("position"),
        gps_error=receiver.GetOutputPort("error"),
        gps_hdop=receiver.GetOutputPort("hdop"),
        gps_satellites=receiver.GetOutputPort("satellites"),
        gps_reported_accuracy=receiver.GetOutputPort("reported_accuracy"),
        gps_glitch=receiver.GetOutputPort("glitch"),
        gps_glitch_count=receiver.GetOutputPort("glitch_count"))
    block.params.update(gps=gps, position_noise=receiver.noise,
                        position_period=gps.period)
    if dropout is None:
        dropout = GpsDropoutParams(period_s=0.0, random_rate_hz=0.0)
    dropout = seeded(dropout, run_seed, instance)
    drop = builder.AddNamedSystem(f"{prefix}gps_dropout", GpsDropout(dropout))
    builder.Connect(receiver.GetOutputPort("position"),
                    drop.GetInputPort("position"))
    block.systems["gps_dropout"] = drop
    block.outputs.update(position_fix=drop.GetOutputPort("position"),
                         position_fix_valid=drop.GetOutputPort("valid"))
    block.params["dropout"] = dropout
    return block


def add_motion_capture(builder, state_port, *, run_seed: int,
                       mocap: MocapParams = MocapParams(),
                       profile: str = "thesis", prefix: str = "",
                       instance: int = 0) -> Block:
    """The Optitrack stream of 2.3 as a position source: ``position_fix``,
    ``position_fix_valid`` and ``mocap_rpy`` (``profile``: `SensorsConfig`);
    ``params['position_noise']``
    says its error: the white noise and the latency (a filter fusing the
    fix as current sees the drone where it was one sample ago)."""
    mocap = _prepared(mocap, profile, run_seed, instance)
    block = Block()
    s = _add(builder, block, f"{prefix}mocap", "mocap", Mocap(mocap),
             state_port)
    block.outputs.update(position_fix=s.GetOutputPort("position"),
                         position_fix_valid=s.GetOutputPort("valid"),
                         mocap_rpy=s.GetOutputPort("rpy"))
    # the filters take a fix as of now: the stream's latency is an error
    # of speed x latency, sized at 1 m/s (the indoor flights' speeds)
    latency_error = mocap.latency_samples / mocap.rate_hz * 1.0
    std = (math.hypot(mocap.position_noise_std, latency_error),) * 3
    block.params.update(mocap=mocap, position_period=1.0 / mocap.rate_hz,
                        position_noise=GpsNoise(
                            total_std=std, white_std=std,
                            bias_std=(1e-4,) * 3, bias_tau_s=1e3))
    return block


def _add(builder, block: Block, name: str, role: str, system, state_port):
    system = builder.AddNamedSystem(name, system)
    builder.Connect(state_port, system.GetInputPort("state"))
    block.systems[role] = system
    return system
