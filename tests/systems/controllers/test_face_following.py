import math

import numpy as np
import pytest

import uavlab.systems.controllers.face_following as dut

P = dut.FaceFollowingParams()


def cmd(rel=(0.0, 2.0, 0.0), vel=(0.0, 0.0), zd=0.0, psi=0.0, psid=0.0):
    return dut.face_following_command(rel, vel, zd, psi, psid, P)


def test_at_the_set_point_it_hovers():
    assert cmd() == pytest.approx((0.0, 0.0, 0.0, 0.0))


def test_signs_follow_the_face():
    phi, theta, zdot, _ = cmd(rel=(0.0, 2.5, 0.0))
    assert theta > 0 and phi == pytest.approx(0.0)  # farther: pitch forward
    assert cmd(rel=(0.0, 1.5, 0.0))[1] < 0  # too close: back off
    # Face on the image's right (x_w > 0) = body -y: phi_d > 0 flies -y.
    assert cmd(rel=(0.3, 2.0, 0.0))[0] > 0
    assert cmd(rel=(0.0, 2.0, 0.2))[2] > 0  # face above: climb
    assert cmd(rel=(0.0, 2.0, -0.2))[2] < 0


def test_damping_opposes_the_measured_speeds():
    assert cmd(vel=(0.5, 0.0))[1] < 0  # moving forward: pitch back
    assert cmd(vel=(0.0, 0.5))[0] > 0  # moving left: roll to -y
    assert cmd(zd=0.5)[2] < 0


def test_body_frame_commands_do_not_depend_on_yaw():
    a = cmd(rel=(0.2, 2.4, 0.1), vel=(0.1, -0.2))
    b = cmd(rel=(0.2, 2.4, 0.1), vel=(0.1, -0.2), psi=0.7)
    assert b[:3] == pytest.approx(a[:3])
    assert b[3] < 0  # yaw back to psi_d = 0 (5.14)


def test_matches_the_pd_law_in_closed_form():
    g = P.pd
    phi, theta, zdot, _ = cmd(rel=(0.1, 2.3, 0.05), vel=(0.2, -0.1), zd=0.1)
    assert theta == pytest.approx((g.k_px * 0.3 - g.k_dx * 0.2) / g.gravity)
    assert phi == pytest.approx(-(g.k_py * -0.1 - g.k_dy * -0.1) / g.gravity)
    assert zdot == pytest.approx(g.k_pz * 0.05 - g.k_dz * 0.1)


def test_nan_relative_position_commands_no_motion():
    assert cmd(rel=(math.nan, math.nan, math.nan)) == pytest.approx(
        (0.0, 0.0, 0.0, 0.0))


def test_system_updates_the_held_command():
    system = dut.FaceFollowingController(P)
    context = system.CreateDefaultContext()
    system.GetInputPort("relative_position").FixValue(context, [0, 2.5, 0])
    system.GetInputPort("velocity_body").FixValue(context, [0, 0])
    system.GetInputPort("altitude_rate").FixValue(context, [0])
    system.GetInputPort("imu_rpy").FixValue(context, np.zeros(3))
    system.GetInputPort("imu_euler_rates").FixValue(context, np.zeros(3))
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.get_vector().get_value() == pytest.approx(
        cmd(rel=(0, 2.5, 0)))


def test_bad_distance_names_the_field():
    from uavlab.config import ConfigError

    with pytest.raises(ConfigError, match="distance"):
        dut.FaceFollowingParams(distance=0.0)


def test_face_velocity_is_the_reference_velocity_of_the_pd():
    g = P.pd
    # Zero or None: the thesis's PD, bit for bit.
    assert dut.face_following_command((0.1, 2.3, 0.05), (0.2, -0.1), 0.1,
                                      0.4, 0.0, P, (0.0, 0.0, 0.0)) == \
        dut.face_following_command((0.1, 2.3, 0.05), (0.2, -0.1), 0.1, 0.4,
                                   0.0, P)
    # A face moving with the drone (same velocity): no tilt, and the climb
    # rate command (5.15) is the face's climb rate.
    phi, theta, zdot, _ = dut.face_following_command(
        (0.0, 2.0, 0.0), (0.3, 0.2), 0.1, 0.7, 0.0, P, (-0.2, 0.3, 0.1))
    assert (phi, theta, zdot) == pytest.approx((0.0, 0.0, 0.1), abs=1e-12)
    # A face walking to the image's right (x_w' > 0, body -y) at 0.25 m/s,
    # the drone still: roll towards it by k_d v / g.
    phi, theta, _, _ = dut.face_following_command(
        (0.0, 2.0, 0.0), (0.0, 0.0), 0.0, 0.0, 0.0, P, (0.25, 0.0, 0.0))
    assert phi == pytest.approx(g.k_dy * 0.25 / g.gravity)
    assert theta == pytest.approx(0.0)
    # NaN: ignored.
    assert dut.face_following_command(
        (0.0, 2.0, 0.0), (0.0, 0.0), 0.0, 0.0, 0.0, P,
        (math.nan, 0.0, 0.0)) == pytest.approx((0.0, 0.0, 0.0, 0.0))


def test_system_reads_the_optional_face_velocity():
    system = dut.FaceFollowingController(P)
    context = system.CreateDefaultContext()
    for name, value in (("relative_position", [0, 2.0, 0]),
                        ("velocity_body", [0, 0]), ("altitude_rate", [0]),
                        ("imu_rpy", np.zeros(3)),
                        ("imu_euler_rates", np.zeros(3))):
        system.GetInputPort(name).FixValue(context, value)
    system.GetInputPort("face_velocity").FixValue(context, [0.25, 0, 0])
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.get_vector().get_value()[0] == pytest.approx(
        P.pd.k_dy * 0.25 / P.pd.gravity)
