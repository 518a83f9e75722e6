"""The vehicle blocks: ports by signal name, seeding by the rule, the
outdoor PD's loop closed on the truth or on the onboard view."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.blocks.sensors import InertialSensorsConfig
from uavlab.blocks.vehicles import (
    ArDroneConfig,
    OutdoorQuadrotorConfig,
    add_ardrone,
    add_outdoor_quadrotor,
    outdoor_sliding_mode,
)
from uavlab.blocks.wiring import Builder, CompositionError
from uavlab.config import ConfigError, load_config
from uavlab.systems.plants.wind import WindParams


def _hover(run_seed=0, sensors=None, config=OutdoorQuadrotorConfig()):
    b = Builder()
    x0 = np.zeros(12)
    x0[2] = 1.0
    v = add_outdoor_quadrotor(b, config, initial_state=x0,
                              run_seed=run_seed, sensors=sensors)
    hold = b.AddNamedSystem("hold", ConstantVectorSource(
        [0.0, 0.0, 0.0, 1.0, 0.0]))
    b.Connect(hold.get_output_port(), v.input("setpoint"))
    return b, v


def test_outdoor_quadrotor_ports_by_signal_name():
    b, v = _hover(sensors=InertialSensorsConfig())
    for name in ("state", "thrust_torque", "wind_force", "imu_rpy",
                 "imu_euler_rates", "optic_flow", "altitude"):
        assert name in v, name
    assert set(v.inputs) == {"setpoint", "attitude_state"}
    assert v["thrust_torque"].size() == 4 and v.input("setpoint").size() == 5
    with pytest.raises(KeyError, match="this vehicle takes setpoint"):
        v.input("command")


def test_the_wind_is_seeded_by_the_rule():
    seed = WindParams().seed
    assert _hover(0)[1].system("wind").params.seed == seed
    assert _hover(3)[1].system("wind").params.seed == 3000 + seed


def test_calm_air_leaves_the_force_input_free():
    _, v = _hover(config=OutdoorQuadrotorConfig(wind=None))
    assert "wind_force" not in v and "external_force" in v.inputs


@pytest.mark.parametrize("onboard", [False, True])
def test_the_pd_holds_hover_on_truth_or_on_the_onboard_view(onboard):
    b, v = _hover(sensors=InertialSensorsConfig())
    v.fly_on(b, v["state"] if onboard else None)
    assert ("onboard_state" in v.systems) == onboard
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(2.0)
    x = v.system("plant").GetOutputPort("state").Eval(
        v.system("plant").GetMyContextFromRoot(sim.get_context()))
    assert abs(x[2] - 1.0) < 0.1 and np.all(np.abs(x[3:5]) < 0.1)


def test_the_onboard_view_needs_the_imu():
    b, v = _hover(sensors=None)
    with pytest.raises(CompositionError, match="'imu_rpy'.*add_inertial"):
        v.fly_on(b, v["state"])


def test_ardrone_ports_and_sensor_instances():
    b = Builder()
    d = add_ardrone(b, ArDroneConfig(), initial_state=np.zeros(12),
                    run_seed=1, sensors=InertialSensorsConfig(),
                    name="ardrone_1", prefix="d1_", instance=1)
    assert {"state", "thrust_torque", "imu_rpy"} <= set(d.outputs)
    assert d.input("command").size() == 4
    assert d.system("imu").get_name() == "d1_imu"
    assert d.params["imu"].seed == 1100 + InertialSensorsConfig().imu.seed


def test_the_section_checks_its_field():
    with pytest.raises(ConfigError, match="plant_time_step"):
        load_config(OutdoorQuadrotorConfig, None, ["plant_time_step=0.5"])


def test_outdoor_sliding_mode_is_the_gps_fusion_default():
    from uavlab.scenarios.gps_fusion import GpsFusionConfig

    p = outdoor_sliding_mode()
    assert p.vertical == "external" and p.twisting.k2 == (3.0, 3.0, 3.0)
    assert GpsFusionConfig().controller == p


@pytest.mark.parametrize("scenario, fields", [
    ("gps_fusion", ("quadrotor", "attitude", "wind", "imu", "optic_flow",
                    "ultrasonic", "barometer", "gps")),
    ("takeoff_hover_land", ("quadrotor", "attitude", "flight_modes")),
    ("tracking", ("ardrone",)),
])
def test_one_name_from_the_yaml_key_to_the_system(scenario, fields):
    """A section's field that configures a system is that system's name
    (and the config's YAML key: the config derives from the section)."""
    import dataclasses
    import importlib

    module = importlib.import_module(f"uavlab.scenarios.{scenario}")
    config = module.SCENARIO.config_type()
    keys = {f.name for f in dataclasses.fields(config)}
    built = module.SCENARIO.build(config, None)
    names = {s.get_name() for s in built.diagram.GetSystems()}
    for name in fields:
        assert name in keys and name in names, name
