"""Sliding-mode tracking: (4.18)-(4.21) extraction, convergence (4.17)."""

import math

import numpy as np
import pytest

from uavlab.config import ConfigError
from uavlab.systems.controllers import sliding_mode as dut
from uavlab.systems.sensors.kinematics import rotation_matrix

M, G = 1.38, 9.81


@pytest.mark.parametrize("psi_d", [0.0, 0.7, -2.0])
def test_desired_attitude_reproduces_thrust_direction(psi_d):
    rng = np.random.default_rng(0)
    for _ in range(20):
        u = np.array([*rng.uniform(-4, 4, 2), rng.uniform(8, 20)])
        t_d, phi, theta = dut.desired_attitude(u, psi_d, 1.5, 1e9)
        R = rotation_matrix(phi, theta, psi_d)
        assert abs(t_d - np.linalg.norm(u)) < 1e-9
        assert np.allclose(t_d * R[:, 2], u, atol=1e-9)  # (4.18)-(4.19)


def test_desired_attitude_clamps():
    t_d, phi, theta = dut.desired_attitude([30.0, 0.0, 5.0], 0.0, 0.3, 20.0)
    assert t_d == 20.0 and abs(theta - 0.3) < 1e-12 and phi == 0.0


def test_sat_sign_is_saturation():
    assert dut.sat_sign(0.1, 0.5) == pytest.approx(0.2)
    assert dut.sat_sign(3.0, 0.5) == 1.0 and dut.sat_sign(-3.0, 0.5) == -1.0


def simulate_point_mass(law, a, duration=20.0, noise=0.0, seed=0):
    """m xi_dd = u - m g e3 + w (4.3), ||w|| <= m a, ideal attitude loop."""
    gains_t = dut.TwistingGains()
    gains_s = dut.SuperTwistingGains()
    dt = 0.001
    control_every = 10  # 100 Hz controller, 1 kHz plant
    xi = np.array([1.0, -0.5, 2.0])
    v = np.zeros(3)
    e_int = np.zeros(3)
    st_v = np.zeros(3)
    rng = np.random.default_rng(seed)
    u = np.array([0, 0, M * G])
    errs, us = [], []
    target = np.array([0.0, 0.0, 3.0])
    for k in range(int(duration / dt)):
        t = k * dt
        w = M * a * np.array([math.sin(0.7 * t), math.cos(1.3 * t), 0.0]) \
            / math.sqrt(2)
        if k % control_every == 0:
            e = xi - target + noise * rng.standard_normal(3)
            ed = v + noise * rng.standard_normal(3)
            if law == "twisting":
                u = np.array(dut.twisting_control(e, ed, e_int, [0, 0, 0],
                                                  gains_t, M, G))
            else:
                u, vd = dut.super_twisting_control(e, ed, e_int, st_v,
                                                   [0, 0, 0], gains_s, M, G)
                u = np.array(u)
                st_v += 0.01 * np.array(vd)
            e_int += 0.01 * e
            us.append(u.copy())
        acc = (u + w) / M - np.array([0, 0, G])
        v = v + dt * acc
        xi = xi + dt * v
        errs.append(np.linalg.norm(xi - target))
    return np.array(errs), np.array(us)


def test_twisting_converges_under_bounded_disturbance():
    a = 1.2
    assert dut.TwistingGains().satisfies_convergence(a)  # r1 > r2 + a
    errs, _ = simulate_point_mass("twisting", a)
    assert errs[0] > 1.0
    assert errs[-3000:].max() < 0.03


def test_super_twisting_converges_and_chatters_less():
    a = 1.2
    errs, us = simulate_point_mass("super_twisting", a, duration=30.0)
    # inside the 0.5 boundary layer the law is continuous: it rejects the
    # varying disturbance to a few centimetres instead of exactly
    assert errs[0] > 1.0 and errs[-3000:].max() < 0.08
    _, u_tw = simulate_point_mass("twisting", a, noise=0.02, seed=1)
    _, u_st = simulate_point_mass("super_twisting", a, noise=0.02, seed=1)
    tv = lambda u: np.abs(np.diff(u[:, :2], axis=0)).sum()  # noqa: E731
    assert tv(u_st) < 0.5 * tv(u_tw)


def test_gains_below_condition_are_flagged():
    assert not dut.TwistingGains(r1=2.0, r2=1.0).satisfies_convergence(1.2)


def make_context(system, x, ref):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    system.GetInputPort("reference").FixValue(ctx, ref)
    return ctx


def test_leaf_system_hover_and_nan_hold():
    p = dut.SlidingModeParams(yaw_d=0.3)
    s = dut.SlidingModeController(p)
    x = np.zeros(12)
    x[2] = 3.0
    x[5] = 0.3
    ref = np.zeros(9)
    ref[2] = 3.0
    ctx = make_context(s, x, ref)
    new = s.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(new)
    att = s.GetOutputPort("attitude_command").Eval(ctx)
    assert np.allclose(att, [M * G, 0.0, 0.0, 0.3])
    ard = s.GetOutputPort("ardrone_command").Eval(ctx)
    assert np.allclose(ard, 0.0, atol=1e-12)
    # a position error along +x asks to pitch forward/back against it
    x2 = x.copy()
    x2[0] = 0.5
    s.GetInputPort("estimated_state").FixValue(ctx, x2)
    ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    u = s.GetOutputPort("virtual_control").Eval(ctx)
    assert u[0] < 0
    held = s.GetOutputPort("attitude_command").Eval(ctx).copy()
    x3 = x.copy()
    x3[0] = np.nan
    s.GetInputPort("estimated_state").FixValue(ctx, x3)
    ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    assert np.array_equal(s.GetOutputPort("attitude_command").Eval(ctx), held)
    assert np.all(np.isfinite(s.integral(ctx)))


def test_angle_offset_adds_to_command():
    s = dut.SlidingModeController()
    x = np.zeros(12)
    x[2] = 3.0
    ref = np.zeros(9)
    ref[2] = 3.0
    ctx = make_context(s, x, ref)
    s.GetInputPort("angle_offset").FixValue(ctx, [0.1, -0.05])
    ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    ard = s.GetOutputPort("ardrone_command").Eval(ctx)
    assert np.allclose(ard[:2], [0.1, -0.05])


def test_bad_gains():
    with pytest.raises(ConfigError, match="k1"):
        dut.TwistingGains(k1=(1.0, 2.0))
    with pytest.raises(ConfigError, match="max_tilt"):
        dut.SlidingModeParams(max_tilt=2.0)


def test_external_vertical_keeps_z_feed_forward_only():
    """With an on-board altitude loop the z channel must not integrate a
    z error it does not control (windup would tilt the extraction)."""
    p = dut.SlidingModeParams(law="super_twisting", vertical="external")
    s = dut.SlidingModeController(p)
    x = np.zeros(12)
    x[2] = 2.5  # 0.5 m low, held there by someone else
    ref = np.zeros(9)
    ref[2] = 3.0
    ref[8] = 0.2  # reference vertical acceleration
    ctx = make_context(s, x, ref)
    for _ in range(500):
        ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    u = s.GetOutputPort("virtual_control").Eval(ctx)
    assert u[2] == pytest.approx(M * (G + 0.2))
    assert s.integral(ctx)[2] == 0.0
    sp = s.GetOutputPort("attitude_setpoint").Eval(ctx)
    assert np.allclose(sp[3:5], [3.0, 0.0])  # z_d, zdot_d for the PD


def test_super_twisting_tolerates_the_attitude_loop_lag():
    """First-order lag (0.12 s) between the commanded and the actual
    acceleration: the linear k_s term keeps the loop damped."""
    gains = dut.SuperTwistingGains()
    dt, tau = 0.001, 0.12
    xi, v, acc = np.array([1.0, -1.0, 0.0]), np.zeros(3), np.zeros(3)
    e_int, st_v = np.zeros(3), np.zeros(3)
    u = np.array([0.0, 0.0, M * G])
    for k in range(40000):
        if k % 10 == 0:
            u, vd = dut.super_twisting_control(xi, v, e_int, st_v, [0, 0, 0],
                                               gains, M, G)
            u = np.array(u)
            st_v += 0.01 * np.array(vd)
            e_int += 0.01 * xi
        w = 1.0 * np.array([math.sin(0.3 * k * dt), 0.0, 0.0])
        acc += dt / tau * ((u / M + w) - np.array([0, 0, G]) - acc)
        v += dt * acc
        xi += dt * v
    assert np.linalg.norm(xi) < 0.02


def test_yaw_reference_input_replaces_the_constant_yaw():
    """psidot_d = psi_d_dot - k (psi - psi_d); the angles are extracted at
    the estimated yaw: a world +x error seen at psi = pi/2 (body x along
    world +y) is a roll, not a pitch."""
    p = dut.SlidingModeParams(yaw_d=0.0, yaw_rate_gain=2.0)
    s = dut.SlidingModeController(p)
    x = np.zeros(12)
    x[2], x[5] = 3.0, math.pi / 2
    x[0] = 0.3  # ahead of the reference along world +x
    ref = np.zeros(9)
    ref[2] = 3.0
    ctx = make_context(s, x, ref)
    s.GetInputPort("yaw_reference").FixValue(ctx, [math.pi / 2 + 0.1, 0.4])
    ctx.SetDiscreteState(s.EvalUniquePeriodicDiscreteUpdate(ctx))
    phi, theta, _, psidot = s.GetOutputPort("ardrone_command").Eval(ctx)
    assert psidot == pytest.approx(0.4 - 2.0 * (-0.1))
    assert s.GetOutputPort("attitude_command").Eval(ctx)[3] == \
        pytest.approx(math.pi / 2 + 0.1)
    # back toward -x in the world = toward body +y at psi = pi/2: a roll
    # (R e3 ~ (s theta, -s phi, 1) in the body: phi < 0), no pitch
    assert abs(theta) < 1e-9 and phi < -0.01
