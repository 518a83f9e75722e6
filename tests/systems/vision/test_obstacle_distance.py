"""(4.22) on known point clouds, and the system's hold and validity."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue

import systems.vision.obstacle_distance as dut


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
