"""Visual EKF: scaled SLAM pose + IMU + ultrasonic + optic flow (section 4.2)."""

import math

import numpy as np
import pytest

from systems.estimators import visual_ekf as dut

RATE = 60.0
LAMBDA = 2.7  # true metres per map unit


def truth(t):
    """Take-off climb, then a lemniscate 3 m long (Gerono) at 1.2 m."""
    w = 2 * math.pi / 12.0
    climb = min(t / 2.0, 1.0)
    s = max(t - 2.0, 0.0)
    p = np.array([1.5 * math.sin(w * s), 0.75 * math.sin(2 * w * s),
                  0.4 + 0.8 * climb])
    rpy = np.array([0.05 * math.sin(2 * w * s), -0.08 * math.cos(w * s),
                    0.3 + 0.1 * math.sin(w * s)])
    return p, rpy


def velocity(t, h=1e-4):
    return (truth(t + h)[0] - truth(t - h)[0]) / (2 * h)


def camera_in_map(t, t0, ekf):
    """The SLAM's pose output for the image at t: map frame M = camera at t0."""
    p0, rpy0 = truth(t0)
    p, rpy = truth(t)
    R_WC0 = dut.rotation_rpy(*rpy0) @ ekf.R_BC
    p_WC0 = p0 + dut.rotation_rpy(*rpy0) @ ekf.p_BC
    R_WC = dut.rotation_rpy(*rpy) @ ekf.R_BC
    p_WC = p + dut.rotation_rpy(*rpy) @ ekf.p_BC
    return R_WC0.T @ (p_WC - p_WC0) / LAMBDA, R_WC0.T @ R_WC


def simulate(duration=30.0, lost=(14.0, 18.0), seed=0, visual_rate=15.0,
             yaw_bias=0.03, params=None):
    rng = np.random.default_rng(seed)
    ekf = dut.VisualEkf(params or dut.VisualEkfParams())
    p_init, rpy_init = truth(0.0)
    s = ekf.new_state(p_init, yaw=rpy_init[2])
    t0_map = 0.5
    every = round(RATE / visual_rate)
    log = []
    for k in range(int(duration * RATE)):
        t = k / RATE
        p, rpy = truth(t)
        R = dut.rotation_rpy(*rpy)
        v_B = R.T @ velocity(t)
        flow = v_B[:2] + rng.normal(0, 0.1, 2)
        rpy_imu = rpy + rng.normal(0, math.radians(0.5), 3)
        rpy_imu[2] += yaw_bias
        alt = p[2] / (math.cos(rpy[0]) * math.cos(rpy[1]))
        alt = round((alt + rng.normal(0, 0.02)) / 0.0254) * 0.0254
        vis = None
        if k % every == 0 and t >= 1.2:  # initialised after the climb starts
            t_img = t - 1.0 / 30.0  # one camera frame of latency
            good = not (lost[0] <= t < lost[1])
            p_MC, R_MC = camera_in_map(t_img, t0_map, ekf)
            p_MC = p_MC + rng.normal(0, 0.004, 3)
            vis = dut.VisualMeasurement(t_img, p_MC, R_MC, 1, t0_map, good)
        ekf.step(s, t, rpy_imu, flow, alt, vis)
        log.append((t, s.x[:3].copy(), p, s.scale_value, ekf.visual_valid(s),
                    s.rpy[2], rpy[2]))
    return ekf, s, log


@pytest.fixture(scope="module")
def run():
    return simulate()


def test_fused_position_is_metric_and_accurate(run):
    _, s, log = run
    t = np.array([r[0] for r in log])
    est = np.array([r[1] for r in log])
    true = np.array([r[2] for r in log])
    err = np.linalg.norm(est - true, axis=1)
    rmse = math.sqrt(np.mean(err[t > 3.0] ** 2))
    assert rmse < 0.05, rmse
    assert s.scale_value == pytest.approx(LAMBDA, rel=0.02)


def test_loss_falls_back_on_dead_reckoning(run):
    ekf, _, log = run
    t = np.array([r[0] for r in log])
    valid = np.array([r[4] for r in log])
    err = np.linalg.norm(np.array([r[1] - r[2] for r in log]), axis=1)
    assert not valid[(t > 14.6) & (t < 18.0)].any()  # says it is blind
    assert valid[(t > 5) & (t < 14)].all()
    lost = (t > 14) & (t < 18)
    # drifts while blind (optic flow only) but stays bounded, then recovers
    assert err[lost].max() < 0.3
    assert np.sqrt(np.mean(err[(t > 20)] ** 2)) < 0.05


def test_yaw_bias_is_estimated(run):
    _, s, log = run
    yaw_err = np.array([dut._wrap(r[5] - r[6]) for r in log])
    assert abs(np.mean(yaw_err[-300:])) < math.radians(1.0)
    assert s.x[6] == pytest.approx(0.03, abs=0.015)


def test_without_vision_it_is_optic_flow_dead_reckoning():
    ekf, s, log = simulate(duration=12.0, lost=(0.0, 99.0))
    assert math.isnan(s.scale_value)
    err = np.linalg.norm(np.array([r[1] - r[2] for r in log]), axis=1)
    z_err = np.array([abs(r[1][2] - r[2][2]) for r in log])
    assert z_err.max() < 0.08  # altitude held by the ultrasonic
    assert err.max() < 0.5  # horizontal drifts slowly


def test_nan_measurements_do_not_poison_the_state():
    ekf = dut.VisualEkf()
    s = ekf.new_state((0, 0, 1.0))
    for k in range(30):
        ekf.step(s, k / RATE, (0, 0, 0), (np.nan, 0.0), math.nan,
                 dut.VisualMeasurement(k / RATE, np.full(3, np.nan),
                                       np.eye(3), 1, 0.0, True))
    assert np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.P))
    assert np.all(np.linalg.eigvalsh(s.P) > 0)


def test_map_points_to_world(run):
    ekf, s, _ = run
    t0 = 0.5
    p0, rpy0 = truth(t0)
    p_W = np.array([[3.0, 0.5, 1.0], [2.5, -1.0, 0.2]])
    R_WC0 = dut.rotation_rpy(*rpy0) @ ekf.R_BC
    p_WC0 = p0 + dut.rotation_rpy(*rpy0) @ ekf.p_BC
    p_M = (p_W - p_WC0) @ R_WC0 / LAMBDA
    np.testing.assert_allclose(ekf.map_to_world(s, p_M), p_W, atol=0.1)


def test_params_validated():
    with pytest.raises(ValueError, match="accel_std"):
        dut.VisualEkfParams(accel_std=-1.0)
