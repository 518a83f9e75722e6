"""PD position controller (5.13)-(5.15) with the AR.Drone plant."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uavlab.systems.controllers import pd as dut
from uavlab.systems.plants.ardrone import ArDrone, ArDroneModel
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)

G = dut.PDGains()


def _state(x=0.0, y=0.0, z=1.0, psi=0.0):
    s = [0.0] * 12
    s[0], s[1], s[2], s[5] = x, y, z, psi
    return s


def _ref(x=0.0, y=0.0, z=1.0, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0)):
    return [x, y, z, *v, *a]


def test_zero_error_zero_command():
    assert dut.pd_position_command(_state(1, 2, 3), _ref(1, 2, 3), G) == (
        0.0,
        0.0,
        0.0,
        0.0,
    )


@pytest.mark.parametrize("psi", [0.0, 0.7, math.pi / 2, -2.5])
def test_target_ahead_flies_toward_it_in_the_plant(psi):
    """Whatever the yaw, the command accelerates the drone toward the goal."""
    goal = (1.0, 0.5)
    cmd = dut.pd_position_command(_state(psi=psi), _ref(*goal), G)
    model = ArDroneModel()
    x = _state(psi=psi)
    for _ in range(50):
        x = model.step(x, (cmd[0], cmd[1], 0.0, 0.0))
    direction = np.array(goal) / np.hypot(*goal)
    v = np.array(x[6:8])
    assert v @ direction > 0.3 * np.linalg.norm(v) > 0.0
    cross = direction[0] * v[1] - direction[1] * v[0]
    assert abs(cross) < 0.05 * np.linalg.norm(v)


def test_sign_convention_at_zero_yaw():
    # Ahead (+x): pitch forward (theta_d > 0); left (+y): roll phi_d < 0.
    phi, theta, _, _ = dut.pd_position_command(_state(), _ref(x=1.0), G)
    assert theta > 0.0 and phi == 0.0
    phi, theta, _, _ = dut.pd_position_command(_state(), _ref(y=1.0), G)
    assert phi < 0.0 and theta == 0.0


def test_feedforward_is_the_small_angle_inverse():
    a = (0.5, -0.3, 0.0)
    psi = 0.4
    phi, theta, _, _ = dut.pd_position_command(_state(psi=psi), _ref(a=a), G)
    # Small-angle (1.3): xdd = g (c psi theta + s psi phi), etc.
    c, s = math.cos(psi), math.sin(psi)
    assert G.gravity * (c * theta + s * phi) == pytest.approx(a[0])
    assert G.gravity * (s * theta - c * phi) == pytest.approx(a[1])


def test_altitude_and_yaw_laws():
    _, _, zdot, psidot = dut.pd_position_command(
        _state(z=1.0, psi=0.3), _ref(z=1.5, v=(0.0, 0.0, 0.2)), G
    )
    assert zdot == pytest.approx(0.2 + G.k_pz * 0.5)
    assert psidot == pytest.approx(-G.k_ppsi * 0.3)
    # Yaw error wraps: 350 deg is -10 deg.
    _, _, _, psidot = dut.pd_position_command(
        _state(psi=math.radians(350)), _ref(), G
    )
    assert psidot == pytest.approx(G.k_ppsi * math.radians(10))


def _closed_loop(reference, x0):
    builder = DiagramBuilder()
    drone = builder.AddSystem(ArDrone(initial_state=x0))
    ctrl = builder.AddSystem(dut.PDPositionController(G))
    source = builder.AddSystem(ReferenceSource(reference))
    builder.Connect(drone.GetOutputPort("state"), ctrl.GetInputPort("state"))
    builder.Connect(
        source.GetOutputPort("reference"), ctrl.GetInputPort("reference")
    )
    builder.Connect(
        ctrl.GetOutputPort("command"), drone.GetInputPort("command")
    )
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    sim = Simulator(diagram, ctx)

    def state():
        return drone.GetOutputPort("state").Eval(
            drone.GetMyContextFromRoot(ctx)
        )

    return sim, state


def test_closed_loop_converges_on_a_step():
    x0 = np.array(_state(z=1.0, psi=1.0))
    ref = make_reference(
        ReferenceConfig(shape="hold", center=(1.0, -1.0), altitude=1.5)
    )
    sim, state = _closed_loop(ref, x0)
    sim.AdvanceTo(2.0)
    assert np.linalg.norm(state()[:2] - [1.0, -1.0]) < 1.0  # on its way
    sim.AdvanceTo(12.0)
    x = state()
    np.testing.assert_allclose(x[:3], [1.0, -1.0, 1.5], atol=0.02)
    assert abs(x[5]) < 0.01  # yaw to psi_d = 0


def test_closed_loop_tracks_a_circle():
    ref = make_reference(
        ReferenceConfig(
            shape="circle",
            center=(-1.0, 0.0),
            radius=1.0,
            period=10.0,
            ramp_time=5.0,
        )
    )
    sim, state = _closed_loop(ref, np.array(_state(z=1.0)))
    errors = []
    for k in range(1, 31):
        sim.AdvanceTo(k * 1.0)
        if k > 15:
            errors.append(np.linalg.norm(state()[:3] - ref.evaluate(k)[0]))
    assert max(errors) < 0.05


def test_nan_input_holds_the_previous_command():
    ctrl = dut.PDPositionController(G)
    ctx = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("state").FixValue(ctx, np.array(_state()))
    ctrl.GetInputPort("reference").FixValue(ctx, np.array(_ref(x=1.0)))
    upd = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(upd.get_vector().value())
    good = ctrl.GetOutputPort("command").Eval(ctx).copy()
    assert good[1] > 0.0
    bad = _state()
    bad[0] = math.nan
    ctrl.GetInputPort("state").FixValue(ctx, np.array(bad))
    upd = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx)
    np.testing.assert_array_equal(upd.get_vector().value(), good)


def test_ports():
    ctrl = dut.PDPositionController()
    assert ctrl.GetInputPort("state").size() == 12
    assert ctrl.GetInputPort("reference").size() == 9
    assert ctrl.GetOutputPort("command").size() == 4
    assert not ctrl.HasAnyDirectFeedthrough()
