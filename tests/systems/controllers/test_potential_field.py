"""(4.23) saturation, zero beyond d_s, and (4.24) on the command."""

import math

import numpy as np
import pytest

import uavlab.systems.controllers.potential_field as dut


def test_zero_beyond_safe_distance_and_continuous_at_it():
    p = dut.PotentialFieldParams()
    assert dut.saturated_repulsion(p.safe_distance + 0.01, p) == 0.0
    assert dut.saturated_repulsion(50.0, p) == 0.0
    assert dut.saturated_repulsion(p.safe_distance, p) == pytest.approx(0.0)
    assert dut.saturated_repulsion(p.safe_distance - 1e-6, p) < 0.0
    assert abs(dut.saturated_repulsion(p.safe_distance - 1e-6, p)) < 1e-6


def test_closed_form_inside_and_saturation_near_the_wall():
    p = dut.PotentialFieldParams(k_rep=4.0, safe_distance=5.0, max_command=2.0,
                                 command_unit=0.21)
    d = 3.0
    expected = -4.0 * (1 / 3.0 - 1 / 5.0) / 9.0
    assert dut.repulsive_force(d, 4.0, 5.0) == pytest.approx(expected)
    assert dut.saturated_repulsion(d, p) == pytest.approx(0.21 * expected)
    # Unsaturated it blows up; saturated it stops at -max_command units.
    assert dut.repulsive_force(0.2, 4.0, 5.0) < -100
    for d in (0.8, 0.2, 1e-9, 0.0):
        assert dut.saturated_repulsion(d, p) == pytest.approx(-0.42)
    assert dut.saturated_repulsion(0.1, dut.PotentialFieldParams()) == (
        pytest.approx(-1.5 * 0.21))
    # Monotone: closer means a stronger push.
    ds = np.linspace(0.5, 5.0, 50)
    f = [dut.saturated_repulsion(x, p) for x in ds]
    assert np.all(np.diff(f) >= 0)
    assert dut.saturated_repulsion(math.nan, p) == 0.0


def _eval(system, command, distance, valid=None):
    context = system.CreateDefaultContext()
    system.GetInputPort("command").FixValue(context, command)
    system.GetInputPort("distance").FixValue(context, [distance])
    if valid is not None:
        system.GetInputPort("valid").FixValue(context, [valid])
    offset = system.GetOutputPort("angle_offset").Eval(context)
    f = system.GetOutputPort("repulsive_force").Eval(context)[0]
    np.testing.assert_allclose(offset, [f, 0] if system_axis(system) == 0
                               else [0, f])
    return system.GetOutputPort("command").Eval(context).copy(), f


def system_axis(system):
    return 0 if system.params.axis == "roll" else 1


def test_system_adds_force_to_pitch_only_when_valid():
    system = dut.CollisionAvoidance()
    u = np.array([0.05, 0.1, 0.2, -0.1])
    out, f = _eval(system, u, 2.0, 1.0)
    expected = 0.21 * -4.0 * (0.5 - 0.2) / 4.0
    assert f == pytest.approx(expected)
    np.testing.assert_allclose(out, u + [0, expected, 0, 0])
    out, f = _eval(system, u, 2.0, 0.0)
    assert f == 0.0
    np.testing.assert_allclose(out, u)
    out, f = _eval(system, u, 2.0)  # valid unconnected: trusted
    assert f == pytest.approx(expected)
    out, f = _eval(system, u, 8.0, 1.0)
    np.testing.assert_allclose(out, u)


def test_roll_axis_and_disabled():
    u = np.zeros(4)
    roll = dut.CollisionAvoidance(dut.PotentialFieldParams(axis="roll"))
    out, f = _eval(roll, u, 1.0, 1.0)
    assert out[0] == pytest.approx(f) and out[1] == 0.0 and f < 0
    out, f = _eval(dut.CollisionAvoidance(
        dut.PotentialFieldParams(enabled=False)), u, 1.0, 1.0)
    assert f == 0.0 and not np.any(out)
    with pytest.raises(ValueError, match="safe_distance"):
        dut.PotentialFieldParams(safe_distance=-1.0)


# --------------------------------------------------------------------------
# 3-D repulsion
# --------------------------------------------------------------------------


def test_3d_vector_saturates_and_points_away():
    p = dut.PotentialFieldParams(max_command=1.5)
    u = np.array([1.0, 2.0, -2.0]) / 3.0
    # Far: zero. Mid: the (4.23) magnitude. Close: saturated at 1.5 units.
    np.testing.assert_allclose(dut.repulsion_vector(6.0, u, p), 0.0)
    f = dut.repulsion_vector(3.0, u, p)
    mag = 4.0 * (1 / 3.0 - 1 / 5.0) / 9.0
    np.testing.assert_allclose(f, -mag * u, atol=1e-12)
    for d in (1.0, 0.3, 0.0):
        f = dut.repulsion_vector(d, 5.0 * u, p)  # u need not be unit
        assert np.linalg.norm(f) == pytest.approx(1.5)
        np.testing.assert_allclose(f / np.linalg.norm(f), -u, atol=1e-12)
    # Magnitude = the 1-D saturated field, for every distance.
    for d in np.linspace(0.05, 5.5, 30):
        assert np.linalg.norm(dut.repulsion_vector(d, u, p)) == pytest.approx(
            -dut.saturated_repulsion(d, p) / p.command_unit)
    np.testing.assert_allclose(dut.repulsion_vector(math.nan, u, p), 0.0)
    np.testing.assert_allclose(dut.repulsion_vector(1.0, np.zeros(3), p), 0.0)


def test_3d_offsets_in_the_heading_frame():
    p = dut.PotentialFieldParams()
    # Obstacle straight ahead on the heading: the 1-D law theta_d + F_rep.
    for yaw in (0.0, 1.1, -2.5):
        ahead = [math.cos(yaw), math.sin(yaw), 0.0]
        off = dut.repulsion_offsets(dut.repulsion_vector(2.0, ahead, p), yaw,
                                    p.command_unit, 0.5)
        np.testing.assert_allclose(
            off, [0.0, dut.saturated_repulsion(2.0, p), 0.0], atol=1e-12)
    # Obstacle to the left (+y at yaw 0): push right = positive roll
    # (R e3 ~ (s theta, -s phi, 1)); above: descend.
    off = dut.repulsion_offsets(dut.repulsion_vector(1.0, [0, 1, 0], p), 0.0,
                                p.command_unit, 0.5)
    assert off[0] == pytest.approx(1.5 * p.command_unit) and off[1] == 0.0
    off = dut.repulsion_offsets(dut.repulsion_vector(1.0, [0, 0, 1], p), 0.3,
                                p.command_unit, 0.5)
    np.testing.assert_allclose(off, [0.0, 0.0, -0.75], atol=1e-12)


def test_3d_system_ports_valid_and_command():
    params = dut.Repulsion3dParams()
    system = dut.CollisionAvoidance3d(params)
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)
    x[5] = math.pi / 2  # heading +y
    system.GetInputPort("distance").FixValue(ctx, [1.0])
    system.GetInputPort("direction").FixValue(ctx, [0.0, 1.0, 1.0])
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    system.GetInputPort("command").FixValue(ctx, [0.01, 0.02, 0.1, 0.0])
    vec = system.GetOutputPort("repulsive_vector").Eval(ctx)
    np.testing.assert_allclose(vec, [0.0, -1.5 / math.sqrt(2),
                                     -1.5 / math.sqrt(2)], atol=1e-12)
    ang = system.GetOutputPort("angle_offset").Eval(ctx)
    np.testing.assert_allclose(ang, [0.0, -0.21 * 1.5 / math.sqrt(2)],
                               atol=1e-12)
    climb = system.GetOutputPort("climb_rate_offset").Eval(ctx)[0]
    assert climb == pytest.approx(-0.5 * 1.5 / math.sqrt(2))
    cmd = system.GetOutputPort("command").Eval(ctx)
    np.testing.assert_allclose(cmd, [0.01, 0.02 + ang[1], 0.1 + climb, 0.0],
                               atol=1e-12)
    # Climb only on the command (angles through the sliding mode).
    sc = dut.CollisionAvoidance3d(dut.Repulsion3dParams(
        command_offsets="climb"))
    c2 = sc.CreateDefaultContext()
    for name in ("distance", "direction", "estimated_state", "command"):
        sc.GetInputPort(name).FixValue(
            c2, system.GetInputPort(name).Eval(ctx))
    np.testing.assert_allclose(sc.GetOutputPort("command").Eval(c2),
                               [0.01, 0.02, 0.1 + climb, 0.0], atol=1e-12)
    # Invalid estimate: nothing.
    system.GetInputPort("valid").FixValue(ctx, [0.0])
    np.testing.assert_allclose(system.GetOutputPort("angle_offset").Eval(ctx),
                               0.0)
    np.testing.assert_allclose(system.GetOutputPort("command").Eval(ctx),
                               [0.01, 0.02, 0.1, 0.0])


def test_yield_command_removes_only_the_approach():
    unit, climb = 0.21, 0.5
    # heading +x; obstacle straight ahead (+x): full forward pitch and a
    # left roll -> the pitch goes, the roll (sideways) stays
    cmd = dut.yield_command([-0.1, 0.21, 0.0, 0.3], [1.0, 0.0, 0.0], 0.0,
                            unit, climb)
    np.testing.assert_allclose(cmd, [-0.1, 0.0, 0.0, 0.3], atol=1e-12)
    # pointing away: unchanged
    away = [0.05, -0.2, 0.1, 0.0]
    np.testing.assert_allclose(
        dut.yield_command(away, [1.0, 0.0, 0.0], 0.0, unit, climb), away)
    # heading +y, obstacle above and ahead: what is left is orthogonal to u
    u = np.array([0.0, 1.0, 1.0]) / math.sqrt(2)
    out = dut.yield_command([0.0, 0.21, 0.5, 0.0], u, math.pi / 2, unit,
                            climb)
    w = np.array([0.0, out[1] / unit, out[2] / climb])  # world, normalised
    assert abs(w @ u) < 1e-12
    np.testing.assert_allclose(out[1] / unit, -out[2] / climb, atol=1e-12)
    # degenerate direction: unchanged
    np.testing.assert_allclose(
        dut.yield_command([0.1, 0.2, 0.3, 0.0], [0, 0, 0], 0.0, unit, climb),
        [0.1, 0.2, 0.3, 0.0])


def test_3d_system_yields_within_its_distance_only():
    params = dut.Repulsion3dParams(command_offsets="climb",
                                   yield_distance=0.6)
    system = dut.CollisionAvoidance3d(params)
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)  # heading +x
    system.GetInputPort("direction").FixValue(ctx, [1.0, 0.0, 0.0])
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    ang = None
    for d, yielding in ((1.0, False), (0.5, True)):
        system.GetInputPort("distance").FixValue(ctx, [d])
        ang = system.GetOutputPort("angle_offset").Eval(ctx)
        assert ang[1] == pytest.approx(-0.21 * 1.5)  # saturated away
        # the sliding mode's command, the angle offsets already in it:
        # tracking pitch +0.21 (toward the obstacle) and roll 0.05
        system.GetInputPort("command").FixValue(
            ctx, [0.05 + ang[0], 0.21 + ang[1], 0.0, 0.0])
        cmd = system.GetOutputPort("command").Eval(ctx)
        pitch = (0.0 if yielding else 0.21) + ang[1]
        np.testing.assert_allclose(cmd, [0.05, pitch, 0.0, 0.0], atol=1e-12)
    # an invalid estimate never yields
    system.GetInputPort("valid").FixValue(ctx, [0.0])
    system.GetInputPort("command").FixValue(ctx, [0.05, 0.21, 0.0, 0.0])
    np.testing.assert_allclose(system.GetOutputPort("command").Eval(ctx),
                               [0.05, 0.21, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="yield_distance"):
        dut.Repulsion3dParams(yield_distance=-1.0)
