"""Visual EKF: scaled SLAM pose + IMU + ultrasonic + optic flow (4.2)."""

import math

import numpy as np
import pytest

from uavlab.systems.estimators import visual_ekf as dut
from uavlab.systems.sensors.kinematics import rotation_matrix, wrap_angle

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


def camera_in_map(t, t0, ekf, scale=LAMBDA):
    """The SLAM's pose output for the image at t: map frame M = camera at t0."""
    p0, rpy0 = truth(t0)
    p, rpy = truth(t)
    R_WC0 = rotation_matrix(*rpy0) @ ekf.R_BC
    p_WC0 = p0 + rotation_matrix(*rpy0) @ ekf.p_BC
    R_WC = rotation_matrix(*rpy) @ ekf.R_BC
    p_WC = p + rotation_matrix(*rpy) @ ekf.p_BC
    return R_WC0.T @ (p_WC - p_WC0) / scale, R_WC0.T @ R_WC


def simulate(duration=30.0, lost=(14.0, 18.0), seed=0, visual_rate=15.0,
             yaw_bias=0.03, params=None, maps=((1.2, 0.5, LAMBDA),),
             jump=None, slam_noise=None):
    """maps: (first output time, origin time, scale) of each map in turn
    (a SLAM reinitialisation starts a new one); jump: (time, offset in map
    units) added to every later SLAM position (a map that slipped);
    slam_noise: the SLAM position's std in metres (None: 0.004 map
    units)."""
    rng = np.random.default_rng(seed)
    ekf = dut.VisualEkf(params or dut.VisualEkfParams())
    p_init, rpy_init = truth(0.0)
    s = ekf.new_state(p_init, yaw=rpy_init[2])
    every = round(RATE / visual_rate)
    log = []
    for k in range(int(duration * RATE)):
        t = k / RATE
        p, rpy = truth(t)
        R = rotation_matrix(*rpy)
        v_B = R.T @ velocity(t)
        flow = v_B[:2] + rng.normal(0, 0.1, 2)
        rpy_imu = rpy + rng.normal(0, math.radians(0.5), 3)
        rpy_imu[2] += yaw_bias
        alt = p[2] / (math.cos(rpy[0]) * math.cos(rpy[1]))
        alt = round((alt + rng.normal(0, 0.02)) / 0.0254) * 0.0254
        vis = None
        current = [i for i, m in enumerate(maps) if t >= m[0]]
        if k % every == 0 and current:  # initialised after the climb starts
            i = current[-1]
            _, t0_map, scale = maps[i]
            t_img = t - 1.0 / 30.0  # one camera frame of latency
            good = not (lost[0] <= t < lost[1])
            p_MC, R_MC = camera_in_map(t_img, t0_map, ekf, scale)
            p_MC = p_MC + rng.normal(0, 0.004 if slam_noise is None
                                     else slam_noise / scale, 3)
            if jump is not None and t_img >= jump[0]:
                p_MC = p_MC + np.asarray(jump[1], float)
            vis = dut.VisualMeasurement(t_img, p_MC, R_MC, i + 1, t0_map,
                                        good)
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


def test_a_new_map_is_anchored_and_rescaled():
    # lost 12-16 s; the SLAM reinitialises: a new map from the view at
    # 15.2 s with another unit (1.9 m per unit), output from 15.5 s
    ekf, s, log = simulate(duration=32.0, lost=(12.0, 15.5),
                           maps=((1.2, 0.5, LAMBDA), (15.5, 15.2, 1.9)))
    t = np.array([r[0] for r in log])
    err = np.linalg.norm(np.array([r[1] - r[2] for r in log]), axis=1)
    assert s.map_id == 2
    assert s.scale_value == pytest.approx(1.9, rel=0.02)
    assert err[(t > 12) & (t < 15.5)].max() < 0.3  # dead reckoning
    # the new map inherits the dead reckoning's error at its anchoring
    # (no sensor removes it), and the covariance says so
    assert np.sqrt(np.mean(err[t > 20] ** 2)) < 0.08
    assert err[-1] < 3.0 * math.sqrt(np.trace(s.P[:3, :3]))
    assert math.sqrt(np.trace(s.P[:3, :3])) > 0.03


def test_an_implausible_scale_is_not_used():
    # a degenerate new map: 300 m per map unit (its pairs said so); the
    # filter dead-reckons instead of multiplying its positions by it
    ekf, s, log = simulate(duration=22.0, lost=(12.0, 15.5),
                           maps=((1.2, 0.5, LAMBDA), (15.5, 15.2, 300.0)),
                           slam_noise=0.01)
    t = np.array([r[0] for r in log])
    err = np.linalg.norm(np.array([r[1] - r[2] for r in log]), axis=1)
    valid = np.array([r[4] for r in log])
    assert s.map_id == 2 and s.scale_value > ekf.params.scale_range[1]
    assert not valid[t > 16.5].any()  # says it is blind
    assert err[t > 12].max() < 0.4  # dead reckoning, no jump
    assert ekf.map_to_world(s, np.ones((4, 3))).shape == (0, 3)


def test_a_lasting_jump_beyond_the_limit_re_anchors_the_map():
    # at 16 s the map slips by 1.2 map units (3.2 m): refused by the gate,
    # never taken; after the patience the map is re-anchored where the
    # filter is and its scale estimated again
    ekf, s, log = simulate(duration=26.0, lost=(40.0, 41.0),
                           jump=(16.0, (1.2, 0.0, 0.0)))
    t = np.array([r[0] for r in log])
    err = np.linalg.norm(np.array([r[1] - r[2] for r in log]), axis=1)
    assert err[t > 16].max() < 0.3  # never jumps 3 m
    # the map is tracked again, with the drift of its 2 s refused (the
    # filter's position when it was re-anchored) and the scale re-estimated
    assert np.sqrt(np.mean(err[t > 21] ** 2)) < 0.2
    assert s.last_visual_time > 25.5
    assert s.scale_value == pytest.approx(LAMBDA, rel=0.05)
    # a small lasting offset (0.05 units, 14 cm) is still taken as before
    _, _, small = simulate(duration=22.0, lost=(40.0, 41.0),
                           jump=(16.0, (0.05, 0.0, 0.0)))
    err = np.array([r[1] - r[2] for r in small])[np.array(
        [r[0] for r in small]) > 20.0]
    assert np.linalg.norm(err, axis=1).mean() > 0.08  # followed the map


def test_yaw_bias_is_estimated(run):
    _, s, log = run
    yaw_err = np.array([wrap_angle(r[5] - r[6]) for r in log])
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
    R_WC0 = rotation_matrix(*rpy0) @ ekf.R_BC
    p_WC0 = p0 + rotation_matrix(*rpy0) @ ekf.p_BC
    p_M = (p_W - p_WC0) @ R_WC0 / LAMBDA
    np.testing.assert_allclose(ekf.map_to_world(s, p_M), p_W, atol=0.1)
    # the map's estimated offset m moves its points with the estimate
    import copy

    shifted = copy.deepcopy(s)
    shifted.x[10:13] += (0.2, 0.0, -0.1)
    np.testing.assert_allclose(ekf.map_to_world(shifted, p_M),
                               ekf.map_to_world(s, p_M) - (0.2, 0.0, -0.1))


def test_params_validated_jump_and_scale_range():
    with pytest.raises(ValueError, match="visual_max_jump"):
        dut.VisualEkfParams(visual_max_jump=0.0)
    with pytest.raises(ValueError, match="scale_range"):
        dut.VisualEkfParams(scale_range=(2.0, 1.0))


def test_params_validated():
    with pytest.raises(ValueError, match="accel_std"):
        dut.VisualEkfParams(accel_std=-1.0)


# ------------------------------------------------------------ Drake adapter
def _truth_source(fn):
    from pydrake.systems.framework import LeafSystem

    class TruthState(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("state", 12, self._calc)

        def _calc(self, context, output):
            t = context.get_time()
            p, rpy = fn(t)
            h = 1e-4
            v = (fn(t + h)[0] - fn(t - h)[0]) / (2 * h)
            output.SetFromVector(np.concatenate((p, rpy, v, np.zeros(3))))

    return TruthState()


def test_leaf_system_ports():
    sys_ = dut.VisualEkfSystem(initial_position=(1.0, 2.0, 0.5),
                               initial_yaw=0.3)
    for name in ("imu_rpy", "optic_flow", "altitude", "pose_visual",
                 "tracking", "map_info", "map_points", "imu_euler_rates",
                 "imu_acceleration"):
        assert sys_.HasInputPort(name)
    for name in ("estimated_state", "position", "position_std", "scale",
                 "visual_valid", "map_points_world"):
        assert sys_.HasOutputPort(name)
    context = sys_.CreateDefaultContext()
    x = sys_.GetOutputPort("estimated_state").Eval(context)
    np.testing.assert_allclose(x[:3], (1.0, 2.0, 0.5))
    assert x[5] == pytest.approx(0.3)
    assert math.isnan(sys_.GetOutputPort("scale").Eval(context)[0])
    assert sys_.GetOutputPort("visual_valid").Eval(context)[0] == 0.0


def test_end_to_end_slam_on_synthetic_views_with_sensor_models():
    """SLAM on rendered views + Imu, OpticFlow, UltrasonicAltimeter in a
    Drake diagram: the fused metric position against the truth."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem
    from pydrake.systems.primitives import VectorLogSink
    from pydrake.systems.sensors import ImageRgba8U

    from uavlab.blocks.sensors import add_inertial_sensors
    from uavlab.blocks.visual import add_visual_estimator
    from uavlab.systems.sensors.cameras import CameraParams
    from tests.systems.vision import synthetic_views as sv

    camera = CameraParams(name="test", width=640, height=360,
                          fov_y=2 * math.atan(180 / 560.0), rate=30.0,
                          p_BC=(0.0, 0.0, 0.0),
                          rpy_BC=(-math.pi / 2, 0.0, -math.pi / 2))
    K = camera.intrinsic_matrix()
    scene = sv.room_scene(seed=0)

    def pose(t):
        w = 2 * math.pi / 10
        s = max(t - 0.5, 0.0)
        return (np.array([0.2 * math.sin(w * s), 0.8 * math.sin(w * s),
                          1.0 + 0.3 * math.sin(2 * w * s)]),
                np.array([0.03 * math.sin(w * s), 0.03 * math.cos(w * s),
                          0.1 * math.sin(w * s)]))

    class Views(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareAbstractOutputPort(
                "color_image", lambda: AbstractValue.Make(ImageRgba8U(640,
                                                                      360)),
                self._calc)

        def _calc(self, context, output):
            t = math.floor(context.get_time() * 30 + 1e-6) / 30
            p, rpy = pose(t)
            gray = sv.render_view(scene, K, sv.rpy_matrix(*rpy)
                                  @ sv.R_BC_FORWARD, p, (640, 360))
            image = ImageRgba8U(640, 360)
            image.mutable_data[:] = np.dstack([gray] * 3 + [gray * 0 + 255])
            output.set_value(image)

    builder = DiagramBuilder()
    truth_sys = builder.AddSystem(_truth_source(pose))
    views = builder.AddSystem(Views())
    inertial = add_inertial_sensors(builder, truth_sys.get_output_port(),
                                    run_seed=0)
    p0, rpy0 = pose(0.0)
    x0 = np.zeros(12)
    x0[:3], x0[3:6] = p0, rpy0
    chain = add_visual_estimator(builder, views.get_output_port(), camera,
                                 inertial=inertial, initial_state=x0,
                                 run_seed=0)
    ekf = chain.system("visual_ekf")
    logs = {}
    for name, port in (("est", ekf.GetOutputPort("estimated_state")),
                       ("truth", truth_sys.get_output_port()),
                       ("valid", ekf.GetOutputPort("visual_valid"))):
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), 0.05))
        builder.Connect(port, logs[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(9.0)
    root = simulator.get_context()
    t = logs["est"].FindLog(root).sample_times()
    est = logs["est"].FindLog(root).data().T
    true = logs["truth"].FindLog(root).data().T
    valid = logs["valid"].FindLog(root).data()[0]
    err = np.linalg.norm(est[:, :3] - true[:, :3], axis=1)
    assert valid[t > 4].mean() > 0.9  # the SLAM pose is fused
    rmse = math.sqrt(np.mean(err ** 2))
    assert rmse < 0.06, rmse
    ctx = ekf.GetMyContextFromRoot(root)
    state = ekf.filter_state(ctx)
    assert state.scale.n_used >= 5
    # the sparse map in the world: on the scene's planes (wall at x = 3.5)
    pts = ekf.GetOutputPort("map_points_world").Eval(ctx)
    assert len(pts) > 200
    near_wall = np.abs(pts[:, 0] - 3.5) < 0.15
    assert near_wall.mean() > 0.5


def _swinging_body(accelerometer: bool, seed=0, duration=12.0):
    """A body oscillating at 1 Hz (as under a swinging load) in x and z:
    velocity error RMS of the filter on flow + altimeter (+ accelerometer)."""
    rng = np.random.default_rng(seed)
    ekf = dut.VisualEkf()
    s = ekf.new_state((0.0, 0.0, 0.8))
    w, a = 2 * math.pi * 1.0, 0.05  # 1 Hz, 5 cm (0.31 m/s peak)
    err = []
    for k in range(int(duration * RATE)):
        t = k / RATE
        p = np.array([a * math.sin(w * t), 0.0, 0.8 + a * math.sin(w * t)])
        v = np.array([a * w * math.cos(w * t), 0.0, a * w * math.cos(w * t)])
        acc = -a * w * w * math.sin(w * t)
        f_B = (np.array([acc, 0.0, acc + 9.81])
               + rng.normal(0, 0.05, 3)) if accelerometer else None
        rpy = rng.normal(0, math.radians(0.5), 3)
        flow = v[:2] + rng.normal(0, 0.1, 2)
        alt = p[2] + rng.normal(0, 0.02)
        ekf.step(s, t, rpy, flow, alt, None, f_B)
        if t > 2.0:
            err.append(s.x[3:6] - v)
    return np.sqrt(np.mean(np.square(err), axis=0))


def test_accelerometer_prediction_follows_a_swing_frequency_motion():
    """The constant-velocity model lags / attenuates a 1 Hz motion (worst
    vertically, where only the 20 Hz altimeter observes it); the strapdown
    prediction on the accelerometer follows it."""
    cv = _swinging_body(accelerometer=False)
    sd = _swinging_body(accelerometer=True)
    assert cv[2] > 0.08  # the altimeter alone misses most of 0.22 m/s RMS
    assert sd[2] < 0.3 * cv[2]
    assert sd[0] < 0.7 * cv[0]
    assert sd[0] < 0.04 and sd[2] < 0.03


def test_nan_acceleration_falls_back_on_constant_velocity():
    ekf = dut.VisualEkf()
    s = ekf.new_state((0.0, 0.0, 1.0))
    ekf.step(s, 1 / RATE, (0, 0, 0), (0.0, 0.0), 1.0, None,
             (math.nan, 0.0, 9.81))
    assert np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.P))


def test_tilt_bias_is_estimated_from_the_accelerometer_and_flow():
    """A hovering body whose IMU pitch reads 0.6 deg high: the strapdown
    prediction would see a 0.1 m/s^2 push; b_f takes it up (g d_theta), the
    velocity stays unbiased and the output pitch is corrected."""
    rng = np.random.default_rng(3)
    ekf = dut.VisualEkf()
    s = ekf.new_state((0.0, 0.0, 1.0))
    bias = math.radians(0.6)
    v_err, pitch_err = [], []
    for k in range(int(40 * RATE)):
        t = k / RATE
        rpy = np.array([0.0, bias, 0.0]) + rng.normal(0, math.radians(0.1), 3)
        f_B = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.05, 3)
        flow = rng.normal(0, 0.1, 2)
        ekf.step(s, t, rpy, flow, 1.0 + rng.normal(0, 0.02), None, f_B)
        if t > 30:
            v_err.append(s.x[3])
            pitch_err.append(s.rpy[1])
    assert s.x[7] == pytest.approx(9.81 * bias, abs=0.3 * 9.81 * bias)
    assert abs(np.mean(v_err)) < 0.01
    assert abs(np.mean(pitch_err)) < 0.3 * bias
    uncorrected = dut.VisualEkf(dut.VisualEkfParams(tilt_bias_correction=False))
    s2 = uncorrected.new_state((0.0, 0.0, 1.0))
    uncorrected.step(s2, 0.0, (0.0, bias, 0.0), (0.0, 0.0), 1.0, None,
                     (0.0, 0.0, 9.81))
    assert s2.rpy[1] == pytest.approx(bias)


def test_map_position_is_anchored_on_many_frames(monkeypatch):
    """A two-view initialisation whose first view is 6 cm off (the map's
    origin is not exactly the camera at map_origin_time)."""
    offset_W = np.array([0.0, 0.06, 0.0])
    exact = camera_in_map

    def shifted(t, t0, ekf, scale=LAMBDA):
        p_MC, R_MC = exact(t, t0, ekf, scale)
        R_WC0 = rotation_matrix(*truth(t0)[1]) @ ekf.R_BC
        return p_MC - R_WC0.T @ offset_W / scale, R_MC

    monkeypatch.setitem(globals(), "camera_in_map", shifted)
    errs = {}
    for n in (0, 10):
        _, _, log = simulate(duration=14.0, lost=(20.0, 20.0),
                             params=dut.VisualEkfParams(
                                 anchor_position_frames=n))
        t = np.array([r[0] for r in log])
        e = np.array([r[1] - r[2] for r in log])
        errs[n] = np.sqrt(np.mean(e[t > 6] ** 2, axis=0))
    # the map's offset m takes the first view's 6 cm (dynamics and the
    # known take-off pose hold p), averaged anchor or not
    assert errs[0][1] < 0.04 and errs[10][1] < 0.04
    # with the offset pinned (no walk, inherited variance only) the first
    # view's error stays in the estimate; the averaged anchor removes most
    for n in (0, 10):
        _, _, log = simulate(duration=14.0, lost=(20.0, 20.0),
                             params=dut.VisualEkfParams(
                                 anchor_position_frames=n,
                                 anchor_std=1e-6, map_drift_walk=0.0))
        t = np.array([r[0] for r in log])
        e = np.array([r[1] - r[2] for r in log])
        errs[n] = np.sqrt(np.mean(e[t > 6] ** 2, axis=0))
    assert errs[0][1] > 0.04
    assert errs[10][1] < 0.6 * errs[0][1]
