"""The voxel-grid planner's kernels: a path around a wall of occupied
voxels, never through unknown/occupied ones, none when enclosed."""

from __future__ import annotations

import numpy as np
import pytest

import uavlab.systems.planning.voxel_search as dut
from uavlab.systems.vision.free_space import VoxelGrid

GRID = VoxelGrid.from_bounds([0.0, 0.0, 0.0], [4.0, 4.0, 1.5], 0.1)


def walled(gap=True):
    """All free but a wall of non-free voxels at x in [2.0, 2.1), across
    y < 3 (with ``gap``: open for y >= 3) and every z."""
    free = np.ones(GRID.shape, bool)
    i = int(round(2.0 / 0.1))
    free[i, :30 if gap else None, :] = False
    return free


def samples_of(points, step=0.02):
    out = []
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        out.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    return np.vstack(out)


def test_passable_keeps_clearance_from_non_free_voxels_and_the_outside():
    free = walled()
    mask = dut.passable(free, GRID.voxel, 0.3)
    idx = np.argwhere(mask)
    centres = GRID.centres(idx)
    assert mask.any()
    # the wall's voxel centres are at x = 2.05, y <= 2.95
    near_wall = (np.abs(centres[:, 0] - 2.05) < 0.3 - 1e-9) & (
        centres[:, 1] < 2.95)
    assert not near_wall.any()
    assert centres[:, 2].min() >= 0.3 - 0.05 - 1e-9  # the floor outside
    assert not dut.passable(np.zeros(GRID.shape, bool), 0.1, 0.3).any()


def test_finds_a_path_around_a_wall_and_stays_in_passable_voxels():
    free = walled()
    start, goal = np.array([1.0, 1.0, 0.75]), np.array([3.0, 1.0, 0.75])
    found = dut.plan_path(free, GRID, start, [goal], clearance=0.3)
    assert found is not None and found.goal == 0
    assert np.allclose(found.points[0], start)
    assert np.allclose(found.points[-1], goal)
    # around the wall's open end (y >= 3), not through it
    assert found.points[:, 1].max() > 3.0
    assert found.length > 2 * np.hypot(1.0, 2.3) - 0.2
    mask = dut.passable(free, GRID.voxel, 0.3)
    idx, inside = GRID.index(samples_of(found.points))
    assert inside.all()
    assert mask[idx[:, 0], idx[:, 1], idx[:, 2]].all()


def test_never_enters_unknown_voxels():
    rng = np.random.default_rng(3)
    free = rng.random(GRID.shape) > 0.04  # scattered unknown voxels
    free[:, :, :3] = True
    start, goal = np.array([0.6, 0.6, 0.75]), np.array([3.4, 3.4, 0.75])
    found = dut.plan_path(free, GRID, start, [goal], clearance=0.12,
                          fallback=True)
    assert found is not None
    idx, inside = GRID.index(samples_of(found.points[1:]))
    assert inside.all() and free[idx[:, 0], idx[:, 1], idx[:, 2]].all()


def test_returns_none_when_enclosed():
    free = np.zeros(GRID.shape, bool)
    free[5:15, 5:15, 3:12] = True  # a free pocket, unknown around it
    start, goal = np.array([1.0, 1.0, 0.75]), np.array([3.0, 3.0, 0.75])
    assert dut.plan_path(free, GRID, start, [goal], clearance=0.2) is None
    # the fallback stays in the pocket, nearest the goal
    found = dut.plan_path(free, GRID, start, [goal], clearance=0.2,
                          fallback=True)
    assert found is not None and found.goal == -1
    assert np.all(found.points[:, :2] < 1.5)
    assert found.points[-1, 0] > 1.2 and found.points[-1, 1] > 1.2
    # a wall without a gap: nothing beyond it is reachable
    assert dut.plan_path(walled(gap=False), GRID, [1.0, 1.0, 0.75],
                         [[3.0, 1.0, 0.75]], clearance=0.3) is None


def test_start_outside_the_passable_voxels_joins_the_nearest():
    free = walled()
    start = np.array([1.85, 1.0, 0.75])  # 0.2 m from the wall's centres
    found = dut.plan_path(free, GRID, start, [[1.0, 3.5, 0.75]],
                          clearance=0.3)
    assert found is not None and np.allclose(found.points[0], start)
    assert np.linalg.norm(found.points[1] - start) <= 0.6 + 1e-9


@pytest.mark.parametrize("shape", [(3, 4, 5), (6, 6, 6)])
def test_voxel_graph_matches_a_brute_force_26_neighbourhood(shape):
    rng = np.random.default_rng(0)
    mask = rng.random(shape) > 0.3
    graph = dut.voxel_graph(mask, 0.5).toarray()
    expect = np.zeros_like(graph)
    for a in np.ndindex(shape):
        for b in np.ndindex(shape):
            d = np.subtract(b, a)
            if mask[a] and mask[b] and 0 < np.abs(d).max() <= 1:
                expect[np.ravel_multi_index(a, shape),
                       np.ravel_multi_index(b, shape)] = 0.5 * np.linalg.norm(d)
    assert np.allclose(graph, expect)


def test_prune_keeps_the_ends_and_only_passable_shortcuts():
    free = walled()
    mask = dut.passable(free, GRID.voxel, 0.3)
    pts = np.array([[1.0, 1.0, 0.75], [1.0, 2.0, 0.75], [1.0, 3.5, 0.75],
                    [2.0, 3.5, 0.75], [3.0, 3.5, 0.75], [3.0, 1.0, 0.75]])
    out = dut.prune(pts, mask, GRID)
    assert np.allclose(out[0], pts[0]) and np.allclose(out[-1], pts[-1])
    assert len(out) < len(pts)
    for a, b in zip(out[:-1], out[1:]):
        assert dut.segment_passable(mask, GRID, a, b)


def test_vertical_clearance_is_an_ellipsoid():
    # a free slab 0.4 m tall (z in [0.5, 0.9)): no voxel centre is 0.3 m
    # from the non-free voxels' centres in every direction, but with 0.2 m
    # up and down the slab's middle two are passable
    free = np.zeros(GRID.shape, bool)
    free[:, :, 5:9] = True
    assert not dut.passable(free, 0.1, 0.3).any()
    mask = dut.passable(free, 0.1, 0.3, vertical=0.2)
    z = GRID.centres(np.argwhere(mask))[:, 2]
    assert len(z) and np.allclose(np.unique(np.round(z, 2)), [0.65, 0.75])
