"""(4.22) on known point clouds, and the system's hold and validity."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue

import uavlab.systems.vision.obstacle_distance as dut


def _wall(x_face, n=200, seed=0, lateral=4.0):
    rng = np.random.default_rng(seed)
    return np.column_stack([np.full(n, x_face),
                            rng.uniform(-lateral, lateral, n),
                            rng.uniform(0, 3, n)])


def test_mean_depth_of_points_inside_the_window():
    params = dut.ObstacleDistanceParams(epsilon=0.5, min_points=3)
    points = np.array([
        [2.0, 0.1, 1.0], [2.2, -0.4, 0.5], [2.4, 0.45, 2.0],  # in Omega
        [1.0, 0.8, 1.0],  # outside the lateral window
        [-1.0, 0.0, 1.0],  # behind the drone
    ])
    d, n, valid = dut.frontal_distance(points, [0.5, 0.0, 1.0], 0.0, params)
    assert valid and n == 3
    assert d == pytest.approx(np.mean([2.0, 2.2, 2.4]) - 0.5)


def test_heading_frame_matches_the_thesis_y_depth_form():
    """With psi = 90 deg the depth axis is world y and the lateral one x,
    as in (4.22): d = mean(y_i) - y over |x_i - x| <= eps."""
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-3, 3, 300), rng.uniform(2, 4, 300),
                              rng.uniform(0, 2, 300)])
    x, y = 0.3, -0.2
    params = dut.ObstacleDistanceParams(epsilon=0.5)
    d, n, valid = dut.frontal_distance(points, [x, y, 1], math.pi / 2, params)
    omega = np.abs(points[:, 0] - x) <= 0.5
    assert valid and n == omega.sum()
    assert d == pytest.approx(points[omega, 1].mean() - y)


def test_wall_depth_recovered_and_rotated_heading():
    points = _wall(3.0)
    d, _, valid = dut.frontal_distance(points, [1.0, 0.0, 1.0], 0.0)
    assert valid and d == pytest.approx(2.0)
    # Yawed 20 deg toward the wall: the window's points are farther along u.
    yaw = math.radians(20)
    d_yaw, _, _ = dut.frontal_distance(points, [1.0, 0.0, 1.0], yaw)
    assert d_yaw == pytest.approx(2.0 / math.cos(yaw), rel=0.05)


def test_too_few_points_is_invalid_and_far():
    params = dut.ObstacleDistanceParams(min_points=5)
    d, n, valid = dut.frontal_distance(_wall(3.0, n=3), [0, 0, 1], 0.0, params)
    assert not valid and n <= 3 and d == params.max_range
    d, n, valid = dut.frontal_distance(np.zeros((0, 3)), [0, 0, 1], 0.0)
    assert not valid and n == 0


def test_median_resists_outliers():
    points = np.vstack([_wall(3.0, n=50, lateral=0.5), [[9.5, 0.0, 1.0]] * 10])
    mean = dut.frontal_distance(points, [0, 0, 1], 0.0)[0]
    median = dut.frontal_distance(
        points, [0, 0, 1], 0.0,
        dut.ObstacleDistanceParams(statistic="median"))[0]
    assert median == pytest.approx(3.0)
    assert mean > 3.5


def test_bad_params_rejected():
    with pytest.raises(ValueError, match="epsilon"):
        dut.ObstacleDistanceParams(epsilon=0.0)
    with pytest.raises(ValueError, match="statistic"):
        dut.ObstacleDistanceParams(statistic="mode")


def test_system_updates_at_rate_and_ignores_nan_state():
    system = dut.ObstacleDistance()
    context = system.CreateDefaultContext()
    system.GetInputPort("sparse_map").FixValue(context, AbstractValue.Make(
        _wall(2.5)))
    state = np.zeros(12)
    state[:3] = [0.5, 0.0, 1.0]
    system.GetInputPort("estimated_state").FixValue(context, state)
    # Before the first update: nothing seen.
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    xd = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(xd)
    assert system.GetOutputPort("distance").Eval(context)[0] == pytest.approx(
        2.0)
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0
    assert system.GetOutputPort("num_points").Eval(context)[0] > 5
    state[0] = np.nan
    system.GetInputPort("estimated_state").FixValue(context, state)
    xd = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(xd)
    assert system.GetOutputPort("distance").Eval(context)[0] == pytest.approx(
        2.0)


# --------------------------------------------------------------------------
# 3-D: nearest map points along the direction of travel
# --------------------------------------------------------------------------


def _state(p=(0.0, 0.0, 1.0), rpy=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0)):
    x = np.zeros(12)
    x[:3], x[3:6], x[6:9] = p, rpy, v
    return x


def test_forward_camera_fields_of_view():
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA as cam

    assert dut.FORWARD_VFOV == pytest.approx(cam.fov_y)
    hfov = 2 * math.atan(math.tan(cam.fov_y / 2) * cam.width / cam.height)
    assert dut.FORWARD_HFOV == pytest.approx(hfov)


def test_3d_nearest_points_known_map():
    """A synthetic map: a cluster ahead-above, one ahead-below farther, one
    off the corridor, one behind and one outside the view. The nearest k
    give d and the direction."""
    params = dut.ObstacleDistance3dParams(radius=0.5, nearest=4,
                                          min_points=3)
    above = np.array([[2.0, 0.0, 1.3], [2.0, 0.1, 1.3], [2.0, -0.1, 1.3],
                      [2.1, 0.0, 1.3]])
    below = np.array([[3.0, 0.0, 0.7], [3.0, 0.1, 0.7], [3.1, 0.0, 0.7]])
    off = np.array([[1.5, 1.2, 1.0], [1.5, 1.3, 1.0], [1.5, 1.4, 1.0]])
    behind = np.array([[-1.0, 0.0, 1.0]] * 3)
    points = np.vstack([above, below, off, behind])
    x = _state(v=(1.0, 0.0, 0.0))
    d, u, n, valid = dut.nearest_in_travel(points, x, params)
    assert valid and n == 7  # above + below in the corridor
    r = above - x[:3]
    dist = np.linalg.norm(r, axis=1)
    assert d == pytest.approx(dist.mean())
    expected = (r / dist[:, None]).sum(axis=0)
    np.testing.assert_allclose(u, expected / np.linalg.norm(expected),
                               atol=1e-12)
    assert u[2] > 0.1  # the obstacle is above: the direction says so
    # Statistics: the minimum and the median of the 4 nearest.
    d_min = dut.nearest_in_travel(points, x, dut.ObstacleDistance3dParams(
        radius=0.5, nearest=4, min_points=3, statistic="min"))[0]
    assert d_min == pytest.approx(dist.min())
    # Travelling up the corridor rotates: climbing at 45 deg sees the
    # cluster above only through the field of view (pitch 0: camera level).
    d2, _, n2, valid2 = dut.nearest_in_travel(
        points, _state(v=(0.5, 0.0, 0.5)), params)
    assert n2 < n


def test_3d_direction_of_travel_not_the_heading():
    """Heading +x but flying towards +y: the corridor follows the velocity;
    a point on the +y side is only seen without the field-of-view limit
    (the forward camera looks along +x)."""
    wall_y = np.column_stack([np.linspace(-0.3, 0.3, 7), np.full(7, 2.0),
                              np.full(7, 1.0)])
    x = _state(v=(0.0, 0.8, 0.0))
    d, u, n, valid = dut.nearest_in_travel(wall_y, x)
    assert not valid and d == 10.0  # out of view
    np.testing.assert_allclose(u, [0.0, 1.0, 0.0])  # the travel direction
    params = dut.ObstacleDistance3dParams(use_field_of_view=False)
    d, u, n, valid = dut.nearest_in_travel(wall_y, x, params)
    assert valid and n == 7
    assert d == pytest.approx(np.mean(np.sort(np.hypot(
        wall_y[:, 0], 2.0))[:5]))
    assert u[1] > 0.99
    # Hovering: the direction of travel is the camera's axis (body x).
    np.testing.assert_allclose(dut.travel_direction(
        _state(rpy=(0.0, 0.0, math.pi / 2))), [0.0, 1.0, 0.0], atol=1e-12)


def test_field_of_view_follows_the_attitude():
    p = np.array([[2.0, 0.0, 3.0]])  # 45 deg up: outside the 27 deg half-fov
    x = _state()
    assert not dut.in_field_of_view(p, x[:3], x[3:6], dut.FORWARD_HFOV,
                                    dut.FORWARD_VFOV)[0]
    # Pitched nose-up by 30 deg (positive pitch is nose-down here: (1.5),
    # body x = (cos, 0, -sin theta)), the camera sees it.
    assert dut.in_field_of_view(p, x[:3], (0.0, -math.radians(30), 0.0),
                                dut.FORWARD_HFOV, dut.FORWARD_VFOV)[0]
    side = np.array([[1.0, 1.0, 1.0]])  # 45 deg left: outside the 42 deg
    assert not dut.in_field_of_view(side, x[:3], x[3:6], dut.FORWARD_HFOV,
                                    dut.FORWARD_VFOV)[0]
    assert dut.in_field_of_view(side, x[:3], (0.0, 0.0, 0.2),
                                dut.FORWARD_HFOV, dut.FORWARD_VFOV)[0]


def test_3d_system_holds_and_outputs():
    system = dut.ObstacleDistance3d(dut.ObstacleDistance3dParams(
        min_points=3))
    ctx = system.CreateDefaultContext()
    assert system.GetOutputPort("direction").size() == 3
    assert system.GetOutputPort("estimate").size() == 6
    pts = np.array([[2.0, 0.0, 1.0], [2.0, 0.1, 1.0], [2.0, -0.1, 1.0]])
    system.GetInputPort("sparse_map").FixValue(ctx, AbstractValue.Make(pts))
    system.GetInputPort("estimated_state").FixValue(
        ctx, _state(v=(0.5, 0.0, 0.0)))
    assert system.GetOutputPort("valid").Eval(ctx)[0] == 0.0  # not updated
    ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx))
    d = system.GetOutputPort("distance").Eval(ctx)[0]
    assert d == pytest.approx(np.mean(np.hypot(2.0, [0.0, 0.1, 0.1])))
    assert system.GetOutputPort("valid").Eval(ctx)[0] == 1.0
    np.testing.assert_allclose(system.GetOutputPort("direction").Eval(ctx),
                               [1.0, 0.0, 0.0], atol=1e-12)
    assert system.GetOutputPort("num_points").Eval(ctx)[0] == 3


def test_3d_proximity_keeps_close_points_in_any_direction():
    """A box just above the drone, out of the corridor ahead: only the
    proximity sphere sees it, and its direction points up."""
    above = np.array([[0.0, y, 1.45] for y in (-0.1, 0.0, 0.1)] * 2)
    state = _state(v=(0.5, 0.0, 0.0))
    p = dut.ObstacleDistance3dParams(radius=0.3, min_points=3,
                                     use_field_of_view=False)
    assert not dut.nearest_in_travel(above, state, p)[3]
    p = dut.ObstacleDistance3dParams(radius=0.3, min_points=3,
                                     use_field_of_view=False,
                                     proximity_radius=0.6)
    d, u, n, valid = dut.nearest_in_travel(above, state, p)
    assert valid and n == 6 and d == pytest.approx(
        np.mean(np.hypot(0.45, [0.0, 0.0, 0.1, 0.1, 0.1])), abs=0.02)
    assert u[2] > 0.99
    with pytest.raises(Exception, match="proximity_radius"):
        dut.ObstacleDistance3dParams(proximity_radius=-1.0)


def test_3d_hold_keeps_a_dropped_obstacle_for_hold_s():
    """Seen once at 1 m, then out of the corridor (the velocity turned):
    held for hold_s, its distance grown by the distance flown."""
    system = dut.ObstacleDistance3d(dut.ObstacleDistance3dParams(
        min_points=3, hold_s=0.5, use_field_of_view=False, rate=10.0))
    ctx = system.CreateDefaultContext()
    pts = np.array([[1.0, y, 1.0] for y in (-0.05, 0.0, 0.05)])
    system.GetInputPort("sparse_map").FixValue(ctx, AbstractValue.Make(pts))
    system.GetInputPort("estimated_state").FixValue(
        ctx, _state(v=(0.5, 0.0, 0.0)))
    ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx))
    d0 = system.GetOutputPort("distance").Eval(ctx)[0]
    assert d0 == pytest.approx(1.0, abs=0.01)
    # now flying along -x, 0.1 m further back: nothing ahead
    system.GetInputPort("estimated_state").FixValue(
        ctx, _state(p=(-0.1, 0.0, 1.0), v=(-0.5, 0.0, 0.0)))
    for t, held in ((0.3, True), (0.6, False)):
        ctx.SetTime(t)
        ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx))
        valid = system.GetOutputPort("valid").Eval(ctx)[0]
        assert valid == (1.0 if held else 0.0), t
        if held:
            assert system.GetOutputPort("distance").Eval(ctx)[0] == \
                pytest.approx(d0 + 0.1)
            np.testing.assert_allclose(
                system.GetOutputPort("direction").Eval(ctx), [1, 0, 0],
                atol=1e-3)
