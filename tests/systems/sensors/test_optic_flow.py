"""Optic flow: 60 Hz, body-frame horizontal velocity, noise std."""

import numpy as np
from pydrake.systems.analysis import Simulator

from systems.sensors import optic_flow as dut


def test_rate_and_body_frame_velocity():
    p = dut.OpticFlowParams(noise_std=0.0)
    s = dut.OpticFlow(p)
    assert s.GetOutputPort("velocity_body").size() == 2
    context = s.CreateDefaultContext()
    x = np.zeros(12)
    x[2] = 2.0
    x[5] = np.pi / 2  # yawed 90 deg: world +x is body -y
    x[6] = 1.5
    s.GetInputPort("state").FixValue(context, x)
    sim = Simulator(s, context)
    sim.AdvanceTo(1.0 - 1e-9)
    assert context.get_discrete_state(s._tick).GetAtIndex(0) == 60
    v = s.GetOutputPort("velocity_body").Eval(context)
    assert np.allclose(v, [0.0, -1.5], atol=1e-12)


def test_noise_statistics_and_height_scaling():
    p = dut.OpticFlowParams(noise_std=0.1, noise_std_per_m=0.05, seed=3)
    s = dut.OpticFlow(p)
    x = np.zeros(12)
    x[2] = 4.0
    x[7] = 0.5
    samples = np.array([
        dut.optic_flow_measurement(x, s.noise.row(k), p) for k in range(4000)
    ])
    assert np.allclose(samples.mean(axis=0), [0.0, 0.5], atol=0.02)
    assert np.allclose(samples.std(axis=0), p.std_at(4.0), rtol=0.06)
    assert abs(p.std_at(4.0) - 0.3) < 1e-12
