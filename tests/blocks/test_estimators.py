"""One estimator contract: every 12-state estimator, the same ports; the
registry of the estimator choice."""

import typing

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uavlab.blocks.block import Block
from uavlab.blocks.estimators import (
    ESTIMATORS as REGISTRY,
    EstimatorEntry,
    RigidBody,
    add_fusion_estimator,
    estimator_choice,
    estimator_names,
    make_fusion_estimator,
    register,
)
from uavlab.blocks.sensors import (
    add_gps,
    add_inertial_sensors,
    add_motion_capture,
)
from uavlab.systems.estimators.contract import contract_problems
from uavlab.systems.estimators.fusion_system import FusionParams
from uavlab.systems.estimators.particle_filter import ParticleFilterParams
from uavlab.systems.estimators.visual_ekf import VisualEkfSystem
from uavlab.systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant

BODY = RigidBody.of(QuadrotorParams())
X0 = np.array([0.0, 0.0, 2.0] + [0.0] * 9)


def _sensor_params():
    b = DiagramBuilder()
    plant = b.AddSystem(QuadrotorPlant(QuadrotorParams(), initial_state=X0))
    state = plant.GetOutputPort("state")
    return add_inertial_sensors(b, state, run_seed=0).merged(
        add_gps(b, state, run_seed=0)).params


def _estimators():
    params = _sensor_params()
    out = {kind: make_fusion_estimator(
        kind, body=BODY, sensor_params=params, fusion=FusionParams(),
        pf=ParticleFilterParams(), initial_state=X0, run_seed=0)
        for kind in estimator_names()}
    out["visual_ekf"] = VisualEkfSystem()
    return out


ESTIMATORS = _estimators()


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_every_estimator_keeps_the_contract(name):
    assert contract_problems(ESTIMATORS[name]) == []


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_state_std_and_valid_at_start(name):
    system = ESTIMATORS[name]
    ctx = system.CreateDefaultContext()
    std = system.GetOutputPort("state_std").Eval(ctx)
    assert system.GetOutputPort("valid").Eval(ctx)[0] == 1.0
    assert np.all(std[:3] > 0.0) and np.all(np.isfinite(std[:3]))
    assert np.all(std[6:9] > 0.0) and np.all(np.isfinite(std[6:9]))


def test_a_missing_required_signal_is_named():
    b = DiagramBuilder()
    plant = b.AddSystem(QuadrotorPlant(QuadrotorParams(), initial_state=X0))
    inertial = add_inertial_sensors(b, plant.GetOutputPort("state"),
                                    run_seed=0)
    gps_only_params = _sensor_params()
    no_fix = Block(outputs=dict(inertial.outputs), params=gps_only_params)
    with pytest.raises(ValueError, match="position_fix"):
        add_fusion_estimator(b, "ekf", no_fix, body=BODY, initial_state=X0,
                             run_seed=0)


def test_unknown_kind_lists_the_known_ones():
    with pytest.raises(ValueError, match="ekf"):
        make_fusion_estimator("kalman", body=BODY,
                              sensor_params=_sensor_params(),
                              fusion=FusionParams(),
                              pf=ParticleFilterParams(), initial_state=X0,
                              run_seed=0)


@pytest.mark.parametrize("kind", estimator_names())
def test_swapping_the_estimator_is_one_word(kind):
    """The same wiring runs every fusion estimator on a hovering plant."""
    b = DiagramBuilder()
    hover = QuadrotorParams()
    plant = b.AddSystem(QuadrotorPlant(hover, initial_state=X0))
    from pydrake.systems.primitives import ConstantVectorSource
    thrust = b.AddSystem(ConstantVectorSource(
        [hover.mass * hover.gravity, 0.0, 0.0, 0.0]))
    b.Connect(thrust.get_output_port(), plant.GetInputPort("thrust_torque"))
    state = plant.GetOutputPort("state")
    sensors = add_inertial_sensors(b, state, run_seed=0).merged(
        add_motion_capture(b, state, run_seed=0))
    sensors.outputs["thrust_torque"] = thrust.get_output_port()
    est = add_fusion_estimator(b, kind, sensors, body=BODY, initial_state=X0,
                               run_seed=0)
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(2.0)
    port = est["estimated_state"]
    x = port.Eval(port.get_system().GetMyContextFromRoot(sim.get_context()))
    assert np.linalg.norm(x[:3] - X0[:3]) < 0.05


@pytest.mark.parametrize("kind", estimator_names())
def test_a_registry_entry_says_what_its_system_has(kind):
    """The entry's class, inputs and provided outputs are the system's."""
    entry, system = REGISTRY[kind], ESTIMATORS[kind]
    assert isinstance(system, entry.system)
    assert entry.inputs and all(system.HasInputPort(n) for n in entry.inputs)
    assert all(system.HasOutputPort(n) for n in entry.provides)
    assert all(n in _sensor_params() for n in entry.needs)
    if entry.section is not None:
        assert isinstance(getattr(system, entry.section, None)
                          or getattr(system, "bias_params", None),
                          entry.params)


def test_every_scenario_taking_an_estimator_accepts_every_registered_one():
    from uavlab.scenarios.collision_free import CollisionFreeConfig
    from uavlab.scenarios.gps_fusion import GpsFusionConfig
    from uavlab.scenarios.payload_transport import PayloadTransportConfig
    from uavlab.scenarios.tracking import TrackingConfig

    for config in (GpsFusionConfig, TrackingConfig, CollisionFreeConfig,
                   PayloadTransportConfig):
        allowed = typing.get_args(
            typing.get_type_hints(config)["estimator"])
        assert set(estimator_names()) <= set(allowed), config
        assert "truth" in allowed


def test_a_new_estimator_is_one_class_and_one_entry():
    """Registered (as BUILD.md shows), it is a config choice and flies in a
    diagram."""
    from uavlab.blocks.estimators import measurement_noise
    from uavlab.diagrams.tracking import TrackingDiagramConfig, build_tracking
    from uavlab.systems.estimators.ekf import ExtendedKalmanFilter
    from uavlab.systems.estimators.fusion_model import FusionModel
    from uavlab.systems.references import ReferenceConfig

    class GpsTrustingEkf(ExtendedKalmanFilter):
        """The EKF taking the position source's white noise as its std."""

    def make(r):
        pos = r.sensor_params["position_noise"]
        return GpsTrustingEkf(
            model=FusionModel(*r.args()),
            noise=measurement_noise(r.sensor_params, pos.white_std),
            params=r.fusion, initial_state=r.initial_state)

    register("trusting_ekf", EstimatorEntry("trusting EKF", "tab:pink",
                                            GpsTrustingEkf, make))
    try:
        assert "trusting_ekf" in typing.get_args(estimator_choice("truth"))
        h = build_tracking(TrackingDiagramConfig(
            reference=ReferenceConfig(shape="hold"),
            estimator="trusting_ekf"))
        assert isinstance(h.estimator.system("estimator"), GpsTrustingEkf)
        for taken in ("trusting_ekf", "truth", "bad name"):
            with pytest.raises(ValueError, match="taken"):
                register(taken, REGISTRY["trusting_ekf"])
    finally:
        del REGISTRY["trusting_ekf"]


def test_an_unknown_estimator_in_a_config_lists_the_registered_ones():
    from uavlab.scenarios.tracking import TrackingConfig
    from uavlab.config import ConfigError, load_config

    with pytest.raises(ConfigError) as e:
        load_config(TrackingConfig, None, ["estimator=kalman"])
    assert e.value.field == "estimator"
    assert "|".join(("truth",) + estimator_names()) in str(e.value)


def test_no_position_source_is_one_line_naming_it():
    b = DiagramBuilder()
    plant = b.AddSystem(QuadrotorPlant(QuadrotorParams(), initial_state=X0))
    inertial = add_inertial_sensors(b, plant.GetOutputPort("state"),
                                    run_seed=0)
    with pytest.raises(ValueError, match="position_noise") as e:
        add_fusion_estimator(b, "ekf", inertial, body=BODY,
                             initial_state=X0, run_seed=0)
    assert "\n" not in str(e.value)
