"""Tests of the AR.Drone plant with its internal autopilot (ch. 2.2.1)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.systems.plants import ardrone as dut

P = dut.ArDroneParams()
HOVER = [0.0] * 12
HOVER[2] = 1.0

# (name, command, state index, documented 90 % time [s], overshoot bound)
STEPS = [
    ("roll", (0.15, 0.0, 0.0, 0.0), 3, 0.35, 0.02),
    ("pitch", (0.0, -0.15, 0.0, 0.0), 4, 0.35, 0.02),
    ("vz", (0.0, 0.0, 0.5, 0.0), 8, 0.65, 0.02),
    ("yaw_rate", (0.0, 0.0, 0.0, -1.5), 11, 0.30, 0.02),
]


def test_ports_and_no_feedthrough():
    drone = dut.ArDrone()
    assert drone.GetInputPort("command").size() == 4
    assert drone.GetInputPort("external_force").size() == 3
    assert drone.GetOutputPort("state").size() == 12
    assert drone.GetOutputPort("thrust_torque").size() == 4
    state = drone.GetOutputPort("state").get_index()
    for i in range(drone.num_input_ports()):
        assert not drone.HasDirectFeedthrough(i, state)
    # thrust_torque is the autopilot's answer to the current command
    assert drone.HasDirectFeedthrough(
        drone.GetInputPort("command").get_index(),
        drone.GetOutputPort("thrust_torque").get_index())


def test_thrust_torque_is_the_autopilots():
    x0 = np.zeros(12)
    x0[2] = 1.0
    drone = dut.ArDrone(initial_state=x0)
    ctx = drone.CreateDefaultContext()
    drone.GetInputPort("command").FixValue(ctx, [0.0, 0.0, 0.0, 0.0])
    tt = drone.GetOutputPort("thrust_torque").Eval(ctx)
    np.testing.assert_allclose(tt, [P.mass * P.gravity, 0, 0, 0])
    drone.GetInputPort("command").FixValue(ctx, [0.1, 0.0, 0.5, 0.0])
    tt = drone.GetOutputPort("thrust_torque").Eval(ctx)
    assert tt[0] > P.mass * P.gravity and tt[1] > 0.0


def test_mass_and_body_reuse_the_quadrotor_core():
    body = P.body()
    assert body.mass == 0.42
    assert body.inertia == P.inertia


@pytest.mark.parametrize("name,command,index,t90_max,overshoot", STEPS)
def test_autopilot_tracks_steps_within_limits(
    name, command, index, t90_max, overshoot
):
    model = dut.ArDroneModel(P)
    target = next(c for c in command if c != 0.0)
    x, t90, peak = list(HOVER), None, 0.0
    for k in range(1, 301):
        x = model.step(x, command)
        v = x[index] / target
        peak = max(peak, v)
        if t90 is None and v >= 0.9:
            t90 = 0.01 * k
    assert t90 is not None and t90 <= t90_max, (name, t90)
    assert peak <= 1.0 + overshoot, (name, peak)
    assert x[index] == pytest.approx(target, rel=1e-3)


def test_limits_clip_commands():
    model = dut.ArDroneModel(P)
    x = list(HOVER)
    for _ in range(300):
        x = model.step(x, (1.0, -1.0, 5.0, 0.0))
    assert x[3] == pytest.approx(P.euler_angle_max, rel=1e-3)
    assert x[4] == pytest.approx(-P.euler_angle_max, rel=1e-3)
    assert x[8] <= P.control_vz_max + 1e-9
    x = list(HOVER)
    for _ in range(300):
        x = model.step(x, (0.0, 0.0, 0.0, 10.0))
    assert x[11] == pytest.approx(P.control_yaw, rel=1e-3)
    assert dut.clip_command((0.5, -0.5, -3.0, -9.0), P) == (
        P.euler_angle_max,
        -P.euler_angle_max,
        -P.control_vz_max,
        -P.control_yaw,
    )


def test_nan_command_is_safe():
    assert dut.clip_command((math.nan, 0.1, math.nan, math.nan), P) == (
        0.0,
        0.1,
        0.0,
        0.0,
    )


def test_altitude_ceiling():
    model = dut.ArDroneModel(P)
    x = list(HOVER)
    x[2] = P.altitude_max - 0.05
    for _ in range(500):
        x = model.step(x, (0.0, 0.0, P.control_vz_max, 0.0))
    assert x[2] < P.altitude_max + 0.1


def test_pitch_forward_flies_forward_and_roll_positive_flies_right():
    model = dut.ArDroneModel(P)
    x = list(HOVER)
    for _ in range(100):
        x = model.step(x, (0.0, 0.1, 0.0, 0.0))
    assert x[6] > 0.5 and abs(x[7]) < 1e-9
    x = list(HOVER)
    for _ in range(100):
        x = model.step(x, (0.1, 0.0, 0.0, 0.0))
    assert x[7] < -0.5  # body y is left: positive roll goes right (-y)


def test_landed_stays_on_floor_and_takes_off_on_climb():
    drone = dut.ArDrone()
    ctx = drone.CreateDefaultContext()
    port = drone.GetInputPort("command")
    port.FixValue(ctx, np.array([0.1, 0.0, -0.5, 0.0]))
    sim = Simulator(drone, ctx)
    sim.AdvanceTo(1.0)
    x = drone.GetOutputPort("state").Eval(ctx)
    assert x[2] == 0.0 and np.all(np.abs(x[6:8]) < 1e-12)
    assert abs(x[3]) < 1e-9  # the floor keeps it level
    port.FixValue(ctx, np.array([0.0, 0.0, 0.5, 0.0]))
    sim.AdvanceTo(3.0)
    x = drone.GetOutputPort("state").Eval(ctx)
    assert 0.7 < x[2] < 1.0 and x[8] == pytest.approx(0.5, rel=1e-2)


def test_system_matches_model_and_takes_external_force():
    x0 = np.array(HOVER)
    drone = dut.ArDrone(initial_state=x0)
    ctx = drone.CreateDefaultContext()
    u = np.array([0.05, -0.02, 0.1, 0.3])
    f = np.array([0.42, 0.0, 0.0])
    drone.GetInputPort("command").FixValue(ctx, u)
    drone.GetInputPort("external_force").FixValue(ctx, f)
    sim = Simulator(drone, ctx)
    sim.AdvanceTo(0.1)
    model = dut.ArDroneModel(P)
    x = list(x0)
    for _ in range(10):
        x = model.step(x, u.tolist(), f.tolist())
    np.testing.assert_allclose(
        drone.GetOutputPort("state").Eval(ctx), x, atol=1e-14
    )
    # The 1 m/s^2 push shows in x (no tilt toward x was commanded).
    x_no_wind = list(x0)
    for _ in range(10):
        x_no_wind = model.step(x_no_wind, u.tolist())
    assert x[6] - x_no_wind[6] == pytest.approx(0.1, rel=1e-6)


def test_rejects_bad_params():
    with pytest.raises(ValueError, match="euler_angle_max"):
        dut.ArDroneParams(euler_angle_max=0.7)
    with pytest.raises(ValueError, match="substeps"):
        dut.ArDroneParams(substeps=0)
