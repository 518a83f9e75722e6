"""Free space carved from lines of sight: a wall seen past a box without
texture leaves the box unknown; the system's ports; the braking filter
stops a drone before unknown space."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue

import uavlab.systems.controllers.approach_limit as approach
import uavlab.systems.vision.free_space as dut

GRID = dut.VoxelGrid.from_bounds([-1.0, -2.0, 0.0], [4.0, 2.0, 2.0], 0.1)
CAMERA = np.array([0.0, 0.0, 1.0])
BOX = (np.array([1.4, -0.3, 0.7]), np.array([1.8, 0.3, 1.3]))  # no texture


def seen_wall(x=3.0, spacing=0.05):
    """Points of a wall at ``x`` that the camera sees past BOX (its lines
    of sight through the box are hidden), and the hidden ones."""
    g = np.arange(-1.5, 1.5 + 1e-9, spacing)
    yy, zz = np.meshgrid(g, g + 1.0)
    pts = np.column_stack((np.full(yy.size, x), yy.ravel(), zz.ravel()))
    # the line of sight's point at the box's near face x
    s = (BOX[0][0] - CAMERA[0]) / (pts[:, 0] - CAMERA[0])
    at = CAMERA + s[:, None] * (pts - CAMERA)
    hidden = np.all((at[:, 1:] >= BOX[0][1:]) & (at[:, 1:] <= BOX[1][1:]),
                    axis=1)
    return pts[~hidden], pts[hidden]


def inside(points, lo, hi):
    return np.all((points >= lo) & (points <= hi), axis=1)


def test_grid_index_and_centres_round_trip():
    idx, ok = GRID.index([[0.05, -1.95, 0.05], [4.5, 0, 0], [np.nan, 0, 0]])
    assert ok.tolist() == [True, False, False]
    assert idx[0].tolist() == [10, 0, 0]
    np.testing.assert_allclose(GRID.centres(idx[:1]), [[0.05, -1.95, 0.05]])
    offsets = GRID.ball_offsets(0.25)
    assert len(offsets) == len({tuple(o) for o in offsets})
    assert np.all(np.linalg.norm(offsets * 0.1, axis=1) <= 0.25)
    assert [0, 0, 2] in offsets.tolist() and [0, 0, 3] not in \
        offsets.tolist()


def test_a_box_without_points_stays_unknown():
    visible, _ = seen_wall()
    free = np.zeros(GRID.shape, bool)
    n = dut.carve_lines_of_sight(free, GRID, CAMERA, visible,
                                 end_margin=0.3, max_length=5.0)
    assert n == free.sum() > 0
    centres = GRID.centres(np.argwhere(free))
    # nothing inside the box (shrunk by a voxel: a line of sight may
    # graze its edge voxels) nor within end_margin of the wall is free
    assert not inside(centres, BOX[0] + 0.1, BOX[1] - 0.1).any()
    assert centres[:, 0].max() < 3.0 - 0.3 + 0.1
    # the space beside the box, in front of the wall, is
    beside = GRID.index([[2.0, 0.8, 1.0], [0.5, 0.3, 1.0]])[0]
    assert free[tuple(beside.T)].all()
    # and behind it, in its shadow, or before it, is not (no line of
    # sight ends there: a box without points hides what is in front of it)
    shadow = GRID.index([[2.3, 0.0, 1.0], [0.8, 0.0, 1.0]])[0]
    assert not free[tuple(shadow.T)].any()


def test_lines_of_sight_stop_at_max_length_and_ignore_nan():
    free = np.zeros(GRID.shape, bool)
    dut.carve_lines_of_sight(free, GRID, CAMERA,
                             [[3.9, 0.0, 1.0], [np.nan, 0.0, 1.0]],
                             end_margin=0.0, max_length=1.0)
    centres = GRID.centres(np.argwhere(free))
    assert len(centres) > 0 and centres[:, 0].max() < 1.1
    assert dut.carve_lines_of_sight(free, GRID, [np.nan] * 3, [[1, 0, 1]],
                                    0.0, 1.0) == 0


def test_unknown_within_and_mark_ball():
    free = np.zeros(GRID.shape, bool)
    offsets = GRID.ball_offsets(0.5)
    unknown = dut.unknown_within(free, GRID, CAMERA, offsets)
    assert len(unknown) == len(offsets)
    assert np.all(np.linalg.norm(unknown - CAMERA, axis=1) <= 0.5 + 0.09)
    dut.mark_ball(free, GRID, CAMERA, GRID.ball_offsets(0.2))
    left = dut.unknown_within(free, GRID, CAMERA, offsets)
    assert len(left) == len(offsets) - len(GRID.ball_offsets(0.2))
    assert np.all(np.linalg.norm(left - CAMERA, axis=1) > 0.15)
    assert dut.unknown_within(free, GRID, [9.0, 0, 1], offsets).shape == \
        (0, 3)


def test_unknown_within_keeps_the_frontier_beyond_the_dense_radius():
    """A free slab x < 1 m: beyond 0.3 m only its unknown face (x in
    [1, 1.1)) is reported; within 0.3 m every unknown voxel."""
    free = np.zeros(GRID.shape, bool)
    free[:20] = True  # x < 1.0
    offsets = GRID.ball_offsets(1.5)
    everything = dut.unknown_within(free, GRID, [0.85, 0.05, 1.05], offsets)
    some = dut.unknown_within(free, GRID, [0.85, 0.05, 1.05], offsets,
                              all_within=0.3)
    assert 0 < len(some) < len(everything)
    far = np.linalg.norm(some - [0.85, 0.05, 1.05], axis=1) > 0.31
    assert np.all(some[far, 0] < 1.1)  # the face only
    def within(points, r=0.29):
        return int((np.linalg.norm(points - [0.85, 0.05, 1.05], axis=1)
                    <= r).sum())

    assert within(some) == within(everything) > 0


def update(system, ctx):
    """One carving update of ``ctx`` (its result written back)."""
    after = system.CreateDefaultContext()
    system.CalcForcedUnrestrictedUpdate(ctx, after.get_mutable_state())
    ctx.SetAbstractState(0, after.get_abstract_state(0).get_value())


def make_system(params=dut.FreeSpaceParams(voxel=0.1)):
    system = dut.FreeSpaceMap(params, [-1.0, -2.0, 0.0], [4.0, 2.0, 2.0])
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)
    x[:3] = CAMERA
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    return system, ctx


def view(points):
    return AbstractValue.Make(np.vstack((CAMERA, points)))


def test_system_reports_nothing_before_its_first_view_then_unknown_space():
    system, ctx = make_system()
    visible, _ = seen_wall()
    system.GetInputPort("view_points").FixValue(ctx, view(visible))
    assert system.GetOutputPort("unknown_points").Eval(ctx).shape == (0, 3)
    system.GetInputPort("map_valid").FixValue(ctx, [0.0])
    update(system, ctx)
    assert not system.space(ctx).carved  # the map not current: not carved
    system.GetInputPort("map_valid").FixValue(ctx, [1.0])
    update(system, ctx)
    unknown = system.GetOutputPort("unknown_points").Eval(ctx)
    assert system.space(ctx).carved and len(unknown) > 0
    assert np.all(np.linalg.norm(unknown - CAMERA, axis=1)
                  <= system.params.range + 0.09)
    # the box's faces are reported, the take-off ball is free
    assert inside(unknown, BOX[0], BOX[1]).any()
    assert np.all(np.linalg.norm(unknown - CAMERA, axis=1) > 0.5)
    # and only the take-off place: moved on, the drone's ball is not marked
    x = np.zeros(12)
    x[:3] = [0.0, -1.0, 1.0]
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    update(system, ctx)
    unknown = system.GetOutputPort("unknown_points").Eval(ctx)
    assert np.min(np.linalg.norm(unknown - x[:3], axis=1)) < 0.1
    summary = system.GetOutputPort("free_space").Eval(ctx)
    assert 0 < summary[0] < 1 and summary[1] == len(unknown)


def test_a_weak_view_is_not_carved():
    system, ctx = make_system()
    visible, _ = seen_wall()
    system.GetInputPort("view_points").FixValue(ctx, view(visible[:5]))
    update(system, ctx)
    assert not system.space(ctx).carved


def test_a_drone_flown_at_an_unmapped_box_stops_short_of_it():
    """The box has no map point; a point mass pushed at it at full tilt
    from 1 m/s: braking for the unknown space, it stops outside the hull;
    braking for map points only (there are none on the box), it hits."""
    visible, _ = seen_wall()
    free = np.zeros(GRID.shape, bool)
    dut.carve_lines_of_sight(free, GRID, CAMERA, visible, 0.3, 5.0)
    offsets = GRID.ball_offsets(2.0)
    p_lim = approach.ApproachLimitParams()

    def fly(unknown_space):
        p, v, tilt = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0]), 0.0
        dt, closest = 0.01, 9.0
        for _ in range(500):
            cmd = np.array([0.0, 0.21, 0.0, 0.0])
            e, u, _ = approach.binding_violation(visible, p, v, p_lim)
            if unknown_space:
                e2, u2, _ = approach.binding_violation(
                    dut.unknown_within(free, GRID, p, offsets), p, v,
                    approach.ApproachLimitParams(stop_distance=0.45))
                if e2 > e:
                    e, u = e2, u2
            cmd = approach.brake_command(cmd, e, u, 0.0, p_lim)
            tilt += (cmd[1] - tilt) * dt / 0.1
            v = v + np.array([9.81 * math.tan(tilt), 0, 0]) * dt
            p = p + v * dt
            closest = min(closest, BOX[0][0] - p[0])
        return closest

    assert fly(True) > 0.265
    assert fly(False) < 0.0


@pytest.mark.parametrize("field, value", [
    ("voxel", 0.0), ("end_margin", -0.1), ("range", math.nan),
    ("min_rays", 0), ("rate", -1.0)])
def test_params_validated(field, value):
    with pytest.raises(ValueError, match=field):
        dut.FreeSpaceParams(**{field: value})


def test_bounds_validated():
    with pytest.raises(ValueError, match="bounds"):
        dut.VoxelGrid.from_bounds([0, 0, 0], [1, 1, 0], 0.1)


def test_mark_observed_is_the_camera_frustum():
    """A camera at CAMERA looking along +x (z_C = x_W, x_C = -y_W, y_C =
    -z_W), 90 deg wide and 60 deg tall, 2 m deep: voxels ahead within the
    angles are observed, those behind, beside, above or beyond are not."""
    R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    K = np.array([[100.0, 0, 100.0], [0, 100.0 * math.tan(math.pi / 4)
                                      / math.tan(math.pi / 6), 50.0],
                  [0, 0, 1]])
    size = (200, 100)
    observed = np.zeros(GRID.shape, bool)
    dut.mark_observed(observed, GRID, CAMERA, R_WC, K, size, 2.0)
    look = lambda p: bool(observed[tuple(GRID.index([p])[0][0])])  # noqa
    assert look([1.0, 0.0, 1.0]) and look([1.5, 1.2, 1.0])  # ahead, 39 deg
    assert not look([-0.5, 0.0, 1.0])  # behind
    assert not look([1.0, 1.5, 1.0])  # 56 deg aside
    assert not look([0.5, 0.0, 1.6])  # 50 deg above
    assert not look([2.6, 0.0, 1.0])  # beyond the depth


def test_system_splits_observed_from_never_observed_unknown_space():
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA

    system = dut.FreeSpaceMap(dut.FreeSpaceParams(voxel=0.1),
                              [-1.0, -2.0, 0.0], [4.0, 2.0, 2.0],
                              camera=FORWARD_CAMERA)
    ctx = system.CreateDefaultContext()
    x = np.zeros(12)
    x[:3] = CAMERA  # yaw 0: the forward camera looks along +x
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    visible, _ = seen_wall()
    system.GetInputPort("view_points").FixValue(ctx, view(visible))
    update(system, ctx)
    occluded = system.GetOutputPort("unknown_points").Eval(ctx)
    never = system.GetOutputPort("unobserved_points").Eval(ctx)
    assert len(occluded) > 0 and len(never) > 0
    # the unmapped box ahead is occluded (looked at, not seen through),
    # what lies behind the camera was never observed
    assert inside(occluded, BOX[0], BOX[1]).any()
    assert not inside(never, BOX[0], BOX[1]).any()
    assert np.all(occluded[:, 0] > CAMERA[0]) and (never[:, 0] < 0).any()


def _mark_observed_all(observed, grid, camera_centre, R_WC, K, size, depth):
    """The reference mark_observed replaced: every voxel centre projected."""
    centres = grid.centres(np.argwhere(np.ones(grid.shape, bool)))
    x_C = (centres - np.asarray(camera_centre, float)) @ np.asarray(R_WC)
    z = x_C[:, 2]
    ahead = (z > 1e-3) & (z <= depth)
    zs = np.where(ahead, z, 1.0)
    u = K[0][0] * x_C[:, 0] / zs + K[0][2]
    v = K[1][1] * x_C[:, 1] / zs + K[1][2]
    seen = ahead & (u >= 0) & (u <= size[0]) & (v >= 0) & (v <= size[1])
    observed.reshape(-1)[seen] = True


def _unknown_indices_all(free, grid, position, offsets, all_within):
    """The reference unknown_indices replaced (frontier of every voxel)."""
    around, kept = grid.around(position, offsets)
    unknown = ~free[around[:, 0], around[:, 1], around[:, 2]]
    near = np.linalg.norm(offsets[kept], axis=1) * grid.voxel <= all_within
    shape = np.asarray(grid.shape)
    frontier = np.zeros(len(around), bool)
    for axis in range(3):
        for step in (-1, 1):
            n = around.copy()
            n[:, axis] += step
            inb = (n[:, axis] >= 0) & (n[:, axis] < shape[axis])
            frontier[inb] |= free[n[inb, 0], n[inb, 1], n[inb, 2]]
    return around[unknown & (near | frontier)]


@pytest.mark.parametrize("seed", range(20))
def test_kernels_equal_their_references_on_random_views(seed):
    """mark_observed (the frustum's box only) and unknown_indices (the
    frontier of the far voxels only, a padded grid) give the whole-grid
    references' voxels exactly."""
    from pydrake.math import RollPitchYaw

    from uavlab.systems.sensors.cameras import FORWARD_CAMERA

    rng = np.random.default_rng(seed)
    K = FORWARD_CAMERA.intrinsic_matrix()
    size = (FORWARD_CAMERA.width, FORWARD_CAMERA.height)
    free = rng.uniform(size=GRID.shape) < 0.3
    a = np.zeros(GRID.shape, bool)
    b = np.zeros(GRID.shape, bool)
    for k in range(5):  # the first view from inside the grid
        c = rng.uniform([-1.5, -2.5, -0.5], [4.5, 2.5, 2.5]) if k else \
            rng.uniform([-0.5, -1.5, 0.5], [3.5, 1.5, 1.5])
        R = RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)).ToRotationMatrix() \
            .matrix()
        depth = float(rng.uniform(0.5, 6.0))
        dut.mark_observed(a, GRID, c, R, K, size, depth)
        _mark_observed_all(b, GRID, c, R, K, size, depth)
        assert np.array_equal(a, b)
        offsets = GRID.ball_offsets(float(rng.uniform(0.2, 1.5)))
        within = float(rng.uniform(0.0, 1.0))
        assert np.array_equal(
            dut.unknown_indices(free, GRID, c, offsets, within),
            _unknown_indices_all(free, GRID, c, offsets, within))
    assert a.any()
