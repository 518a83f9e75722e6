"""IMU: rate, noise statistics, slow bias, specific force, determinism."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.config import ConfigError
from uavlab.systems.sensors import imu as dut
from uavlab.systems.sensors import kinematics


def sample(system, x, duration, ports):
    context = system.CreateDefaultContext()
    system.GetInputPort("state").FixValue(context, x)
    sim = Simulator(system, context)
    period = system.params.period
    out = {p: [] for p in ports}
    n = int(round(duration / period))
    for k in range(n):
        sim.AdvanceTo(k * period + 0.5 * period)
        for p in ports:
            out[p].append(system.GetOutputPort(p).Eval(context).copy())
    return {p: np.array(v) for p, v in out.items()}


def hover_state():
    x = np.zeros(12)
    x[2] = 3.0
    x[3], x[4], x[5] = 0.1, -0.05, 0.7
    return x


def test_ports():
    s = dut.Imu()
    assert s.GetInputPort("state").size() == 12
    for name in ("rpy", "angular_velocity", "euler_rates", "acceleration"):
        assert s.GetOutputPort(name).size() == 3


def test_rate_is_200_hz():
    s = dut.Imu()
    out = sample(s, hover_state(), 0.1, ["rpy"])
    # one new sample per half period probe: all 20 values differ
    assert len(np.unique(out["rpy"][:, 0])) == 20
    context = s.CreateDefaultContext()
    s.GetInputPort("state").FixValue(context, hover_state())
    sim = Simulator(s, context)
    sim.AdvanceTo(1.0 - 1e-9)
    assert s.ticks(context) == 200


def test_noise_statistics_and_slow_bias():
    p = dut.ImuParams(seed=11)
    x = hover_state()
    out = sample(dut.Imu(p), x, 10.0, ["rpy", "angular_velocity"])
    err = out["rpy"] - x[3:6]
    # over 10 s the 300 s bias barely moves: the spread is the white noise
    assert np.allclose(err.std(axis=0), p.rpy_noise_std, rtol=0.1)
    gyro_err = out["angular_velocity"]
    assert np.allclose(gyro_err.std(axis=0), p.gyro_noise_std, rtol=0.1)
    # the bias is a slow offset: means of the first and last second agree
    first, last = err[:200].mean(axis=0), err[-200:].mean(axis=0)
    assert np.all(np.abs(first - last) < 4 * p.rpy_noise_std / 14 + 3e-3)


def test_bias_varies_over_minutes():
    p = dut.ImuParams(seed=3, rpy_noise_std=0.0, rpy_bias_tau_s=20.0)
    model = dut.ImuModel(p)
    bias = model.initial_bias()
    b = []
    x = hover_state()
    for k in range(200 * 200):
        *_, bias = model.step(x, x[6:9], bias, k)
        b.append(bias[:3].copy())
    b = np.array(b)
    assert np.allclose(b.std(axis=0), p.rpy_bias_std, rtol=0.4)
    # strongly correlated over one tick, decorrelated over minutes
    assert np.abs(np.diff(b, axis=0)).max() < 0.05 * p.rpy_bias_std * 10


def test_accelerometer_reads_gravity_at_hover_and_turns_with_body():
    p = dut.ImuParams(accel_noise_std=0.0, accel_bias_std=0.0, seed=1)
    x = hover_state()
    out = sample(dut.Imu(p), x, 0.05, ["acceleration"])
    R = kinematics.rotation_matrix(*x[3:6])
    expected = R.T @ np.array([0, 0, 9.81])
    assert np.allclose(out["acceleration"][-1], expected, atol=1e-9)


def test_euler_rates_round_trip():
    phi, theta = 0.3, -0.2
    rates = (0.1, -0.4, 0.7)
    pqr = kinematics.euler_rates_to_body_rates(phi, theta, *rates)
    back = kinematics.body_rates_to_euler_rates(phi, theta, *pqr)
    assert np.allclose(back, rates)


def test_same_seed_same_output_other_seed_differs():
    x = hover_state()
    a = sample(dut.Imu(dut.ImuParams(seed=5)), x, 0.2, ["rpy"])["rpy"]
    b = sample(dut.Imu(dut.ImuParams(seed=5)), x, 0.2, ["rpy"])["rpy"]
    c = sample(dut.Imu(dut.ImuParams(seed=6)), x, 0.2, ["rpy"])["rpy"]
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_bad_params():
    with pytest.raises(ConfigError, match="rate_hz"):
        dut.ImuParams(rate_hz=0)
    with pytest.raises(ConfigError, match="gyro_noise_std"):
        dut.ImuParams(gyro_noise_std=math.nan)
