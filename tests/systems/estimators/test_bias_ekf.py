"""Bias EKF: a slow GPS offset goes into the bias, not into the position."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.systems.estimators import bias_ekf as dut
from uavlab.systems.estimators.ekf import ExtendedKalmanFilter
from uavlab.systems.estimators.fusion_system import FusionParams
from uavlab.systems.sensors.gps import GpsNoise
from tests.systems.estimators.fusion_helpers import (
    MASS,
    G,
    J,
    fix_hover_inputs,
    model,
    sensor_noise,
)

GPS = GpsNoise(total_std=(5.2, 5.2, 8.4), white_std=(0.7, 0.7, 1.1),
               bias_std=(5.2, 5.2, 8.3), bias_tau_s=120.0)


def test_requires_bias_states():
    with pytest.raises(ValueError, match="bias"):
        dut.BiasExtendedKalmanFilter(
            model=model(), noise=sensor_noise(GPS.white_std),
            gps=GPS, initial_state=np.zeros(12))


def test_constant_gps_offset_is_absorbed_by_the_bias():
    """Hovering at (0, 0, 3) from a known take-off point, the GPS reads
    8 m east: the bias EKF keeps the position and estimates the bias; the
    white-noise EKF walks to the GPS."""
    x0 = np.zeros(12)
    x0[2] = 3.0
    offset_fix = [8.0, 0.0, 3.0]
    bias_filter = dut.BiasExtendedKalmanFilter(
        model=dut.bias_model(MASS, G, J, 0.01, GPS),
        noise=sensor_noise(GPS.white_std), gps=GPS, initial_state=x0)
    # a 0.5 m prior (the default's 5 cm slows the walk: 4.8 m in 30 s)
    plain = ExtendedKalmanFilter(model=model(),
                                 noise=sensor_noise(GPS.total_std),
                                 params=FusionParams(initial_position_std=0.5),
                                 initial_state=x0)
    out = {}
    for name, f in (("bias", bias_filter), ("plain", plain)):
        assert f.GetOutputPort("covariance").size() == 144  # kinematic
        ctx = f.CreateDefaultContext()
        fix_hover_inputs(f, ctx, offset_fix)
        sim = Simulator(f, ctx)
        rng = np.random.default_rng(1)
        for k in range(150):  # a new noisy fix every 0.2 s for 30 s
            fix = np.array(offset_fix) + 0.5 * rng.standard_normal(3)
            f.GetInputPort("position_fix").FixValue(ctx, fix)
            sim.AdvanceTo(0.2 * (k + 1))
        out[name] = (f.GetOutputPort("position").Eval(ctx).copy(), f, ctx)
    pos_b, f_b, ctx_b = out["bias"]
    assert np.linalg.norm(pos_b - [0, 0, 3]) < 1.0
    bias = f_b.GetOutputPort("gps_bias").Eval(ctx_b)
    assert abs(bias[0] - 8.0) < 1.0
    pos_p = out["plain"][0]
    assert pos_p[0] > 5.0  # followed the GPS


def test_bias_covariance_is_psd():
    x0 = np.zeros(12)
    x0[2] = 3.0
    f = dut.BiasExtendedKalmanFilter(
        model=dut.bias_model(MASS, G, J, 0.01, GPS),
        noise=sensor_noise(GPS.white_std), gps=GPS, initial_state=x0)
    ctx = f.CreateDefaultContext()
    fix_hover_inputs(f, ctx, [1.0, -2.0, 4.0])
    Simulator(f, ctx).AdvanceTo(5.0)
    P = ctx.get_discrete_state(f._P).value().reshape(15, 15)  # with bias
    assert np.allclose(P, P.T) and np.linalg.eigvalsh(P).min() > 0


def _q_of(bias_params, fusion):
    x0 = np.zeros(12)
    x0[2] = 3.0
    f = dut.BiasExtendedKalmanFilter(
        model=dut.bias_model(MASS, G, J, fusion.period, GPS),
        noise=sensor_noise(GPS.white_std), gps=GPS, params=fusion,
        bias_params=bias_params, initial_state=x0)
    return np.diag(f.core.Q)


def test_own_process_noise_overrides_the_shared_one():
    """BiasEkfParams' fields replace FusionParams' on their rows of Q
    (per step: std^2 Ts), the vertical acceleration row apart; the rest
    (angles, the GPS bias) is untouched."""
    fusion = FusionParams(rate_hz=50.0)
    dt = fusion.period
    own = dut.BiasEkfParams(position_noise_std=0.007, accel_noise_std=0.1,
                            vertical_accel_noise_std=0.03,
                            angular_accel_noise_std=2.0)
    q = _q_of(own, fusion)
    assert q[0:3] == pytest.approx([0.007**2 * dt] * 3)
    assert q[3:5] == pytest.approx([0.1**2 * dt] * 2)
    assert q[5] == pytest.approx(0.03**2 * dt)
    assert q[6:9] == pytest.approx([fusion.angle_noise_std**2 * dt] * 3)
    assert q[9:12] == pytest.approx([2.0**2 * dt] * 3)
    shared = _q_of(dut.BiasEkfParams(None, None, None, None), fusion)
    assert shared[0:12] == pytest.approx(fusion.process_noise_std() ** 2)
    assert q[12:15] == pytest.approx(shared[12:15])  # Gauss-Markov bias


def test_negative_process_noise_is_a_config_error():
    from uavlab.systems.validation import ConfigError
    with pytest.raises(ConfigError, match="position_noise_std"):
        dut.BiasEkfParams(position_noise_std=-0.01)
