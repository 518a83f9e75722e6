"""Embedded PD attitude and altitude loops of the outdoor platform (ch. 2.1)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uavlab.systems.controllers import attitude as dut
from uavlab.systems.plants.quadrotor import QuadrotorParams, QuadrotorPlant

P = QuadrotorParams()
G = dut.AttitudeGains()


def _state(z=1.0, phi=0.0, theta=0.0, psi=0.0, zd=0.0):
    s = [0.0] * 12
    s[2], s[3], s[4], s[5], s[8] = z, phi, theta, psi, zd
    return s


def test_hover_at_setpoint_gives_weight_and_no_torque():
    out = dut.attitude_altitude_pd(
        _state(), (0, 0, 0, 1.0, 0.0), G, P.mass, P.gravity
    )
    assert out == pytest.approx((P.weight, 0.0, 0.0, 0.0))


def test_thrust_compensates_tilt():
    phi, theta = 0.2, -0.15
    T, *_ = dut.attitude_altitude_pd(
        _state(phi=phi, theta=theta),
        (phi, theta, 0, 1.0, 0.0),
        G,
        P.mass,
        P.gravity,
    )
    assert T * math.cos(phi) * math.cos(theta) == pytest.approx(P.weight)


def test_altitude_pd_terms_and_yaw_wrap():
    T, _, _, tau_psi = dut.attitude_altitude_pd(
        _state(z=0.8, zd=0.1, psi=math.radians(170)),
        (0, 0, math.radians(-170), 1.0, 0.3),
        G,
        P.mass,
        P.gravity,
    )
    assert T == pytest.approx(
        P.mass * (P.gravity + G.k_p_z * 0.2 + G.k_d_z * 0.2)
    )
    # From 170 deg to -170 deg the short way is +20 deg.
    assert tau_psi == pytest.approx(G.k_p_psi * math.radians(20))


def test_thrust_saturates():
    T, *_ = dut.attitude_altitude_pd(
        _state(z=-50.0), (0, 0, 0, 1.0, 0.0), G, P.mass, P.gravity
    )
    assert T == pytest.approx(G.max_thrust_to_weight * P.weight)
    T, *_ = dut.attitude_altitude_pd(
        _state(z=50.0), (0, 0, 0, 1.0, 0.0), G, P.mass, P.gravity
    )
    assert T == 0.0


def _loop(setpoint, x0):
    builder = DiagramBuilder()
    plant = builder.AddSystem(
        QuadrotorPlant(P, time_step=0.005, initial_state=x0)
    )
    ctrl = builder.AddSystem(dut.AttitudeAltitudeController(G, P))
    builder.Connect(plant.GetOutputPort("state"), ctrl.GetInputPort("state"))
    builder.Connect(
        ctrl.GetOutputPort("thrust_torque"), plant.GetInputPort("thrust_torque")
    )
    builder.ExportInput(ctrl.GetInputPort("setpoint"), "setpoint")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    diagram.GetInputPort("setpoint").FixValue(ctx, np.array(setpoint))
    return Simulator(diagram, ctx), plant, ctx


def test_closed_loop_attitude_and_altitude_steps():
    x0 = np.array(_state(z=1.0, psi=0.5))
    sim, plant, ctx = _loop([0.1, -0.05, -0.3, 2.0, 0.0], x0)
    sim.AdvanceTo(0.4)
    x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(ctx))
    assert x[3] == pytest.approx(0.1, abs=0.01)  # fast inner loop
    assert x[4] == pytest.approx(-0.05, abs=0.005)
    sim.AdvanceTo(4.0)
    x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(x[3:6], [0.1, -0.05, -0.3], atol=1e-3)
    # Tilt compensation keeps the altitude loop on target while tilted.
    assert x[2] == pytest.approx(2.0, abs=0.01)


def test_nan_state_holds_output():
    ctrl = dut.AttitudeAltitudeController(G, P)
    ctx = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("state").FixValue(ctx, np.array(_state(z=0.5)))
    ctrl.GetInputPort("setpoint").FixValue(ctx, np.array([0, 0, 0, 1.0, 0]))
    ctx.SetDiscreteState(
        ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value()
    )
    good = ctrl.GetOutputPort("thrust_torque").Eval(ctx).copy()
    assert good[0] > P.weight
    bad = _state()
    bad[3] = math.nan
    ctrl.GetInputPort("state").FixValue(ctx, np.array(bad))
    np.testing.assert_array_equal(
        ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value(), good
    )


def test_ports():
    ctrl = dut.AttitudeAltitudeController()
    assert ctrl.GetInputPort("state").size() == 12
    assert ctrl.GetInputPort("setpoint").size() == 5
    assert ctrl.GetOutputPort("thrust_torque").size() == 4
    assert not ctrl.HasAnyDirectFeedthrough()


def test_nan_check_finds_nans_only():
    from uavlab.systems.controllers.attitude import _has_nan

    inf = float("inf")
    assert not _has_nan([0.0, 1.0, -2.0])
    assert not _has_nan([inf, -inf, 1.0])  # sums to NaN, holds no NaN
    assert _has_nan([0.0, float("nan"), 1.0])
    assert _has_nan([inf, float("nan")])
