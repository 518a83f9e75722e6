"""The 12-state estimators of ch. 3, registered once and wired by signal name.

`ESTIMATORS` is the one registry of the estimator choice (the ``estimator``
key of every scenario that closes a loop on one): name -> `EstimatorEntry`
(its system class, its own tuning dataclass and config section, the factory
that makes it from the sensors' declarations, the inputs it needs and the
feedback it provides). Every built-in scenario and bench reads the choice
from here: ``estimator_choice("truth")`` is the config field's type (the
registered names and the scenario's own sources; the config's one-line
error lists them), `add_fusion_estimator` adds one to a builder.

``add_fusion_estimator(builder, "pf", sources, ...)`` adds the EKF
(3.5)-(3.15), the GPS-bias EKF or the bootstrap particle filter (3.16)-(3.23)
and connects every contract input (:mod:`uavlab.systems.estimators.contract`) that
``sources`` provides: the inertial block, a position source (the GPS chain,
motion capture or the visual chain) and the plant's ``thrust_torque``. The
measurement noise comes from the sensors' own declarations (the ``params``
of the blocks that made the sources), so an estimator never assumes a noise
the sensor does not have.

A new estimator is one class (keeping the contract) and one `register`
call (see BUILD.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from uavlab.systems.estimators.bias_ekf import (
    BiasEkfParams,
    BiasExtendedKalmanFilter,
    bias_model,
)
from uavlab.systems.estimators.contract import OUTPUTS, connect_inputs
from uavlab.systems.estimators.ekf import ExtendedKalmanFilter
from uavlab.systems.estimators.fusion_model import FusionModel, MeasurementNoise
from uavlab.systems.estimators.fusion_system import (
    READINGS_OPTIONAL,
    SENSOR_READINGS,
    FusionParams,
)
from uavlab.systems.estimators.particle_filter import (
    ParticleFilter,
    ParticleFilterParams,
)

from uavlab.blocks.block import Block
from uavlab.blocks.seeding import seeded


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


@dataclass(frozen=True)
class EstimatorRequest:
    """What a factory gets: the airframe, the sensors' declarations
    (``sensor_params``: a block's ``params``, see `measurement_noise`), the
    tuning sections (``fusion`` shared by all; ``pf``, ``bias_ekf`` the
    estimators' own), the initial state (plant order) and the seeding
    (``run_seed``, ``instance``: `uavlab.blocks.seeding`)."""

    body: RigidBody
    sensor_params: dict
    initial_state: object
    run_seed: int = 0
    instance: int = 0
    fusion: FusionParams = FusionParams()
    pf: ParticleFilterParams = ParticleFilterParams()
    bias_ekf: BiasEkfParams = BiasEkfParams()

    def args(self):
        """The (3.13) model's arguments: mass, g, inertia, filter period."""
        b = self.body
        return (b.mass, b.gravity, b.inertia, self.fusion.period)


@dataclass(frozen=True)
class EstimatorEntry:
    """One registered estimator.

    label, color: its name and (matplotlib) colour in plots and on the
        live page.
    system: its class (keeps the contract; its ``REQUIRED_INPUTS`` are the
        inputs it needs).
    make: the factory, `EstimatorRequest` -> the system (not yet added).
    section: the config section of its own tuning beside ``fusion``
        (``pf``, ``bias_ekf``; None: ``fusion`` alone), of type ``params``.
    needs: the sensor declarations (block ``params`` keys) it reads.
    provides: its outputs: the contract's three, ``covariance`` and its
        own (``nis``, ``gps_bias``, ...).
    """

    label: str
    color: str
    system: type
    make: Callable[[EstimatorRequest], object]
    section: str | None = None
    params: type = FusionParams
    needs: tuple[str, ...] = ("imu", "optic_flow", "ultrasonic",
                              "position_noise")
    provides: tuple[str, ...] = tuple(OUTPUTS) + ("covariance", "nis")

    @property
    def inputs(self) -> tuple[str, ...]:
        """The contract inputs it cannot run without."""
        return tuple(getattr(self.system, "REQUIRED_INPUTS", ()))


ESTIMATORS: dict[str, EstimatorEntry] = {}
# what scenarios feed back without a registered estimator
RESERVED = ("truth", "slam", "visual_ekf")


def register(name: str, entry: EstimatorEntry) -> EstimatorEntry:
    """Adds ``entry`` to `ESTIMATORS` as ``name`` (ValueError when taken,
    `RESERVED` or not an identifier: it names a config value, a system
    and a log group)."""
    if name in ESTIMATORS or name in RESERVED or not name.isidentifier():
        raise ValueError(f"estimator name {name!r} is taken, reserved or "
                         f"not an identifier")
    ESTIMATORS[name] = entry
    return entry


def estimator_names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(ESTIMATORS)


def estimator_choice(*sources: str):
    """The type of a config's ``estimator`` field: ``sources`` (what the
    scenario feeds back without a registered estimator, e.g. ``truth``,
    ``slam``) and every name registered when it is called."""
    return Literal[tuple(sources) + estimator_names()]


def check_estimator(name: str, *sources: str, field: str = "estimator"):
    """ValueError naming ``field`` and the allowed values unless ``name``
    is a registered estimator or one of ``sources``."""
    allowed = tuple(sources) + estimator_names()
    if name not in allowed:
        raise ValueError(f"{field} must be one of {'|'.join(allowed)}, "
                         f"got {name!r}")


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


# --- the registered estimators ----------------------------------------------


def _ekf(r: EstimatorRequest):
    """(3.5)-(3.15); the position source as white noise (its total std)."""
    pos = r.sensor_params["position_noise"]
    return ExtendedKalmanFilter(
        model=FusionModel(*r.args()),
        noise=measurement_noise(r.sensor_params, pos.total_std),
        params=r.fusion, initial_state=r.initial_state)


def _bias_ekf(r: EstimatorRequest):
    """The EKF with the source's bias as Gauss-Markov states."""
    pos = r.sensor_params["position_noise"]
    return BiasExtendedKalmanFilter(
        model=bias_model(*r.args(), pos),
        noise=measurement_noise(r.sensor_params, pos.white_std), gps=pos,
        params=r.fusion, bias_params=r.bias_ekf,
        initial_state=r.initial_state)


def _pf(r: EstimatorRequest):
    """(3.16)-(3.23) with a spread it keeps."""
    pos = r.sensor_params["position_noise"]
    return ParticleFilter(
        model=FusionModel(*r.args()),
        noise=measurement_noise(r.sensor_params, pos.total_std),
        params=r.fusion, pf=seeded(r.pf, r.run_seed, r.instance),
        initial_state=r.initial_state)


def _pf_bias(r: EstimatorRequest):
    """The PF with the source's bias Rao-Blackwellised
    (`ParticleFilterParams.gps_bias`), its own stream: pf's id + 50."""
    pos = r.sensor_params["position_noise"]
    pf = dataclasses.replace(r.pf, gps_bias=True, seed=(r.pf.seed + 50) % 100)
    return ParticleFilter(
        model=FusionModel(*r.args()),
        noise=measurement_noise(r.sensor_params, pos.white_std),
        params=r.fusion, gps=pos, initial_state=r.initial_state,
        pf=seeded(pf, r.run_seed, r.instance))


register("ekf", EstimatorEntry("EKF", "tab:red", ExtendedKalmanFilter, _ekf))
register("bias_ekf", EstimatorEntry(
    "bias EKF", "tab:purple", BiasExtendedKalmanFilter, _bias_ekf, section="bias_ekf",
    params=BiasEkfParams,
    provides=EstimatorEntry.provides + ("gps_bias",)))
register("pf", EstimatorEntry(
    "PF", "tab:green", ParticleFilter, _pf, section="pf", params=ParticleFilterParams,
    provides=EstimatorEntry.provides + ("effective_sample_size",)))
register("pf_bias", EstimatorEntry(
    "bias PF", "tab:brown", ParticleFilter, _pf_bias, section="pf",
    params=ParticleFilterParams,
    provides=EstimatorEntry.provides + ("effective_sample_size",)))


def make_fusion_estimator(kind: str, *, body: RigidBody, sensor_params: dict,
                          fusion: FusionParams = FusionParams(),
                          pf: ParticleFilterParams = ParticleFilterParams(),
                          initial_state, run_seed: int = 0, instance: int = 0,
                          bias_ekf: BiasEkfParams = BiasEkfParams()):
    """The system of registered estimator ``kind`` (see `ESTIMATORS`);
    ``fusion``, ``pf``, ``bias_ekf``: the tuning sections
    (`EstimatorRequest`)."""
    check_estimator(kind)
    missing = [k for k in ESTIMATORS[kind].needs if k not in sensor_params]
    if missing:
        raise ValueError(
            f"estimator {kind} needs the sensor declaration(s) "
            f"{', '.join(missing)} (a position source: add_gps, "
            f"add_motion_capture or the visual chain); the sensors declare "
            f"{', '.join(sorted(sensor_params)) or 'nothing'}")
    return ESTIMATORS[kind].make(EstimatorRequest(
        body=body, sensor_params=sensor_params, initial_state=initial_state,
        run_seed=run_seed, instance=instance, fusion=fusion, pf=pf,
        bias_ekf=bias_ekf))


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
    """Adds registered estimator ``kind`` named ``name`` (default:
    ``kind``) and wires it to ``sources`` (a `Block`, e.g.
    ``inertial.merged(gps)`` plus ``thrust_torque``).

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
