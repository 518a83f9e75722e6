"""Ultrasonic (15.24-645 cm, 2.54 cm) and barometer altitude sensors."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.config import ConfigError
from uavlab.systems.sensors import altimeter as dut


def run(system, x, duration):
    context = system.CreateDefaultContext()
    system.GetInputPort("state").FixValue(context, x)
    sim = Simulator(system, context)
    period = system.params.period
    out = []
    for k in range(int(round(duration / period))):
        sim.AdvanceTo(k * period + 0.5 * period)
        out.append((system.GetOutputPort("altitude").Eval(context)[0],
                    system.GetOutputPort("valid").Eval(context)[0]))
    return np.array(out), context


def state_at(z, phi=0.0, theta=0.0):
    x = np.zeros(12)
    x[2], x[3], x[4] = z, phi, theta
    return x


def test_rate_quantisation_and_noise():
    s = dut.UltrasonicAltimeter()
    out, context = run(s, state_at(3.0), 5.0)
    assert len(out) == 100  # 20 Hz
    assert np.all(out[:, 1] == 1)
    steps = out[:, 0] / 0.0254
    assert np.allclose(steps, np.round(steps), atol=1e-9)
    assert abs(out[:, 0].mean() - 3.0) < 0.01
    assert 0.01 < out[:, 0].std() < 0.04


@pytest.mark.parametrize("z", [0.05, 0.1, 6.6, 10.0])
def test_out_of_range_is_invalid_nan(z):
    out, _ = run(dut.UltrasonicAltimeter(), state_at(z), 0.5)
    assert np.all(out[:, 1] == 0) and np.all(np.isnan(out[:, 0]))


def test_in_range_limits():
    p = dut.UltrasonicParams(noise_std=0.0)
    assert dut.ultrasonic_range(0.2, 0, 0, 0.0, p)[1]
    assert dut.ultrasonic_range(6.4, 0, 0, 0.0, p)[1]


def test_flat_ground_slant_range():
    p = dut.UltrasonicParams(noise_std=0.0, resolution=0.0)
    r, ok = dut.ultrasonic_range(2.0, 0.2, 0.1, 0.0, p)
    assert ok and abs(r - 2.0 / (math.cos(0.2) * math.cos(0.1))) < 1e-12
    _, ok = dut.ultrasonic_range(2.0, math.radians(50), 0.0, 0.0, p)
    assert not ok


def test_barometer_noise_and_bias():
    p = dut.BarometerParams(seed=2, bias_tau_s=1e9)
    out, _ = run(dut.Barometer(p), state_at(12.0), 20.0)
    assert np.all(out[:, 1] == 1)
    assert abs(out[:, 0].std() - p.noise_std) < 0.05
    bias = out[:, 0].mean() - 12.0
    assert abs(bias) > 0.01 and abs(bias) < 4 * p.bias_std


def test_bad_params():
    with pytest.raises(ConfigError, match="max_range"):
        dut.UltrasonicParams(max_range=0.1)
