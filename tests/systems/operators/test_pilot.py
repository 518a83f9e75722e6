import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import uavlab.systems.operators.pilot as dut
from uavlab.config import ConfigError
from uavlab.systems.controllers.haptic import HapticTeleoperation
from uavlab.systems.operators.haptic_device import FalconParams, NovintFalcon

HOLD = (dut.IntentSegment(0.0, (0.0, 0.0, 1.0), 0.5),)
# the thesis's scripted pilot, without the seeded variability
STEADY = dict(reaction_delay_std=0.0, intent_timing_std=0.0,
              tremor_amplitude=0.0)


def _pilot(params, drone_state=None, handle_state=(0,) * 6):
    pilot = dut.HumanOperator(params)
    context = pilot.CreateDefaultContext()
    if drone_state is None:
        drone_state = [0.0] * 12
        drone_state[2] = 1.0
    pilot.GetInputPort("drone_state").FixValue(context, list(drone_state))
    pilot.GetInputPort("handle_state").FixValue(context, list(handle_state))
    return pilot, context


def test_ports():
    pilot = dut.HumanOperator()
    assert pilot.GetInputPort("drone_state").size() == 12
    assert pilot.GetInputPort("handle_state").size() == 6
    assert pilot.GetOutputPort("hand_force").size() == 3
    assert pilot.GetOutputPort("intent").size() == 10


def _handle_loop(pilot_params, initial_handle, duration):
    """Falcon + haptic node (no wall) + pilot watching a drone at rest."""
    builder = DiagramBuilder()
    device = builder.AddSystem(
        NovintFalcon(FalconParams(initial_position=initial_handle)))
    controller = builder.AddSystem(HapticTeleoperation())
    pilot = builder.AddSystem(dut.HumanOperator(pilot_params))
    drone = [0.0] * 12
    drone[2] = 1.0
    source = builder.AddSystem(ConstantVectorSource(drone))
    far = builder.AddSystem(ConstantVectorSource([0.0]))  # valid = 0
    builder.Connect(source.get_output_port(),
                    pilot.GetInputPort("drone_state"))
    builder.Connect(far.get_output_port(), controller.GetInputPort("valid"))
    builder.Connect(far.get_output_port(),
                    controller.GetInputPort("distance"))
    builder.Connect(device.GetOutputPort("position"),
                    controller.GetInputPort("handle_position"))
    builder.Connect(controller.GetOutputPort("force_command"),
                    device.GetInputPort("force_command"))
    builder.Connect(device.GetOutputPort("handle_state"),
                    pilot.GetInputPort("handle_state"))
    builder.Connect(pilot.GetOutputPort("hand_force"),
                    device.GetInputPort("hand_force"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = device.GetMyContextFromRoot(simulator.get_context())
    return device.GetOutputPort("handle_state").Eval(context)


def test_zero_stiffness_pilot_lets_the_pd_centre_the_handle():
    limp = dut.PilotParams(intent=HOLD, arm_stiffness=0.0)
    start = (0.04, -0.03, 0.02)
    state = _handle_loop(limp, start, 2.0)
    assert np.all(np.abs(state[0:3]) < 1e-3)  # centred by (4.27)'s PD
    assert np.all(np.abs(state[3:6]) < 1e-2)


def test_a_stiff_grip_holds_the_handle_where_the_hand_wants_it():
    # The pilot wants to fly on (goal ahead): with a grip the PD alone no
    # longer decides where the handle is.
    ahead = (dut.IntentSegment(0.0, (5.0, 0.0, 1.0), 0.5),)
    stiff = dut.PilotParams(intent=ahead, arm_stiffness=50.0)
    state = _handle_loop(stiff, (0.0, 0.0, 0.0), 2.0)
    # Quasi-static balance K (p_hand - x) = k_p x with p_hand from the
    # velocity loop (drone at rest): x = K p_hand / (K + k_p).
    seen = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    point, _, _ = dut.intended_hand_point(seen, ahead[0], [0, 0, 0], stiff,
                                          0.01)
    assert point[0] > 0
    assert state[0] == pytest.approx(50.0 * point[0] / 150.0, rel=0.05)


def test_hand_point_pushes_toward_the_goal_and_brakes_when_too_fast():
    params = dut.PilotParams()
    goal = dut.IntentSegment(0.0, (3.0, 0.0, 1.0), 0.5)
    at_rest = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    point, v_d, _ = dut.intended_hand_point(at_rest, goal, [0, 0, 0],
                                            params, 0.01)
    assert v_d == pytest.approx([0.5, 0.0, 0.0])  # limited to the speed
    assert point[0] > 0 and point[1] == 0 and point[2] == 0
    too_fast = [0.0, 0.0, 1.0, 2.0, 0.0, 0.0]
    point, _, _ = dut.intended_hand_point(too_fast, goal, [0, 0, 0], params,
                                          0.01)
    assert point[0] < 0
    # Near the goal the wanted velocity shrinks with the error.
    near = [2.9, 0.0, 1.0, 0.0, 0.0, 0.0]
    _, v_d, _ = dut.intended_hand_point(near, goal, [0, 0, 0], params, 0.01)
    assert v_d[0] == pytest.approx(0.1)
    # Never beyond reach.
    wild = dut.PilotParams(velocity_gain=(10.0, 10.0, 10.0))
    point, _, _ = dut.intended_hand_point(at_rest, goal, [0, 0, 0], wild,
                                          0.01)
    assert point[0] == wild.reach


def test_arm_force_is_a_spring_and_damper():
    f = dut.arm_force([0.02, 0.0, 0.0], [0.01, 0.01, 0.0], [0.0, 0.1, 0.0],
                      50.0, 3.0)
    assert f == pytest.approx([0.5, -0.5 - 0.3, 0.0])
    pilot, context = _pilot(dut.PilotParams(intent=HOLD, **STEADY),
                            handle_state=(0.01, 0, 0, 0, 0, 0))
    # Hand point still at the centre: the hand pulls the handle back.
    assert pilot.GetOutputPort("hand_force").Eval(context)[0] == \
        pytest.approx(-0.5)


def test_pilot_sees_the_drone_with_the_reaction_delay():
    segment = (dut.IntentSegment(0.0, (0.0, 0.0, 1.0), 1.0),)
    params = dut.PilotParams(intent=segment, reaction_delay=0.2, **STEADY)
    pilot, context = _pilot(params)
    simulator = Simulator(pilot, context)
    simulator.AdvanceTo(0.5)
    moved = [0.0] * 12
    moved[0], moved[2] = -0.5, 1.0  # the drone jumps 0.5 m back at t = 0.5
    pilot.GetInputPort("drone_state").FixValue(context, moved)
    simulator.AdvanceTo(0.5 + 0.2 - 0.015)
    assert pilot.GetOutputPort("intent").Eval(context)[4] == 0.0
    simulator.AdvanceTo(0.5 + 0.2 + 0.015)
    assert pilot.GetOutputPort("intent").Eval(context)[4] == \
        pytest.approx(0.5)


def test_intent_segments_follow_the_clock():
    intent = dut.DEFAULT_INTENT
    assert dut.active_segment(intent, 0.0) == 0
    assert dut.active_segment(intent, intent[3].start + 0.01) == 3
    assert dut.active_segment(intent, 1e3) == len(intent) - 1
    pilot, context = _pilot(dut.PilotParams(**STEADY))
    simulator = Simulator(pilot, context)
    simulator.AdvanceTo(intent[1].start + 0.05)
    out = pilot.GetOutputPort("intent").Eval(context)
    assert out[0] == 1
    assert list(out[1:4]) == list(intent[1].target)


def test_bad_intent_and_inputs_are_rejected():
    with pytest.raises(ConfigError, match="intent"):
        dut.PilotParams(intent=(dut.IntentSegment(2.0, (0, 0, 1), 1.0),
                                dut.IntentSegment(1.0, (0, 0, 1), 1.0)))
    with pytest.raises(ConfigError, match="speed"):
        dut.IntentSegment(0.0, (0, 0, 1), 0.0)
    with pytest.raises(ConfigError, match="reaction_delay"):
        dut.PilotParams(reaction_delay=-0.1)
    bad = [0.0] * 12
    bad[0] = math.nan
    pilot, context = _pilot(dut.PilotParams(), drone_state=bad)
    with pytest.raises(Exception, match="non-finite"):
        Simulator(pilot, context).AdvanceTo(0.02)


def test_seeded_variability_is_a_pure_function_of_the_seed():
    a = dut.pilot_variability(dut.PilotParams(seed=10))
    assert a == dut.pilot_variability(dut.PilotParams(seed=10))
    b = dut.pilot_variability(dut.PilotParams(seed=1010))
    assert a != b
    for v in (a, b):
        assert 0.1 <= v.reaction_delay <= 0.3
        assert v.starts[0] == dut.DEFAULT_INTENT[0].start
        assert all(y > x for x, y in zip(v.starts, v.starts[1:]))
        assert all(abs(s - seg.start) < 1.5 for s, seg in
                   zip(v.starts, dut.DEFAULT_INTENT))
        assert all(8.0 <= f <= 12.0 for f in v.tremor_frequency)
    steady = dut.pilot_variability(dut.PilotParams(**STEADY))
    assert steady.reaction_delay == 0.2
    assert steady.starts == tuple(s.start for s in dut.DEFAULT_INTENT)
    assert dut.tremor(steady, 0.0, 1.234) == [0.0, 0.0, 0.0]
    shake = dut.tremor(a, 0.0005, 1.234)
    assert max(abs(x) for x in shake) <= 0.0005


def test_intent_is_nan_before_the_first_look():
    pilot, context = _pilot(dut.PilotParams())
    assert np.all(np.isnan(pilot.GetOutputPort("intent").Eval(context)))
