"""The sensor blocks: contract signal names, sizes, seeding."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.blocks.sensors import (
    add_gps,
    add_inertial_sensors,
    add_motion_capture,
)
from uavlab.systems.estimators.contract import INPUTS
from uavlab.systems.sensors.altimeter import BarometerParams

STATE = np.array([1.0, 2.0, 1.5, 0, 0, 0.3, 0.2, 0, 0, 0, 0, 0])


def _build(seed, **kw):
    b = DiagramBuilder()
    state = b.AddSystem(ConstantVectorSource(STATE)).get_output_port()
    inertial = add_inertial_sensors(b, state, run_seed=seed,
                                    barometer=BarometerParams(), **kw)
    gps = add_gps(b, state, run_seed=seed)
    mocap = add_motion_capture(b, state, run_seed=seed, prefix="room_")
    return b, inertial, gps, mocap


def test_signals_use_the_contract_names_and_sizes():
    _, inertial, gps, mocap = _build(0)
    for block in (inertial, gps, mocap):
        for name, port in block.outputs.items():
            if name in INPUTS:
                assert port.size() == INPUTS[name], name
    assert {"imu_rpy", "imu_euler_rates", "imu_acceleration", "optic_flow",
            "altitude", "altitude_valid", "barometer"} <= set(inertial.outputs)
    assert {"position_fix", "position_fix_valid"} <= set(gps.outputs)
    assert {"position_fix", "position_fix_valid"} <= set(mocap.outputs)
    assert gps.params["position_noise"].total_std[0] > 1.0  # metres
    assert mocap.params["position_noise"].total_std[0] < 0.01


def test_a_left_out_sensor_gives_no_signal():
    _, inertial, _, _ = _build(0, optic_flow=None)
    assert "optic_flow" not in inertial
    assert "optic_flow" not in inertial.systems


def _samples(seed):
    b, inertial, gps, _ = _build(seed)
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(1.0)
    ctx = sim.get_context()
    out = []
    for block, name in ((inertial, "imu_rpy"), (inertial, "optic_flow"),
                        (inertial, "altitude"), (gps, "gps_position")):
        port = block[name]
        out.append(np.array(port.Eval(
            port.get_system().GetMyContextFromRoot(ctx))))
    return out


def test_same_seed_same_noise_other_seed_other_noise():
    a, a2, b = _samples(1), _samples(1), _samples(2)
    for x, y in zip(a, a2):
        np.testing.assert_array_equal(x, y)
    # the ultrasonic range is quantised (1 in): one sample may coincide
    for i in (0, 1, 3):
        assert not np.array_equal(a[i], b[i])
