"""(4.23) saturation, zero beyond d_s, and (4.24) on the command."""

import math

import numpy as np
import pytest

import systems.controllers.potential_field as dut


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
