import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

import uavlab.systems.operators.meshcat_handle as dut
from uavlab.systems.operators.control_panel import inputs_of


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def _press(meshcat, name, times=1):
    for _ in range(times):
        inputs_of(meshcat).Click(name)  # the handle reads the panel only


def _gamepad(meshcat, axes):
    inputs_of(meshcat).SetGamepad(0, list(axes), [0.0] * 16)


def _handle(meshcat, params=dut.MeshcatHandleParams()):
    meshcat.DeleteAddedControls()
    handle = dut.MeshcatHandle(meshcat, params)
    context = handle.CreateDefaultContext()
    handle.GetInputPort("handle_state").FixValue(context, [0.0] * 6)
    return handle, context


def test_keys_move_the_hand_point_and_space_lets_go(meshcat):
    params = dut.MeshcatHandleParams(step=0.004, arm_stiffness=50.0)
    handle, context = _handle(meshcat, params)
    simulator = Simulator(handle, context)
    _press(meshcat, "handle forward (W)", 3)
    _press(meshcat, "handle left (A)", 1)
    _press(meshcat, "handle down (F)", 2)
    simulator.AdvanceTo(0.05)
    point = handle.GetOutputPort("hand_point").Eval(context)
    assert point == pytest.approx([0.012, 0.004, -0.008])
    force = handle.GetOutputPort("hand_force").Eval(context)
    assert force == pytest.approx(50.0 * point)  # handle at rest, centred
    _press(meshcat, "handle back (S)", 1)
    simulator.AdvanceTo(0.1)
    assert handle.GetOutputPort("hand_point").Eval(context)[0] == \
        pytest.approx(0.008)
    _press(meshcat, "let go of the handle (Space)")
    simulator.AdvanceTo(0.15)
    assert np.all(handle.GetOutputPort("hand_point").Eval(context) == 0.0)
    _press(meshcat, "handle forward (W)", 100)  # clipped to the reach
    simulator.AdvanceTo(0.2)
    assert handle.GetOutputPort("hand_point").Eval(context)[0] == \
        pytest.approx(params.reach)


def test_gamepad_sticks_take_over(meshcat):
    handle, context = _handle(meshcat)
    reach = dut.MeshcatHandleParams().reach
    _gamepad(meshcat, [0.0, 0.0, 0.5, -1.0])  # right stick up and right
    Simulator(handle, context).AdvanceTo(0.05)
    point = handle.GetOutputPort("hand_point").Eval(context)
    assert point == pytest.approx([reach, -0.5 * reach, 0.0])
    assert dut.gamepad_hand_point([0.05, 0.0, 0.0, 0.02],
                                  dut.MeshcatHandleParams()) is None
    _gamepad(meshcat, [0.0, 0.0, 0.0, 0.0])  # back in the dead zone


def test_force_arrow_pose_points_along_the_force():
    X, length = dut.force_arrow_pose([1.0, 0.0, 1.0], [-4.0, 0.0, 0.0], 0.1)
    assert length == pytest.approx(0.4)
    assert X.rotation().col(2) == pytest.approx([-1.0, 0.0, 0.0])
    assert X.translation() == pytest.approx([0.8, 0.0, 1.0])
    assert dut.force_arrow_pose([0, 0, 0], [0, 0, 0], 0.1) == (None, 0.0)


def test_force_display_shows_the_force_and_the_distance(meshcat):
    meshcat.DeleteAddedControls()
    display = dut.ForceDisplay(meshcat, path="/test_force")
    context = display.CreateDefaultContext()
    state = [0.0] * 12
    state[0:3] = [1.0, 0.0, 1.0]
    display.GetInputPort("force").FixValue(context, [-3.0, 0.0, 4.0])
    display.GetInputPort("drone_state").FixValue(context, state)
    display.GetInputPort("distance").FixValue(context, [1.25])
    display.ForcedPublish(context)
    assert meshcat.GetSliderValue(dut.FORCE_READOUT) == pytest.approx(5.0)
    assert meshcat.GetSliderValue(dut.DISTANCE_READOUT) == \
        pytest.approx(1.25)
    assert meshcat.HasPath("/test_force/shaft")
    assert meshcat.HasPath("/test_force/tip")
