import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

import uavlab.systems.controllers.haptic as dut
from uavlab.config import ConfigError

PARAMS = dut.HapticTeleopParams()


def _controller(params=PARAMS, handle=(0, 0, 0), distance=10.0, valid=1.0):
    controller = dut.HapticTeleoperation(params)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("handle_position").FixValue(context, list(handle))
    controller.GetInputPort("distance").FixValue(context, [distance])
    controller.GetInputPort("valid").FixValue(context, [valid])
    return controller, context


def test_ports():
    controller = dut.HapticTeleoperation()
    for name, size in (("handle_position", 3), ("distance", 1),
                       ("valid", 1)):
        assert controller.GetInputPort(name).size() == size
    for name, size in (("command", 4), ("force_command", 3),
                       ("repulsive_force", 1)):
        assert controller.GetOutputPort(name).size() == size


def test_mapping_signs_and_gains_of_4_26():
    # Pushing forward pitches nose down (+θ accelerates toward +x with
    # R = Rz Ry Rx); pushing left rolls so as to move toward +y (-φ);
    # lifting climbs.
    phi, theta, zdot = dut.teleop_command([0.01, 0.0, 0.0], PARAMS)
    assert theta == pytest.approx(14.3 * 0.01)  # rad per metre of travel
    assert phi == 0.0 and zdot == 0.0
    phi, theta, zdot = dut.teleop_command([0.0, 0.01, 0.0], PARAMS)
    assert phi == pytest.approx(-12.7 * 0.01)
    phi, theta, zdot = dut.teleop_command([0.0, 0.0, -0.02], PARAMS)
    assert zdot == pytest.approx(-18.2 * 0.02)
    # Centred: hover. The offsets move the centre.
    assert dut.teleop_command([0.0, 0.0, 0.0], PARAMS) == (0.0, 0.0, 0.0)
    shifted = dut.HapticTeleopParams(offset=(0.01, 0.0, 0.0))
    assert dut.teleop_command([0.01, 0.0, 0.0], shifted)[1] == 0.0
    # Past 1.5 cm the tilt is clipped to the drone's limit, as is the climb.
    assert dut.teleop_command([0.05, -0.05, 0.05], PARAMS) == (
        PARAMS.max_tilt, PARAMS.max_tilt, PARAMS.max_climb_rate)


def test_repulsive_force_is_zero_beyond_ds_and_grows_toward_the_wall():
    d_s = PARAMS.safe_distance
    for d in (d_s, d_s + 0.01, 2 * d_s, math.inf):
        assert dut.repulsive_force(d, PARAMS.h_rep, d_s) == 0.0
    grid = np.linspace(d_s - 1e-3, 0.1, 200)
    forces = [dut.repulsive_force(d, PARAMS.h_rep, d_s) for d in grid]
    assert forces[0] > 0.0
    assert np.all(np.diff(forces) > 0.0)  # strictly growing as d shrinks
    # (4.27) at one point: h_rep (1/d - 1/d_s) / d^2.
    assert dut.repulsive_force(1.0, 2.0, 5.0) == pytest.approx(1.6)


def test_feedback_force_pd_and_repulsion_of_4_27():
    f, rep = dut.feedback_force([0.01, -0.02, 0.03], [0.1, 0.0, -0.2],
                                None, PARAMS)
    assert rep == 0.0
    assert f == pytest.approx([-100 * 0.01 - 5 * 0.1, 100 * 0.02,
                               -100 * 0.03 + 5 * 0.2])
    f_near, rep = dut.feedback_force([0, 0, 0], [0, 0, 0], 0.8, PARAMS)
    assert rep > 0 and f_near[0] == pytest.approx(-rep)  # pushes back (-x)
    assert f_near[1] == 0.0 and f_near[2] == 0.0
    off = dut.HapticTeleopParams(repulsion=False)
    assert dut.feedback_force([0, 0, 0], [0, 0, 0], 0.8, off)[1] == 0.0
    # Finite at and past the wall (d clipped to min_distance).
    f_wall, _ = dut.feedback_force([0, 0, 0], [0, 0, 0], -0.3, PARAMS)
    assert math.isfinite(f_wall[0]) and f_wall[0] < -1000.0


def test_system_outputs_command_and_force_at_its_rate():
    controller, context = _controller(handle=(0.02, 0.0, 0.0), distance=0.8)
    assert np.all(controller.GetOutputPort("command").Eval(context) == 0.0)
    Simulator(controller, context).AdvanceTo(0.05)
    command = controller.GetOutputPort("command").Eval(context)
    expected = dut.teleop_command([0.02, 0.0, 0.0], PARAMS)
    assert command[:3] == pytest.approx(expected)
    assert command[3] == 0.0
    force = controller.GetOutputPort("force_command").Eval(context)
    rep = controller.GetOutputPort("repulsive_force").Eval(context)[0]
    assert rep == pytest.approx(dut.repulsive_force(0.8, 2.0, 5.0))
    assert force[0] == pytest.approx(-100 * 0.02 - rep)  # handle at rest


def test_velocity_from_successive_readings_damps():
    controller, context = _controller(handle=(0.0, 0.0, 0.0))
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.005)
    controller.GetInputPort("handle_position").FixValue(context,
                                                        [0.0, 0.0, 0.001])
    simulator.AdvanceTo(0.015)  # one tick later: v = 0.001 m / 0.01 s
    force = controller.GetOutputPort("force_command").Eval(context)
    assert force[2] == pytest.approx(-100 * 0.001 - 5.0 * 0.1)


def test_invalid_distance_is_held_then_dropped_and_nan_ignored():
    controller, context = _controller(distance=0.8, valid=1.0)
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.05)
    rep_valid = controller.GetOutputPort("repulsive_force").Eval(context)[0]
    assert rep_valid > 0
    controller.GetInputPort("distance").FixValue(context, [math.nan])
    simulator.AdvanceTo(0.3)  # NaN: ignored, the last valid d is held
    assert controller.GetOutputPort("repulsive_force").Eval(context)[0] \
        == pytest.approx(rep_valid)
    controller.GetInputPort("distance").FixValue(context, [0.4])
    controller.GetInputPort("valid").FixValue(context, [0.0])
    simulator.AdvanceTo(0.5)  # invalid: still the held value
    assert controller.GetOutputPort("repulsive_force").Eval(context)[0] \
        == pytest.approx(rep_valid)
    simulator.AdvanceTo(0.7)  # older than distance_hold: no obstacle
    assert controller.GetOutputPort("repulsive_force").Eval(context)[0] == 0


def test_bad_parameters_are_named():
    with pytest.raises(ConfigError, match="k_pitch"):
        dut.HapticTeleopParams(k_pitch=-1.0)
    with pytest.raises(ConfigError, match=r"k_d\[1\]"):
        dut.HapticTeleopParams(k_d=(1.0, math.nan, 1.0))
    with pytest.raises(ConfigError, match="min_distance"):
        dut.HapticTeleopParams(min_distance=6.0)


@pytest.mark.parametrize("handle, axis, sign", [
    ((0.01, 0.0, 0.0), 0, 1.0),  # push forward: flies forward (+x)
    ((-0.01, 0.0, 0.0), 0, -1.0),
    ((0.0, 0.01, 0.0), 1, 1.0),  # push left: flies left (+y)
    ((0.0, 0.0, 0.01), 2, 1.0),  # lift: climbs
])
def test_pushing_the_handle_flies_the_ardrone_that_way(handle, axis, sign):
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from uavlab.systems.plants.ardrone import ArDrone

    builder = DiagramBuilder()
    start = [0.0] * 12
    start[2] = 1.0
    plant = builder.AddSystem(ArDrone(initial_state=start))
    controller = builder.AddSystem(dut.HapticTeleoperation())
    source = builder.AddSystem(ConstantVectorSource(list(handle)))
    nothing = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(source.get_output_port(),
                    controller.GetInputPort("handle_position"))
    builder.Connect(nothing.get_output_port(),
                    controller.GetInputPort("distance"))
    builder.Connect(nothing.get_output_port(),
                    controller.GetInputPort("valid"))
    builder.Connect(controller.GetOutputPort("command"),
                    plant.GetInputPort("command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.5)
    state = plant.GetOutputPort("state").Eval(
        plant.GetMyContextFromRoot(simulator.get_context()))
    moved = np.array(state[0:3]) - np.array(start[0:3])
    assert sign * moved[axis] > 0.1
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(moved[others]) < 0.02 * abs(moved[axis]) + 1e-3)
