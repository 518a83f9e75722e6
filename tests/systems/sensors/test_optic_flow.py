"""Optic flow: 60 Hz, body-frame horizontal velocity, noise std."""

import numpy as np
from pydrake.systems.analysis import Simulator

from uavlab.systems.sensors import optic_flow as dut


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


def test_plain_float_flow_gives_the_bits_of_the_matrix_product():
    """`optic_flow_measurement`'s plain-float R^T v equals numpy's
    ``rotation_matrix(...).T @ v`` bit for bit (tolerance 0) on random
    states (the same sums as this machine's matmul, left to right)."""
    import numpy as np

    from uavlab.systems.sensors.kinematics import rotation_matrix
    from uavlab.systems.sensors.optic_flow import (
        OpticFlowParams,
        optic_flow_measurement,
    )

    params = OpticFlowParams()
    rng = np.random.default_rng(11)
    for _ in range(20000):
        x = rng.normal(0.0, 2.0, 12)
        noise = rng.normal(0.0, 1.0, 2)
        v_B = rotation_matrix(float(x[3]), float(x[4]), float(x[5])).T \
            @ x[6:9]
        std = params.std_at(float(x[2]))
        want = (v_B[0] + std * noise[0], v_B[1] + std * noise[1])
        got = optic_flow_measurement(x, noise, params)
        assert np.array(got).view(np.uint64).tolist() == \
            np.array(want).view(np.uint64).tolist()
