"""PTAM-like monocular SLAM on synthetic views of a textured room."""

import copy
import numpy as np
import pytest

from uavlab.systems.vision import monocular_slam as dut
from uavlab.systems.vision.features import (
    FeatureFrame,
    hamming,
    match_by_projection,
    unique_best,
)
from tests.systems.vision import synthetic_views as sv

K = np.array([[560.0, 0, 320], [0, 560.0, 180], [0, 0, 1]])
SIZE = (640, 360)
RATE = 30.0


def drone_pose(t):
    """Body pose of a small lateral/vertical figure-eight facing the wall."""
    w = 2 * np.pi / 10
    p_WB = np.array([0.2 * np.sin(w * t), 0.8 * np.sin(w * t),
                     1.0 + 0.3 * np.sin(2 * w * t)])
    R_WB = sv.rpy_matrix(0.05 * np.sin(w * t), 0.05 * np.cos(w * t),
                         0.15 * np.sin(w * t))
    return R_WB, p_WB


@pytest.fixture(scope="module")
def scene():
    return sv.room_scene(seed=0)


def view(scene, t):
    R_WB, p_WB = drone_pose(t)
    return sv.render_view(scene, K, R_WB @ sv.R_BC_FORWARD, p_WB, SIZE)


def run(slam, state, scene, frames, start=0):
    out = []
    for k in range(start, start + frames):
        t = k / RATE
        out.append((t, slam.process(state, view(scene, t), t)))
    return out


@pytest.fixture(scope="module")
def tracked_run(scene):
    slam = dut.MonocularSlam(K, SIZE)
    state = slam.new_state()
    results = run(slam, state, scene, 180)
    return slam, state, results


def test_recovers_known_trajectory_up_to_scale(tracked_run):
    _, _, results = tracked_run
    good = [(t, r) for t, r in results if r.tracking != dut.Tracking.LOST]
    # initialises within the first second, then tracks every frame
    assert len(good) >= len(results) - 30
    first = good[0][0]
    assert all(r.tracking != dut.Tracking.LOST for t, r in results
               if t >= first)
    est = np.array([r.p_MC for _, r in good])
    true = np.array([drone_pose(t)[1] for t, _ in good])
    s, R, t = sv.umeyama(est, true)
    err = np.linalg.norm(true - (s * est @ R.T + t), axis=1)
    extent = np.ptp(true, axis=0).max()  # 1.6 m
    rmse = np.sqrt(np.mean(err ** 2))
    assert rmse < 0.015 * extent, rmse
    # the map frame is the first view's camera frame: R aligns it with the
    # camera orientation at the map origin time
    R_WC0 = drone_pose(0.0)[0] @ sv.R_BC_FORWARD
    angle = np.arccos(np.clip((np.trace(R.T @ R_WC0) - 1) / 2, -1, 1))
    assert np.degrees(angle) < 3.0


def test_orientation_tracked(tracked_run):
    _, state, results = tracked_run
    t_end, r = results[-1]
    R_WC = drone_pose(t_end)[0] @ sv.R_BC_FORWARD
    R_WC0 = drone_pose(0.0)[0] @ sv.R_BC_FORWARD
    R_MC_true = R_WC0.T @ R_WC
    angle = np.arccos(np.clip((np.trace(R_MC_true.T @ r.R_MC) - 1) / 2, -1,
                              1))
    assert np.degrees(angle) < 1.0
    assert r.tracking == dut.Tracking.GOOD


def test_map_points_lie_on_the_scene(tracked_run, scene):
    _, state, results = tracked_run
    good = [(t, r) for t, r in results if r.tracking != dut.Tracking.LOST]
    est = np.array([r.p_MC for _, r in good])
    true = np.array([drone_pose(t)[1] for t, _ in good])
    s, R, t = sv.umeyama(est, true)
    pts = s * state.map_points() @ R.T + t
    assert len(pts) > 300
    assert len(state.keyframes) >= 3
    # distance of each point to the nearest scene plane
    d = np.full(len(pts), np.inf)
    for pl in scene:
        o = np.asarray(pl.origin, float)
        n = np.cross(pl.u_extent, pl.v_extent)
        n = n / np.linalg.norm(n)
        d = np.minimum(d, np.abs((pts - o) @ n))
    # within a few percent of the 2.3-4.5 m depths (the depth/rotation
    # ambiguity of the two-view start is removed by bundle adjustment)
    assert np.median(d) < 0.10
    assert np.mean(d < 0.20) > 0.9


def test_black_and_textureless_frames_are_lost_not_crashes():
    slam = dut.MonocularSlam(K, SIZE)
    state = slam.new_state()
    black = np.zeros((360, 640, 4), np.uint8)
    gray = np.full((360, 640, 4), 128, np.uint8)
    for img in (black, gray, black):
        r = slam.process(state, img, 0.0)
        assert r.tracking == dut.Tracking.LOST
        assert np.all(np.isfinite(r.p_MC))
    assert not state.initialized


def test_loss_is_reported_then_relocalised(scene):
    slam = dut.MonocularSlam(K, SIZE)
    state = slam.new_state()
    run(slam, state, scene, 60)
    assert state.tracking == dut.Tracking.GOOD
    map_id = state.map_id
    black = np.zeros((360, 640), np.uint8)
    for _ in range(10):
        r = slam.process(state, black, 2.0)
        assert r.tracking == dut.Tracking.LOST
    # the camera moved while blind: relocalisation finds it again
    results = run(slam, state, scene, 5, start=75)
    assert results[-1][1].tracking != dut.Tracking.LOST
    assert state.map_id == map_id  # same map, not reinitialised


def test_long_loss_reinitialises_a_new_map(scene):
    params = dut.MonocularSlamParams(reinit_after_lost_s=0.1)
    slam = dut.MonocularSlam(K, SIZE, params)
    state = slam.new_state()
    run(slam, state, scene, 40)
    assert state.initialized and state.map_id == 1
    flat = np.full((360, 640), 90, np.uint8)
    for k in range(5):
        slam.process(state, flat, 1.4 + k / RATE)
    assert not state.initialized and len(state.map_points()) == 0
    run(slam, state, scene, 60, start=60)
    assert state.initialized and state.map_id == 2


def test_params_are_validated():
    with pytest.raises(ValueError, match="init_baseline"):
        dut.MonocularSlamParams(init_baseline=0.0)
    with pytest.raises(ValueError, match="weak_min_points"):
        dut.MonocularSlamParams(weak_min_points=100, good_min_points=40)
    with pytest.raises(ValueError, match="map_min_found"):
        dut.MonocularSlamParams(map_min_found=0)


def test_published_map_holds_points_found_often_enough(tracked_run):
    """map_points(k): the valid points found in at least k frames; the
    default (1) is every valid point."""
    _, state, _ = tracked_run
    every = state.map_points()
    assert len(every) == int(state.point_valid.sum())
    found3 = state.map_points(3)
    expected = state.points[state.point_valid & (state.point_found >= 3)]
    assert np.array_equal(found3, expected)
    assert 0 < len(found3) < len(every)
    assert len(state.map_points(10 ** 6)) == 0
    # the system publishes map_points(map_min_found)
    system = dut.MonocularSlamSystem(
        K, SIZE, params=dut.MonocularSlamParams(map_min_found=3),
        rate_hz=15.0, camera_rate_hz=RATE)
    context = system.CreateDefaultContext()
    context.SetAbstractState(0, state)
    assert np.array_equal(system.GetOutputPort("map_points").Eval(context),
                          found3)


def test_same_frames_same_map_whatever_ran_before(scene):
    import cv2

    maps = []
    for noise in (0, 1):
        cv2.setRNGSeed(1234 + noise)  # disturb the global generator
        cv2.randu(np.zeros(10), 0, 1)
        slam = dut.MonocularSlam(K, SIZE)
        state = slam.new_state()
        run(slam, state, scene, 30)
        maps.append(state.map_points())
    np.testing.assert_array_equal(maps[0], maps[1])


def test_stage_timings_are_reported(tracked_run):
    _, _, results = tracked_run
    for _, r in results[-10:]:
        assert set(r.timings_ms) == {"extract", "track", "map"}
        assert all(v >= 0 for v in r.timings_ms.values())


def test_hamming_and_unique_matching():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (5, 32), dtype=np.uint8)
    b = a.copy()
    b[:, 0] ^= 0b00000111  # 3 bits flipped per row
    assert np.all(hamming(a, b) == 3)
    q = np.array([0, 0, 1, 2])
    tr = np.array([5, 6, 5, 7])
    d = np.array([10, 3, 2, 8])
    keep = unique_best(q, tr, d)
    # q0 takes t6 (3), q1 takes t5 (2), q2 takes t7
    assert sorted(zip(q[keep], tr[keep])) == [(0, 6), (1, 5), (2, 7)]


def _unique_best_reference(query, train, dist):
    # the plain form: stable sorts of the keys as given
    order = np.argsort(dist, kind="stable")
    _, first_q = np.unique(query[order], return_index=True)
    keep = order[first_q]
    keep = keep[np.argsort(dist[keep], kind="stable")]
    _, first_t = np.unique(train[keep], return_index=True)
    return np.sort(keep[first_t])


@pytest.mark.parametrize("seed", range(4))
def test_unique_best_equals_the_plain_sorts(seed):
    # int16 radix sorts of small keys give the same pairs as the plain
    # stable sorts (many ties), also for float and large keys
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    q = np.sort(rng.integers(0, 900, n))
    tr = rng.integers(0, 800, n)
    d = rng.integers(0, 65, n).astype(np.int32)
    for args in ((q, tr, d), (q, tr, d.astype(float) + 0.5),
                 (q + 40000, tr, d), (q, tr + 70000, d * 1000),
                 (q - 450, tr, d)):
        assert np.array_equal(unique_best(*args),
                              _unique_best_reference(*args))


def test_match_by_projection_respects_radius():
    rng = np.random.default_rng(2)
    desc = rng.integers(0, 256, (3, 32), dtype=np.uint8)
    frame = FeatureFrame(np.array([[100.0, 100], [200, 100], [300, 100]]),
                         np.zeros(3, int), desc)
    proj = np.array([[102.0, 101], [260, 100]])  # 2nd is 40 px from all
    pi, ki = match_by_projection(proj, desc[[0, 1]], frame, radius=10.0)
    assert list(pi) == [0] and list(ki) == [0]


def rgba(gray):
    return np.dstack([gray, gray, gray, np.full_like(gray, 255)])


def test_leaf_system_ports_and_tracking(scene):
    from pydrake.common.value import AbstractValue
    from pydrake.math import RollPitchYaw
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.sensors import ImageRgba8U

    system = dut.MonocularSlamSystem(K, SIZE, rate_hz=15.0,
                                     camera_rate_hz=RATE)
    for name in ("pose_visual", "tracking", "tracking_quality", "map_info",
                 "map_points", "keypoints", "keypoint_tracked", "timings_ms"):
        assert system.HasOutputPort(name)
    assert system.GetOutputPort("pose_visual").size() == 6
    assert system.HasInputPort("rpy")  # optional rotation prior
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    port = system.GetInputPort("color_image")
    image = ImageRgba8U(*SIZE)

    def show(gray):
        image.mutable_data[:] = rgba(gray)
        port.FixValue(context, AbstractValue.Make(image))

    show(np.zeros((360, 640), np.uint8))
    simulator.AdvanceTo(0.01)  # black first frame: lost, no crash
    assert system.GetOutputPort("tracking").Eval(context)[0] == 0.0
    for k in range(1, 91):  # camera frames k / 30; the SLAM takes every other
        show(view(scene, k / RATE))
        simulator.AdvanceTo(k / RATE + 0.01)
    assert system.GetOutputPort("tracking").Eval(context)[0] == 1.0
    assert system.GetOutputPort("tracking_quality").Eval(context)[0] == 2.0
    map_id, origin, frame_time, n = system.GetOutputPort("map_info").Eval(
        context)
    assert map_id == 1 and n > 200
    assert frame_time == pytest.approx(90 / RATE)
    assert 0 < origin < frame_time
    pts = system.GetOutputPort("map_points").Eval(context)
    assert pts.shape == (n, 3)
    kp = system.GetOutputPort("keypoints").Eval(context)
    tracked = system.GetOutputPort("keypoint_tracked").Eval(context)
    assert kp.shape[1] == 2 and tracked.shape == (len(kp),)
    assert tracked.sum() > 50
    # pose output = the core's pose; orientation vs truth at the map origin
    pose = system.GetOutputPort("pose_visual").Eval(context)
    state = system.slam_state(context)
    np.testing.assert_allclose(pose[:3], -state.R_CM.T @ state.t_CM)
    R_MC = RollPitchYaw(pose[3:]).ToRotationMatrix().matrix()
    R_WC0 = drone_pose(origin)[0] @ sv.R_BC_FORWARD
    R_WC = drone_pose(frame_time)[0] @ sv.R_BC_FORWARD
    dR = (R_WC0.T @ R_WC).T @ R_MC
    assert np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))) < 1.0
    assert np.all(system.GetOutputPort("timings_ms").Eval(context) >= 0)


def test_state_copy_is_deep_where_it_must_be(tracked_run):
    import copy

    _, state, _ = tracked_run
    dup = copy.deepcopy(state)
    dup.points[0] += 1.0
    dup.keyframes[0].point_ids[:] = -1
    assert not np.allclose(dup.points[0], state.points[0])
    assert (state.keyframes[0].point_ids >= 0).any()
    assert dup.keyframes[0].features is state.keyframes[0].features


def swinging_pose(t, amplitude_deg=12.0):
    """The sliding mode's attitude chatter: +-12 deg at 1.5 Hz (Fig. 4-7)."""
    R_WB, p_WB = drone_pose(t)
    swing = np.radians(amplitude_deg) * np.sin(2 * np.pi * 1.5 * t)
    return R_WB @ sv.rpy_matrix(0.5 * swing, swing, 0.0), p_WB


@pytest.mark.parametrize("use_prior, amplitude", [(True, 12.0),
                                                  (False, 6.0)])
def test_fast_attitude_swings_keep_tracking(scene, use_prior, amplitude):
    """15 Hz processing of a swinging camera (up to 7.5 deg, 70 px, a
    frame): the IMU rotation prior keeps the track; without it the widened
    search copes with half that swing."""
    slam = dut.MonocularSlam(K, SIZE)
    state = slam.new_state()
    lost_after_init = 0
    est, true = [], []
    for k in range(0, 150, 2):
        t = k / RATE
        R_WB, p_WB = swinging_pose(t, amplitude)
        R_WC = R_WB @ sv.R_BC_FORWARD
        image = sv.render_view(scene, K, R_WC, p_WB, SIZE)
        r = slam.process(state, image, t, R_WC if use_prior else None)
        if state.initialized and r.tracking == dut.Tracking.LOST:
            lost_after_init += 1
        if r.tracking != dut.Tracking.LOST:
            est.append(r.p_MC)
            true.append(p_WB)
    assert state.initialized and state.map_id == 1
    assert lost_after_init == 0
    s, R, t = sv.umeyama(np.array(est), np.array(true))
    err = np.linalg.norm(np.array(true) - (s * np.array(est) @ R.T + t),
                         axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.03


def test_initialises_flying_straight_at_the_wall(scene):
    """Pure forward motion (haptic teleoperation toward the wall): the
    essential matrix and the homography agree, which is no ambiguity."""
    slam = dut.MonocularSlam(K, SIZE)
    state = slam.new_state()
    R_WC = sv.R_BC_FORWARD  # level, facing +x (the wall at x = 3.5 m)
    for k in range(0, 120, 2):
        t = k / RATE
        p_WC = np.array([min(0.3 * t, 1.2), 0.0, 1.0])
        slam.process(state, sv.render_view(scene, K, R_WC, p_WC, SIZE), t,
                     R_WC)
        if state.initialized:
            break
    assert state.initialized and p_WC[0] < 1.0
    # the camera moved along its optical axis: t ~ +z in the map frame
    p_MC = -state.R_CM.T @ state.t_CM
    assert p_MC[2] / np.linalg.norm(p_MC) > 0.99


def test_parallax_pairing_prefers_far_keyframes_that_look_the_same_way():
    def kf(center, yaw_deg):
        a = np.radians(yaw_deg)  # optical axis turned about the camera's y
        R_MC = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0],
                         [-np.sin(a), 0, np.cos(a)]])
        R_CM = R_MC.T
        return dut.Keyframe(R_CM, -R_CM @ np.asarray(center, float),
                            FeatureFrame.empty(), np.zeros(0, np.int64), 0.0)

    new = kf([0.0, 0.0, 0.0], 0.0)
    near, far, away = kf([0.05, 0, 0], 5.0), kf([0.3, 0, 0], 10.0), \
        kf([0.6, 0, 0], 60.0)
    nearest = dut.MonocularSlam(K, SIZE, dut.MonocularSlamParams())
    assert nearest._pairs([far, away, near], new) == [near, far, away]
    parallax = dut.MonocularSlam(K, SIZE, dut.MonocularSlamParams(
        kf_pairing="parallax", kf_pairing_angle_deg=30.0))
    # the one looking 60 deg away is left out; the farther first
    assert parallax._pairs([near, away, far], new) == [far, near]


def test_view_points_are_the_camera_and_the_points_it_saw(tracked_run):
    """The last frame's lines of sight: row 0 the camera centre (p_MC),
    then map points found in that frame, every one in front of the camera
    and projecting into the image."""
    slam, state, results = tracked_run
    view = state.view_points()
    assert view.shape[1] == 3 and len(view) > 30
    np.testing.assert_allclose(view[0], results[-1][1].p_MC, atol=1e-12)
    x_C = view[1:] @ state.R_CM.T + state.t_CM
    assert np.all(x_C[:, 2] > 0)
    uv = x_C[:, :2] / x_C[:, 2:] * K[0, 0] + K[:2, 2]
    assert np.all((uv >= -1) & (uv <= np.asarray(SIZE) + 1))
    assert len(state.view_points(min_found=10**6)) == 1  # the camera only
    lost = copy.deepcopy(state)
    lost.tracking = int(dut.Tracking.LOST)
    assert lost.view_points().shape == (0, 3)
