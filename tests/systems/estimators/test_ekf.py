"""EKF (3.5)-(3.15): closed-form KF agreement, PSD, NaN and outages."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.systems.estimators import ekf as dut
from uavlab.systems.estimators.fusion_system import FusionParams, Measurements
from tests.systems.estimators.fusion_helpers import (
    MASS,
    G,
    fix_hover_inputs,
    model,
    sensor_noise,
)


def test_linear_gaussian_case_matches_closed_form_kalman_filter():
    """With T = 0 the process (3.13) is affine and GPS/IMU/baro are linear:
    the EKF must equal the textbook Kalman filter."""
    m = model()
    params = FusionParams()
    q = dut.ekf_process_noise(params)
    core = dut.EkfCore(m, q)
    rng = np.random.default_rng(0)
    chi = np.zeros(12)
    chi[2] = 3.0
    P = np.diag(params.initial_std() ** 2)
    x_kf, P_kf = chi.copy(), P.copy()
    dt = 0.01
    A = np.eye(12)
    A[0:3, 3:6] = A[6:9, 9:12] = dt * np.eye(3)
    b = np.zeros(12)
    b[5] = -G * dt
    blocks = ("rpy", "rates", "baro", "gps")
    H = np.zeros((10, 12))
    H[0:3, 6:9] = H[3:6, 9:12] = np.eye(3)
    H[6, 2] = 1.0
    H[7:10, 0:3] = np.eye(3)
    std = np.r_[[0.01] * 3, [0.02] * 3, 0.5, 2.0, 2.0, 3.0]
    for k in range(200):
        z = rng.normal(0, 1, 10) * std + H @ x_kf
        meas = Measurements(blocks, z, std)
        chi, P = core.step(chi, P, 0.0, np.zeros(3), meas)
        # textbook KF
        x_kf = A @ x_kf + b
        P_kf = A @ P_kf @ A.T + np.diag(q)
        S = H @ P_kf @ H.T + np.diag(std**2)
        K = P_kf @ H.T @ np.linalg.inv(S)
        x_kf = x_kf + K @ (z - H @ x_kf)
        P_kf = (np.eye(12) - K @ H) @ P_kf
    assert np.allclose(chi, x_kf, atol=1e-8)
    assert np.allclose(P, P_kf, atol=1e-10)


@pytest.mark.parametrize("step", ["reference", "tick"])
def test_covariance_stays_symmetric_positive_definite_over_a_long_run(step):
    """The numpy step and `EkfCore.tick` (the native kernel when built)."""
    m = model()
    core = dut.EkfCore(m, dut.ekf_process_noise(FusionParams()))
    rng = np.random.default_rng(1)
    chi = np.zeros(12)
    chi[2] = 3.0
    P = np.diag(FusionParams().initial_std() ** 2)
    all_blocks = ("rpy", "rates", "flow", "range", "gps")
    sizes = {"rpy": 3, "rates": 3, "flow": 2, "range": 1, "gps": 3}
    stds = {"rpy": 0.01, "rates": 0.011, "flow": 0.1, "range": 0.02,
            "gps": 5.0}
    for k in range(30000):  # 300 s at 100 Hz, GPS lost for 60 s
        blocks = [b for b in all_blocks
                  if not (b == "gps" and 10000 <= k < 16000)
                  and not (b == "flow" and k % 5 > 2)]
        z = np.concatenate([m.h(chi, (b,))[0] + rng.normal(
            0, stds[b], sizes[b]) for b in blocks])
        std = np.concatenate([np.full(sizes[b], stds[b]) for b in blocks])
        args = (chi, P, MASS * G, rng.normal(0, 0.1, 3),
                Measurements(tuple(blocks), z, std))
        if step == "tick":
            chi, P, _ = core.tick(*args)
        else:
            chi, P = core.step(*args)
        if k % 1000 == 0:
            assert np.array_equal(P, P.T)
            eig = np.linalg.eigvalsh(P)
            assert eig.min() > 0
            assert eig.min() > 1e-12 * eig.max()  # well above round-off
    assert np.all(np.isfinite(chi))


def test_range_is_left_out_where_the_sonar_cannot_see_the_ground():
    m = model()
    core = dut.EkfCore(m, dut.ekf_process_noise(FusionParams()),
                       range_max_tilt=math.radians(40.0))
    meas = Measurements(("rpy", "range", "gps"),
                        np.array([0.1, 0.2, 0.3, 3.5, 1.0, 2.0, 3.0]),
                        np.array([0.01] * 3 + [0.02] + [5.0] * 3))
    chi = np.zeros(12)
    chi[2] = 3.0
    chi[6] = math.radians(30.0)
    assert core.usable(chi, meas) is meas  # level enough, ground below
    chi[7] = math.radians(35.0)  # cos 30 cos 35 < cos 40: past the beam
    out = core.usable(chi, meas)
    assert out.blocks == ("rpy", "gps")
    assert np.array_equal(out.z, [0.1, 0.2, 0.3, 1.0, 2.0, 3.0])
    assert np.array_equal(out.std, [0.01] * 3 + [5.0] * 3)
    chi[6] = chi[7] = 0.0
    chi[2] = -1.0  # the ground above the drone
    assert core.usable(chi, meas).blocks == ("rpy", "gps")
    chi[2] = 13.0  # beyond twice the sonar's 6.45 m
    assert core.usable(chi, meas).blocks == ("rpy", "gps")
    chi[2] = 12.8
    assert core.usable(chi, meas) is meas
    # the update without the range equals an update on the rest
    P = np.diag(FusionParams().initial_std() ** 2)
    a = core.update(chi, P, meas)
    b = core.update(chi, P, core.usable(chi, meas))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def make_filter(gps_between_fixes="dead_reckoning"):
    x0 = np.zeros(12)
    x0[2] = 3.0
    noise = sensor_noise()
    f = dut.ExtendedKalmanFilter(
        model=model(), noise=noise,
        params=FusionParams(gps_between_fixes=gps_between_fixes),
        initial_state=x0)
    ctx = f.CreateDefaultContext()
    fix_hover_inputs(f, ctx)
    return f, ctx


def test_ports():
    f, _ = make_filter()
    for name, size in (("estimated_state", 12), ("position", 3),
                       ("covariance", 144)):
        assert f.GetOutputPort(name).size() == size


def test_nan_measurements_never_poison_the_state():
    f, ctx = make_filter()
    sim = Simulator(f, ctx)
    sim.AdvanceTo(1.0)
    f.GetInputPort("position_fix").FixValue(ctx, [math.nan, 0.0, 3.0])
    f.GetInputPort("imu_rpy").FixValue(ctx, [math.nan, 0.0, 0.0])
    f.GetInputPort("optic_flow").FixValue(ctx, [math.nan, math.inf])
    f.GetInputPort("altitude").FixValue(ctx, [math.nan])
    f.GetInputPort("thrust_torque").FixValue(ctx, [math.nan, 0, 0, 0])
    sim.AdvanceTo(3.0)
    x = f.GetOutputPort("estimated_state").Eval(ctx)
    P = f.GetOutputPort("covariance").Eval(ctx)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
    assert np.allclose(x[0:3], [0, 0, 3], atol=0.2)


def test_gps_invalid_for_60_s():
    var = {}
    for mode in ("skip", "dead_reckoning"):
        f, ctx = make_filter(mode)
        sim = Simulator(f, ctx)
        sim.AdvanceTo(5.0)
        var_before = f.GetOutputPort("covariance").Eval(ctx)[0]
        f.GetInputPort("position_fix_valid").FixValue(ctx, [0.0])
        f.GetInputPort("position_fix").FixValue(ctx, [math.nan] * 3)
        sim.AdvanceTo(65.0)
        x = f.GetOutputPort("estimated_state").Eval(ctx)
        var_after = f.GetOutputPort("covariance").Eval(ctx)[0]
        assert np.all(np.isfinite(x))
        # hovering with zero optic flow: dead reckoning holds the position
        assert np.allclose(x[0:3], [0, 0, 3], atol=0.5)
        var[mode] = (var_before, var_after)
        # the fix comes back, slightly off: the filter moves towards it
        f.GetInputPort("position_fix_valid").FixValue(ctx, [1.0])
        f.GetInputPort("position_fix").FixValue(ctx, [3.0, 0.0, 3.0])
        sim.AdvanceTo(75.0)
        assert f.GetOutputPort("position").Eval(ctx)[0] > x[0] + 0.05
    # without fixes the uncertainty grows; the (3.15) pseudo-fix, fed at
    # every tick, keeps it (over-confidently) bounded
    assert var["skip"][1] > 1.1 * var["skip"][0]
    assert var["dead_reckoning"][1] < var["skip"][1]
