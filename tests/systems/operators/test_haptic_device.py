import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

import uavlab.systems.operators.haptic_device as dut
from uavlab.config import ConfigError


def _device_with_inputs(params=dut.FalconParams(), command=(0, 0, 0),
                        hand=(0, 0, 0)):
    device = dut.NovintFalcon(params)
    context = device.CreateDefaultContext()
    device.GetInputPort("force_command").FixValue(context, list(command))
    device.GetInputPort("hand_force").FixValue(context, list(hand))
    return device, context


def test_ports():
    device = dut.NovintFalcon()
    assert device.GetInputPort("force_command").size() == 3
    assert device.GetInputPort("hand_force").size() == 3
    assert device.GetOutputPort("position").size() == 3
    assert device.GetOutputPort("handle_state").size() == 6
    assert device.GetOutputPort("force").size() == 3


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_end_stops_hold_the_handle_inside_the_workspace(axis, sign):
    hand = [0.0, 0.0, 0.0]
    hand[axis] = 20.0 * sign  # a hard push, far above what the motors give
    device, context = _device_with_inputs(hand=hand)
    simulator = Simulator(device, context)
    simulator.AdvanceTo(0.5)
    state = device.GetOutputPort("handle_state").Eval(context)
    half = device.params.half_width
    assert half == pytest.approx(0.05)  # the 10 cm workspace of 2.2.3
    assert state[axis] == pytest.approx(sign * half, abs=1e-12)
    assert state[3 + axis] == 0.0  # stopped at the end stop
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(state[others]) < 1e-12)
    # Pulled back gently, the handle leaves the end stop again.
    device.GetInputPort("hand_force").FixValue(
        context, [-0.05 * h for h in hand])
    simulator.AdvanceTo(0.55)
    back = device.GetOutputPort("handle_state").Eval(context)[axis]
    assert -half < sign * back < half - 1e-3


def test_motor_force_saturates_at_8_9_newton_keeping_direction():
    assert dut.saturate_force([3.0, 4.0, 0.0], 8.9) == [3.0, 4.0, 0.0]
    f = dut.saturate_force([30.0, -40.0, 0.0], 8.9)
    assert math.hypot(*f) == pytest.approx(8.9)
    assert f[0] / f[1] == pytest.approx(30.0 / -40.0)
    device, context = _device_with_inputs(command=(100.0, 0.0, -100.0))
    Simulator(device, context).AdvanceTo(0.01)
    applied = device.GetOutputPort("force").Eval(context)
    assert np.linalg.norm(applied) == pytest.approx(8.9)
    assert applied[0] == pytest.approx(-applied[2])


def test_free_handle_moves_as_a_damped_mass():
    params = dut.FalconParams(mass=0.2, damping=0.0)
    device, context = _device_with_inputs(params, command=(0.4, 0.0, 0.0))
    Simulator(device, context).AdvanceTo(0.2)
    x = device.GetOutputPort("handle_state").Eval(context)[0]
    # x = F t^2 / (2 m) = 0.4 * 0.04 / 0.4 = 0.04 m; Euler at 1 kHz.
    assert x == pytest.approx(0.04, rel=0.01)
    # With friction the same push covers less ground.
    damped = dut.FalconParams(mass=0.2, damping=2.0)
    device, context = _device_with_inputs(damped, command=(0.4, 0.0, 0.0))
    Simulator(device, context).AdvanceTo(0.2)
    assert device.GetOutputPort("handle_state").Eval(context)[0] < 0.035


def test_position_reading_has_the_encoder_resolution():
    params = dut.FalconParams(initial_position=(0.012345, -0.0301, 0.0))
    device, context = _device_with_inputs(params)
    reading = device.GetOutputPort("position").Eval(context)
    count = 0.0254 / 400.0
    assert params.resolution == pytest.approx(count)
    counts = reading / count
    assert np.allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(reading - params.initial_position) <= count / 2)
    assert reading[0] != params.initial_position[0]  # really quantised


def test_bad_parameters_and_inputs_are_rejected():
    with pytest.raises(ConfigError, match="max_force"):
        dut.FalconParams(max_force=0.0)
    with pytest.raises(ConfigError, match="initial_position"):
        dut.FalconParams(initial_position=(0.2, 0.0, 0.0))
    device, context = _device_with_inputs(command=(math.nan, 0.0, 0.0))
    with pytest.raises(Exception, match="non-finite"):
        Simulator(device, context).AdvanceTo(0.01)
