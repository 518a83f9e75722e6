import math

import numpy as np
import pytest

import uavlab.systems.vision.relative_position as dut


def test_inverts_the_pinhole_projection_of_known_points():
    params = dut.RelativePositionParams(
        face_diameter=0.16,
        intrinsics=dut.Intrinsics(fx=354.6, fy=360.0, cx=319.5, cy=179.5))
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = (rng.uniform(-1, 1), rng.uniform(0.8, 4.0), rng.uniform(-0.6, 0.6))
        # Project by hand with (5.4) (image rows grow downwards).
        x_im = 354.6 * p[0] / p[1] + 319.5
        y_im = 179.5 - 360.0 * p[2] / p[1]
        d = 354.6 * 0.16 / p[1]
        assert dut.face_circle(*p, params) == pytest.approx((x_im, y_im, d))
        assert dut.relative_position(x_im, y_im, d, params) == pytest.approx(p)


def test_depth_is_inverse_in_the_diameter():
    params = dut.RelativePositionParams()
    y1 = dut.relative_position(319.5, 179.5, 20.0, params)[1]
    y2 = dut.relative_position(319.5, 179.5, 40.0, params)[1]
    assert y1 == pytest.approx(2 * y2)
    assert y1 == pytest.approx(354.6 * 0.16 / 20.0)


def test_signs_right_and_up_are_positive():
    params = dut.RelativePositionParams()
    x, _, z = dut.relative_position(400.0, 100.0, 30.0, params)
    assert x > 0 and z > 0


def test_bad_diameter_gives_nan():
    params = dut.RelativePositionParams()
    assert all(math.isnan(v) for v in dut.relative_position(1, 1, 0, params))
    assert all(math.isnan(v)
               for v in dut.relative_position(1, 1, math.nan, params))


def test_camera_to_thesis_axes():
    # Drake camera frame: x right, y down, z forward.
    assert dut.camera_to_thesis([0.1, -0.2, 2.0]) == pytest.approx(
        [0.1, 2.0, 0.2])


def test_system_port_contract_and_value():
    params = dut.RelativePositionParams()
    system = dut.RelativePositionEstimator(params)
    context = system.CreateDefaultContext()
    system.GetInputPort("face_circle").FixValue(context, [350.0, 150.0, 30.0])
    out = system.GetOutputPort("relative_position").Eval(context)
    assert out == pytest.approx(dut.relative_position(350, 150, 30, params))


def test_bad_params_are_rejected():
    with pytest.raises(ValueError, match="face_diameter"):
        dut.RelativePositionParams(face_diameter=0.0)


def test_true_relative_position_in_the_thesis_axes():
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA

    for period in (None, 0.1):
        system = dut.TrueRelativePosition(FORWARD_CAMERA, period=period)
        context = system.CreateDefaultContext()
        state = np.zeros(12)
        state[:3] = (1.0, 2.0, 1.5)
        system.GetInputPort("state").FixValue(context, state)
        # 2 m ahead of the lens, 0.3 m to the drone's right, 0.1 m up.
        face = [1.0 + FORWARD_CAMERA.p_BC[0] + 2.0, 2.0 - 0.3, 1.6]
        system.GetInputPort("face_position").FixValue(context, face)
        if period is not None:
            state_update = system.EvalUniquePeriodicDiscreteUpdate(context)
            context.SetDiscreteState(state_update.get_vector().get_value())
        out = system.GetOutputPort("relative_position_true").Eval(context)
        assert out == pytest.approx([0.3, 2.0, 0.1], abs=1e-9)
    # Yawed by 90 deg the same world offset is no longer ahead.
    system = dut.TrueRelativePosition(FORWARD_CAMERA)
    context = system.CreateDefaultContext()
    state[5] = np.pi / 2
    system.GetInputPort("state").FixValue(context, state)
    system.GetInputPort("face_position").FixValue(context, face)
    out = system.GetOutputPort("relative_position_true").Eval(context)
    assert out[1] < 0.5


def test_relative_velocity_is_the_derivative_of_5_5_and_5_6():
    params = dut.RelativePositionParams(
        intrinsics=dut.Intrinsics(fx=354.6, fy=360.0, cx=319.5, cy=179.5))

    def r(t):  # a face moving relative to the camera
        return np.array([0.3 + 0.2 * t, 1.8 - 0.3 * t, -0.1 + 0.05 * t])

    def chi(t):
        return np.array(dut.face_circle(*r(t), params))

    h = 1e-6
    rate = (chi(0.5 + h) - chi(0.5 - h)) / (2 * h)
    v = dut.relative_velocity(chi(0.5), rate, params)
    assert v == pytest.approx([0.2, -0.3, 0.05], rel=1e-6)
    assert np.all(np.isnan(dut.relative_velocity((1, 1, 0), (0, 0, 0),
                                                 params)))


def test_face_velocity_adds_the_drones_own_motion_and_yaw():
    p = dut.FaceVelocityParams(max_speed=10.0)
    # A still face: the drone flying forward 0.4 m/s and left 0.1 m/s sees
    # it approach and move right; the sum is zero.
    v = dut.face_velocity((0.0, 2.0, 0.0), (0.1, -0.4, 0.0), (0.4, 0.1),
                          0.0, 0.0, p)
    assert v == pytest.approx([0, 0, 0], abs=1e-12)
    # The drone yawing left at 0.2 rad/s: a still face 2 m ahead moves
    # right at 0.4 m/s in the camera's axes; again zero.
    v = dut.face_velocity((0.0, 2.0, 0.0), (0.4, 0.0, 0.0), (0.0, 0.0),
                          0.0, 0.2, p)
    assert v == pytest.approx([0, 0, 0], abs=1e-12)
    # Limited to max_speed; NaN gives no feed-forward.
    v = dut.face_velocity((0, 2, 0), (3.0, 0, 0), (0, 0), 0.0, 0.0,
                          dut.FaceVelocityParams(max_speed=1.0))
    assert v == pytest.approx([1.0, 0, 0])
    assert np.all(dut.face_velocity((0, 2, 0), (math.nan, 0, 0), (0, 0),
                                    0.0, 0.0, p) == 0)


def test_face_velocity_estimator_filters_and_scales():
    from pydrake.systems.analysis import Simulator

    params = dut.RelativePositionParams()
    fv = dut.FaceVelocityParams(gain=1.0, forward_gain=0.5,
                                vertical_gain=0.0, time_constant=0.5)
    system = dut.FaceVelocityEstimator(params, fv)
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    chi = dut.face_circle(0.0, 2.0, 0.0, params)
    # The face moving right at 0.2 m/s, away at 0.1 m/s; the drone still.
    rate = np.array([354.6 * 0.2 / 2.0, 0.0, -chi[2] * 0.1 / 2.0])
    system.GetInputPort("tracker_state").FixValue(ctx, [*chi, *rate])
    system.GetInputPort("face_valid").FixValue(ctx, [1.0])
    system.GetInputPort("velocity_body").FixValue(ctx, [0.0, 0.0])
    system.GetInputPort("altitude_rate").FixValue(ctx, [0.0])
    system.GetInputPort("imu_euler_rates").FixValue(ctx, np.zeros(3))
    raw = system.GetOutputPort("face_velocity_raw").Eval(ctx)
    assert raw == pytest.approx([0.2, 0.1, 0.0])
    sim.AdvanceTo(0.5)  # one time constant: ~63 %
    out = system.GetOutputPort("face_velocity").Eval(ctx)
    assert out[0] == pytest.approx(0.2 * (1 - math.exp(-1)), rel=0.03)
    assert out[1] == pytest.approx(0.5 * 0.1 * (1 - math.exp(-1)), rel=0.03)
    sim.AdvanceTo(5.0)
    out = system.GetOutputPort("face_velocity").Eval(ctx)
    assert out == pytest.approx([0.2, 0.05, 0.0], rel=1e-3)
    # Lost: decays to zero.
    system.GetInputPort("face_valid").FixValue(ctx, [0.0])
    sim.AdvanceTo(10.0)
    assert np.abs(system.GetOutputPort("face_velocity").Eval(ctx)).max() \
        < 1e-3


def _face_velocity_before(relative, relative_rate, velocity_body,
                          altitude_rate, yaw_rate, params):
    x_w, y_w, _ = (float(v) for v in relative)
    vr = np.asarray(relative_rate, dtype=float).reshape(3)
    own = np.array([-float(velocity_body[1]), float(velocity_body[0]),
                    float(altitude_rate)])
    yaw = float(yaw_rate)
    v = vr + own + np.array([-yaw * y_w, yaw * x_w, 0.0])
    if not np.all(np.isfinite(v)):
        return np.zeros(3)
    n = float(np.linalg.norm(v))
    if n > params.max_speed:
        v *= params.max_speed / n
    return v


def test_face_velocity_gives_the_bits_of_its_reference_formula():
    """The per-step overheads cut (Python floats, no norm when clearly
    below max_speed): the same bits as the numpy formula, on random
    inputs, NaNs and speeds at the limit."""
    params = dut.FaceVelocityParams()
    rng = np.random.default_rng(3)
    for it in range(3000):
        rel, rate = rng.normal(0, 1, 3), rng.normal(0, 1.5, 3)
        flow, climb, yaw_rate = rng.normal(0, 1, 2), rng.normal(), rng.normal()
        if it % 11 == 0:
            rate[1] = math.nan
        if it % 7 == 0:  # exactly at max_speed
            v = _face_velocity_before(rel, rate, flow, climb, yaw_rate,
                                      dut.FaceVelocityParams(max_speed=1e9))
            rate = rate * 1.0
            rate[0] += params.max_speed * v[0] / max(
                np.linalg.norm(v), 1e-9) - v[0]
        np.testing.assert_array_equal(
            dut.face_velocity(rel, rate, flow, climb, yaw_rate, params),
            _face_velocity_before(rel, rate, flow, climb, yaw_rate, params))
