"""The braking-distance limit: its speed, its binding points, the filtered
command and a drone stopped short of a wall it was pushed at."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue

import uavlab.systems.controllers.approach_limit as dut

P = dut.ApproachLimitParams()


def wall(x=1.0, spacing=0.1, half=0.6):
    """Points of a wall facing -x at ``x``."""
    g = np.arange(-half, half + 1e-9, spacing)
    yy, zz = np.meshgrid(g, g + 1.0)
    return np.column_stack((np.full(yy.size, x), yy.ravel(), zz.ravel()))


def test_allowed_speed_stops_within_the_gap():
    assert dut.allowed_speed(P.stop_distance, P) == 0.0
    assert dut.allowed_speed(0.1, P) == 0.0
    d = np.linspace(P.stop_distance, 2.0, 30)
    v = dut.allowed_speed(d, P)
    assert np.all(np.diff(v) > 0)
    # reaction distance + braking distance = the gap
    gap = v * P.reaction_time + v ** 2 / (2 * P.deceleration)
    np.testing.assert_allclose(gap, d - P.stop_distance, atol=1e-12)


def test_binding_violation_toward_a_wall_ahead_only():
    pts = wall(1.0)
    e, u, d = dut.binding_violation(pts, [0, 0, 1.0], [1.0, 0, 0], P)
    assert e == pytest.approx(1.0 - dut.allowed_speed(1.0, P), abs=0.02)
    assert u[0] > 0.99 and d == pytest.approx(1.0)
    # slow enough, moving along it or away: free
    for v in ([0.2, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]):
        e, u, d = dut.binding_violation(pts, [0, 0, 1.0], v, P)
        assert e == 0.0 and not np.any(u) and math.isnan(d)
    # beyond range: free
    assert dut.binding_violation(wall(2.5), [0, 0, 1.0], [2.0, 0, 0], P)[0] \
        == 0.0


def test_an_outlier_alone_does_not_bind():
    one = np.array([[0.7, 0.0, 1.0]])
    assert dut.binding_violation(one, [0, 0, 1.0], [1.0, 0, 0], P)[0] == 0.0
    three = np.repeat(one, 3, axis=0)
    assert dut.binding_violation(three, [0, 0, 1.0], [1.0, 0, 0], P)[0] > 0
    # NaN state or empty map: free
    assert dut.binding_violation(three, [np.nan, 0, 1], [1, 0, 0], P)[0] == 0
    assert dut.binding_violation(np.zeros((0, 3)), [0, 0, 1], [1, 0, 0],
                                 P)[0] == 0


@pytest.mark.parametrize("yaw", [0.0, 1.1, -2.5])
def test_brake_command_takes_out_the_approach_and_keeps_the_rest(yaw):
    # obstacle along world +x; the command accelerates toward it and to +y
    c, s = math.cos(yaw), math.sin(yaw)
    a_world = np.array([1.5, 0.8])  # m/s^2
    a_f, a_l = c * a_world[0] + s * a_world[1], -s * a_world[0] + c * a_world[1]
    cmd = [math.atan(-a_l / 9.81), math.atan(a_f / 9.81), 0.3, 0.1]
    out = dut.brake_command(cmd, 0.5, [1.0, 0.0, 0.0], yaw, P)
    f, l_ = 9.81 * math.tan(out[1]), -9.81 * math.tan(out[0])
    a_out = np.array([c * f - s * l_, s * f + c * l_])
    assert a_out[0] == pytest.approx(-P.gain * 0.5, abs=1e-9)  # braking
    assert a_out[1] == pytest.approx(0.8, abs=1e-9)  # across: kept
    assert out[2] == pytest.approx(0.3) and out[3] == 0.1
    # no excess: unchanged
    np.testing.assert_array_equal(dut.brake_command(cmd, 0.0, [1, 0, 0], yaw,
                                                    P), cmd)


def test_brake_command_on_an_obstacle_above():
    out = dut.brake_command([0.0, 0.0, 0.5, 0.0], 0.4, [0.0, 0.0, 1.0],
                            0.0, P)
    assert out[2] == pytest.approx(-0.4)  # climb toward it gone, then down
    assert out[0] == 0.0 and out[1] == 0.0


def test_brake_command_clamps_the_tilt():
    out = dut.brake_command([0.0, 0.0, 0.0, 0.0], 5.0, [1.0, 0.0, 0.0],
                            0.0, P)
    assert out[1] == pytest.approx(-P.max_tilt)


def test_a_drone_pushed_at_a_wall_stops_short_of_it():
    """Point mass, tilt lag 0.1 s, the controller pushing at the full tilt
    toward a wall 2 m ahead from 1.2 m/s: the filtered command stops it
    outside the hull's 0.265 m; unfiltered it hits."""
    pts = wall(2.0, spacing=0.05)

    def fly(filtered):
        p, v, tilt = np.array([0.0, 0.0, 1.0]), np.array([1.2, 0, 0]), 0.0
        dt, closest = 0.01, 9.0
        for _ in range(600):
            cmd = np.array([0.0, 0.21, 0.0, 0.0])
            if filtered:
                e, u, _ = dut.binding_violation(pts, p, v, P)
                cmd = dut.brake_command(cmd, e, u, 0.0, P)
            tilt += (cmd[1] - tilt) * dt / 0.1
            v = v + np.array([9.81 * math.tan(tilt), 0, 0]) * dt
            p = p + v * dt
            closest = min(closest, 2.0 - p[0])
        return closest

    assert fly(True) > 0.265 + 0.1
    assert fly(False) < 0.0


def test_system_ports_and_pass_through_when_disabled():
    def evaluate(params, v):
        system = dut.ApproachLimit(params)
        ctx = system.CreateDefaultContext()
        x = np.zeros(12)
        x[2], x[6] = 1.0, v
        system.GetInputPort("command").FixValue(ctx, [0.0, 0.1, 0.0, 0.0])
        system.GetInputPort("sparse_map").FixValue(
            ctx, AbstractValue.Make(wall(1.0)))
        system.GetInputPort("estimated_state").FixValue(ctx, x)
        return (system.GetOutputPort("command").Eval(ctx),
                system.GetOutputPort("limit").Eval(ctx))

    cmd, limit = evaluate(P, 1.0)
    assert cmd[1] < 0 and limit[0] > 0 and limit[1] == pytest.approx(1.0)
    assert limit[2] == 1.0
    cmd, limit = evaluate(P, 0.1)
    np.testing.assert_allclose(cmd, [0.0, 0.1, 0.0, 0.0])
    assert limit[2] == 0.0 and math.isnan(limit[1])
    cmd, limit = evaluate(dut.ApproachLimitParams(enabled=False), 1.0)
    np.testing.assert_allclose(cmd, [0.0, 0.1, 0.0, 0.0])


@pytest.mark.parametrize("field, value", [
    ("stop_distance", 0.0), ("deceleration", -1.0), ("reaction_time", -0.1),
    ("range", 0.3), ("min_points", 0), ("max_tilt", math.nan)])
def test_params_validated(field, value):
    with pytest.raises(ValueError, match=field):
        dut.ApproachLimitParams(**{field: value})


def test_unseen_direction_speed_limit():
    p = dut.ApproachLimitParams(unseen_speed=0.15)
    # flying sideways (90 deg off the heading) at 0.5 m/s: 0.35 too fast
    e, u = dut.unseen_violation([0.0, 0.5, 0.0], 0.0, p)
    assert e == pytest.approx(0.35) and u == pytest.approx([0, 1, 0])
    # within the view, slow enough, or the limit off: free
    assert dut.unseen_violation([0.5, 0.2, 0.0], 0.0, p)[0] == 0.0
    assert dut.unseen_violation([0.0, 0.1, 0.0], 0.0, p)[0] == 0.0
    assert dut.unseen_violation([0.0, 0.5, 0.0], 0.0, P)[0] == 0.0
    # the heading wraps: yaw 3.1, flying along -x is in view
    assert dut.unseen_violation([-0.5, 0.01, 0.0], 3.1, p)[0] == 0.0


def test_system_reports_what_binds():
    system = dut.ApproachLimit(dut.ApproachLimitParams(unseen_speed=0.15))
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)
    x[2], x[7] = 1.0, 0.6  # sideways, nothing mapped
    system.GetInputPort("command").FixValue(ctx, [-0.1, 0.0, 0.0, 0.0])
    system.GetInputPort("sparse_map").FixValue(
        ctx, AbstractValue.Make(np.zeros((0, 3))))
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    limit = system.GetOutputPort("limit").Eval(ctx)
    assert limit[0] == pytest.approx(0.45) and limit[2] == 2.0
    cmd = system.GetOutputPort("command").Eval(ctx)
    assert cmd[0] > 0  # phi_d > 0: accelerates to the right, braking +y


def test_a_map_not_current_limits_every_direction():
    p = dut.ApproachLimitParams(unseen_speed=0.15)
    assert dut.unseen_violation([0.5, 0.0, 0.0], 0.0, p)[0] == 0.0
    e, u = dut.unseen_violation([0.5, 0.0, 0.0], 0.0, p, blind=True)
    assert e == pytest.approx(0.35) and u == pytest.approx([1, 0, 0])
    system = dut.ApproachLimit(p)
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)
    x[6] = 0.5  # straight ahead, in view
    system.GetInputPort("command").FixValue(ctx, [0.0, 0.1, 0.0, 0.0])
    system.GetInputPort("sparse_map").FixValue(
        ctx, AbstractValue.Make(np.zeros((0, 3))))
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    assert system.GetOutputPort("limit").Eval(ctx)[2] == 0.0
    system.GetInputPort("map_valid").FixValue(ctx, [0.0])
    assert system.GetOutputPort("limit").Eval(ctx)[2] == 2.0
    assert system.GetOutputPort("command").Eval(ctx)[1] < 0  # braking


def test_max_speed_in_every_direction():
    p = dut.ApproachLimitParams(max_speed=1.0)
    e, u = dut.unseen_violation([1.2, 0.0, 0.5], 0.0, p)  # ahead, in view
    assert e == pytest.approx(0.2) and u == pytest.approx([1, 0, 0])
    assert dut.unseen_violation([0.9, 0.0, 0.0], 0.0, p)[0] == 0.0
    both = dut.ApproachLimitParams(max_speed=1.0, unseen_speed=0.15)
    assert dut.unseen_violation([0.0, 0.5, 0.0], 0.0, both)[0] == \
        pytest.approx(0.35)
    assert dut.unseen_violation([0.5, 0.0, 0.0], 0.0, both)[0] == 0.0


def test_std_margin_grows_the_stop_distance():
    p = dut.ApproachLimitParams(std_margin=2.0)
    pts = wall(1.0)
    slow = [0.3, 0.0, 0.0]  # within the limit at 1 m without a margin
    assert dut.binding_violation(pts, [0, 0, 1.0], slow, p)[0] == 0.0
    e, _, _ = dut.binding_violation(pts, [0, 0, 1.0], slow, p, margin=0.4)
    assert e == pytest.approx(0.3 - dut.allowed_speed(1.0, p, 0.4), abs=0.02)
    assert dut.allowed_speed(0.9, p, 0.4) == 0.0
    system = dut.ApproachLimit(p)
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)
    x[2], x[6] = 1.0, 0.3
    system.GetInputPort("command").FixValue(ctx, [0.0, 0.0, 0.0, 0.0])
    system.GetInputPort("sparse_map").FixValue(ctx, AbstractValue.Make(pts))
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    assert system.GetOutputPort("limit").Eval(ctx)[2] == 0.0
    system.GetInputPort("position_std").FixValue(ctx, [0.05, 0.2, 0.01])
    assert system.GetOutputPort("limit").Eval(ctx)[2] == 1.0  # 2 x 0.2 m


def test_sector_violations_one_per_side():
    """Walls ahead (+x) and to the left (+y), flying diagonally into both:
    one sector's violation each, the larger first; one sector: their mean."""
    left = wall(1.0)[:, [1, 0, 2]]  # a wall facing -y at y = 1
    pts = np.vstack((wall(1.0), left))
    v = [0.8, 0.6, 0.0]
    found = dut.sector_violations(pts, [0, 0, 1.0], v, P, sectors=8)
    assert len(found) == 2
    assert found[0][0] >= found[1][0] > 0
    dirs = sorted((c[1] for c in found), key=lambda u: -u[0])
    assert dirs[0][0] > 0.9 and dirs[1][1] > 0.9
    e, u, d = dut.binding_violation(pts, [0, 0, 1.0], v, P)
    assert e == pytest.approx(found[0][0]) and 1.0 <= d < 1.1
    assert dut.sector_violations(pts, [0, 0, 1.0], [0, 0, 0], P,
                                 sectors=8) == []


def unknown_all_around(radius=0.4, spacing=0.15):
    """Unknown voxel centres all around the drone beyond ``radius`` (a
    pocket of free space)."""
    g = np.arange(-1.05, 1.05 + 1e-9, spacing)
    xx, yy, zz = np.meshgrid(g, g, g + 1.0, indexing="ij")
    pts = np.column_stack((xx.ravel(), yy.ravel(), zz.ravel()))
    return pts[np.linalg.norm(pts - [0, 0, 1.0], axis=1) > radius]


def test_a_drone_in_a_pocket_of_unknown_space_stops():
    """A pocket of known space 0.4 m around the drone, the command pulling
    at full tilt to the front left from 0.5 m/s: braking every sector, the
    system stops it within the pocket."""
    unknown = unknown_all_around()

    def fly(params):
        system = dut.ApproachLimit(params)
        ctx = system.CreateDefaultContext()
        system.GetInputPort("sparse_map").FixValue(
            ctx, AbstractValue.Make(np.zeros((0, 3))))
        system.GetInputPort("unknown_points").FixValue(
            ctx, AbstractValue.Make(unknown))
        system.GetInputPort("command").FixValue(ctx, [-0.21, 0.21, 0, 0])
        p, v, tilt = np.array([0.0, 0.0, 1.0]), np.array([0.5, 0.0, 0]), \
            np.zeros(2)
        dt, farthest, bound = 0.01, 0.0, 0
        for _ in range(300):
            x = np.zeros(12)
            x[0:3], x[6:9] = p, v
            system.GetInputPort("estimated_state").FixValue(ctx, x)
            cmd = system.GetOutputPort("command").Eval(ctx)
            tilt += (cmd[:2] - tilt) * dt / 0.1
            a = 9.81 * np.array([math.tan(tilt[1]), -math.tan(tilt[0]), 0])
            v = v + a * dt
            p = p + v * dt
            farthest = max(farthest, float(np.linalg.norm(p - [0, 0, 1.0])))
            bound += system.GetOutputPort("limit").Eval(ctx)[2] == 3.0
        return farthest, bound

    farthest, bound = fly(P)
    assert farthest < 0.4 and bound > 0
    # without the unknown space it leaves the pocket
    farthest, _ = fly(dut.ApproachLimitParams(enabled=False))
    assert farthest > 1.0


def test_intrusion_gain_pushes_a_drone_back_out():
    """At rest 0.2 m inside the stop distance: free without the intrusion
    gain; with it, the limit binds and the command accelerates away."""
    p = dut.ApproachLimitParams(intrusion_gain=1.0)
    assert dut.allowed_speed(0.3, p) == pytest.approx(-0.2)
    assert dut.allowed_speed(0.3, P) == 0.0
    pts = wall(0.3)
    assert dut.binding_violation(pts, [0, 0, 1.0], [0, 0, 0], P)[0] == 0.0
    e, u, _ = dut.binding_violation(pts, [0, 0, 1.0], [0, 0, 0], p)
    assert 0.15 < e <= 0.2 and u[0] > 0.95
    cmd = dut.brake_command([0.0, 0.0, 0.0, 0.0], e, u, 0.0, p)
    assert cmd[1] < 0  # pitch back: away from the wall ahead
    with pytest.raises(ValueError, match="intrusion_gain"):
        dut.ApproachLimitParams(intrusion_gain=-1.0)


def test_brake_command_all_keeps_every_bound_whatever_the_order():
    """Two constraints, ahead (+x) and to the left (+y), and a command
    pushing forward left at full tilt: the result brakes along both (a
    sequence of single brakes depends on its order), and one constraint
    alone is brake_command."""
    cmd = [-0.21, 0.21, 0.0, 0.0]  # forward and to the left, yaw 0
    cons = [(0.3, np.array([1.0, 0.0, 0.0])), (0.1, np.array([0.0, 1.0,
                                                                0.0]))]
    for order in (cons, cons[::-1]):
        out = dut.brake_command_all(cmd, order, 0.0, P)
        a_x = 9.81 * math.tan(out[1])
        a_y = -9.81 * math.tan(out[0])
        assert a_x <= -P.gain * 0.3 + 1e-9 and a_y <= -P.gain * 0.1 + 1e-9
    one = dut.brake_command_all(cmd, cons[:1], 0.0, P)
    np.testing.assert_allclose(one, dut.brake_command(cmd, 0.3, cons[0][1],
                                                      0.0, P))
    np.testing.assert_allclose(dut.brake_command_all(cmd, [], 0.0, P), cmd)


def test_reused_violation_equals_a_fresh_evaluation():
    """The last result is reused while the values it reads are the same
    (the IMU rates in estimated_state change, nothing else); any change
    of a read value gives a fresh system's result."""
    rng = np.random.default_rng(3)
    pts = wall(0.9) + rng.normal(0, 0.01, (len(wall(0.9)), 3))
    unknown = unknown_all_around()

    def limit_and_command(system, ctx, x, cloud, valid):
        system.GetInputPort("command").FixValue(ctx, [0.05, 0.1, 0.1, 0])
        system.GetInputPort("sparse_map").FixValue(
            ctx, AbstractValue.Make(cloud))
        system.GetInputPort("unknown_points").FixValue(
            ctx, AbstractValue.Make(unknown))
        system.GetInputPort("map_valid").FixValue(ctx, [valid])
        system.GetInputPort("estimated_state").FixValue(ctx, x)
        return np.concatenate((system.GetOutputPort("limit").Eval(ctx),
                               system.GetOutputPort("command").Eval(ctx)))

    reused = dut.ApproachLimit(P)
    ctx = reused.CreateDefaultContext()
    x = np.zeros(12)
    x[2], x[6], x[7] = 1.0, 0.8, 0.2
    cases = []
    for k in range(6):
        y = x.copy()
        y[9:12] = rng.normal(size=3)  # rates: not read
        if k >= 3:
            y[6] += 0.1 * k  # faster: read
        cloud = pts if k != 5 else pts[:-3]
        cases.append((y, cloud, 1.0 if k != 4 else 0.0))
    for y, cloud, valid in cases:
        fresh = dut.ApproachLimit(P)
        expected = limit_and_command(fresh, fresh.CreateDefaultContext(), y,
                                     cloud, valid)
        got = limit_and_command(reused, ctx, y, cloud, valid)
        assert np.array_equal(got, expected, equal_nan=True)
    assert cases[0][0][6] != cases[3][0][6]


def test_unknown_vertical_scale_treats_the_hull_as_flat():
    """Unknown voxels 0.3 m above the drone, which climbs at 0.3 m/s:
    within the 0.45 m stop distance of a sphere they bind (the climb is
    braked); with unknown_vertical_scale 2 they count as 0.6 m up and the
    climb is free, while the same voxels ahead still bind."""
    grid = np.array([[x, y, 1.3] for x in (-0.1, 0.0, 0.1)
                     for y in (-0.1, 0.0, 0.1)])
    x = np.zeros(12)
    x[2], x[8] = 1.0, 0.3

    def binding(points, scale):
        system = dut.ApproachLimit(dut.ApproachLimitParams(
            unknown_vertical_scale=scale, unknown_sectors=1))
        ctx = system.CreateDefaultContext()
        system.GetInputPort("command").FixValue(ctx, [0, 0, 0.3, 0])
        system.GetInputPort("sparse_map").FixValue(
            ctx, AbstractValue.Make(np.zeros((0, 3))))
        system.GetInputPort("unknown_points").FixValue(
            ctx, AbstractValue.Make(points))
        system.GetInputPort("estimated_state").FixValue(ctx, x)
        return system.GetOutputPort("limit").Eval(ctx)[2]

    assert binding(grid, 1.0) == 3.0
    assert binding(grid, 2.0) == 0.0
    # the same patch turned to stand 0.3 m ahead (x), the drone flying at it
    ahead = np.column_stack((grid[:, 2] - 1.0, grid[:, 1], grid[:, 0] + 1.0))
    x[6], x[8] = 0.3, 0.0
    assert binding(ahead, 2.0) == 3.0
    with pytest.raises(ValueError, match="unknown_vertical_scale"):
        dut.ApproachLimitParams(unknown_vertical_scale=0.5)
