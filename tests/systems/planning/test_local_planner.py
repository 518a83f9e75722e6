"""The local planner's system: the reference while its way is clear, a
detour through known free space round a wall across it, the hold when
nothing is reachable, and its look target."""

from __future__ import annotations

import numpy as np
import pytest

import uavlab.systems.planning.local_planner as dut
from uavlab.systems.planning.polyline import arc_lengths, point_at, project
from uavlab.systems.vision.free_space import VoxelGrid

GRID = VoxelGrid.from_bounds([0.0, 0.0, 0.0], [4.0, 4.0, 1.5], 0.1)


class Line:
    """A reference along +x at y = 1, z = 0.75, 0.3 m/s from x = 0.5."""

    def evaluate(self, t):
        return ((0.5 + 0.3 * t, 1.0, 0.75), (0.3, 0.0, 0.0),
                (0.0, 0.0, 0.0))


def make(free, params=dut.LocalPlannerParams(clearance=0.3, rate=20.0)):
    system = dut.LocalPlanner(Line(), GRID, params)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("free_voxels").FixValue(ctx, free)
    return system, ctx


def step(system, ctx, position, t):
    ctx.SetTime(t)
    x = np.zeros(12)
    x[0:3] = position
    system.GetInputPort("estimated_state").FixValue(ctx, x)
    after = system.CreateDefaultContext()
    system.CalcForcedUnrestrictedUpdate(ctx, after.get_mutable_state())
    ctx.SetAbstractState(0, after.get_abstract_state(0).get_value())
    return system.planner(ctx)


def wall(gap=True):
    free = np.ones(GRID.shape, bool)
    free[20, :30 if gap else None, :] = False  # x in [2.0, 2.1)
    return free


def test_flies_the_reference_while_its_way_is_clear():
    system, ctx = make(np.ones(GRID.shape, bool))
    s = step(system, ctx, [0.5, 1.0, 0.75], 0.0)
    assert s.status == dut.NOMINAL and s.path is None
    ref = system.GetOutputPort("reference").Eval(ctx)
    assert np.allclose(ref, [0.5, 1.0, 0.75, 0.3, 0, 0, 0, 0, 0])
    look = system.GetOutputPort("look_target").Eval(ctx)
    assert look[3] == 1.0 and look[0] == pytest.approx(0.5 + 0.3 * 1.5)


def test_detours_round_a_wall_across_the_reference_to_its_next_point():
    system, ctx = make(wall())
    # r(4) at x = 1.7: 0.35 m from the wall's voxel centres, passable for
    # less than clear_ahead (1 s) ahead
    at = [1.6, 1.0, 0.75]
    s = step(system, ctx, at, 4.0)
    assert s.status == dut.TO_REFERENCE
    # the goal: a reference point past the wall, the path round its end
    assert s.goal[0] > 2.3 and s.goal[1] == pytest.approx(1.0)
    assert s.path[:, 1].max() > 3.0
    status = system.GetOutputPort("status").Eval(ctx)
    assert status[0] == 1.0 and status[5] == pytest.approx(
        arc_lengths(s.path)[-1])
    ref = system.GetOutputPort("reference").Eval(ctx)
    # the carrot, moving along the path (not the blocked reference)
    assert np.linalg.norm(ref[3:6]) == pytest.approx(0.5)
    assert np.linalg.norm(ref[:3] - at) < 0.1
    path = system.GetOutputPort("path").Eval(ctx)
    assert path[0] == len(s.path)
    assert np.allclose(path[1:4], s.path[0])
    # the carrot never runs more than lead ahead of a held drone
    for k in range(40):
        s = step(system, ctx, at, 4.0 + 0.05 * (k + 1))
        assert s.carrot <= project(s.path, at) + 0.6 + 1e-9
    look = system.GetOutputPort("look_target").Eval(ctx)
    assert look[3] == 1.0 and np.allclose(look[:3], s.goal)


def test_holds_when_nothing_is_reachable_and_scans():
    free = np.zeros(GRID.shape, bool)
    system, ctx = make(free)
    free[:, :, :] = False
    free[0, 0, 0] = True  # something carved, nothing passable
    system.GetInputPort("free_voxels").FixValue(ctx, free)
    s = step(system, ctx, [1.0, 1.0, 0.75], 0.0)
    assert s.status == dut.HOLD
    ref = system.GetOutputPort("reference").Eval(ctx)
    assert np.allclose(ref[:3], [1.0, 1.0, 0.75]) and not ref[3:].any()
    assert system.GetOutputPort("look_target").Eval(ctx)[3] == 2.0


def test_nothing_carved_yet_flies_the_reference():
    system, ctx = make(np.zeros(GRID.shape, bool))
    s = step(system, ctx, [0.5, 1.0, 0.75], 0.0)
    assert s.status == dut.NOMINAL


def test_polyline_arc_length_point_and_projection():
    P = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 2.0, 0]])
    assert np.allclose(arc_lengths(P), [0, 1, 3])
    q, u = point_at(P, 2.0)
    assert np.allclose(q, [1, 1, 0]) and np.allclose(u, [0, 1, 0])
    assert np.allclose(point_at(P, 9.0)[0], [1, 2, 0])
    assert project(P, [1.5, 1.5, 0]) == pytest.approx(2.5)
    assert project(P, [-1.0, 0.2, 0]) == pytest.approx(0.0)


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="clearance"):
        dut.LocalPlannerParams(clearance=0.0)
    with pytest.raises(ValueError, match="clear_ahead"):
        dut.LocalPlannerParams(clear_ahead=10.0, horizon=6.0)


def test_route_clock_waits_for_a_held_drone():
    # max_lead 1 s: a drone held at x = 0.8 (r(1) = 0.8) sees the flown
    # reference stop 1 s of route ahead of it, r(2) at x = 1.1, at rest
    params = dut.LocalPlannerParams(clearance=0.3, rate=20.0, max_lead=1.0)
    system, ctx = make(np.ones(GRID.shape, bool), params)
    for k in range(100):  # 5 s
        s = step(system, ctx, [0.8, 1.0, 0.75], 0.05 * k)
    assert s.route == pytest.approx(1.0 + 0.5 / 0.3, abs=0.11)
    ctx.SetTime(5.0)
    ref = system.GetOutputPort("reference").Eval(ctx)
    assert ref[0] == pytest.approx(0.5 + 0.3 * (s.route + 1.0))
    assert np.allclose(ref[3:], 0.0)  # tau no longer moves
    # the latest point within the window and the tolerance (x 1.4 at 3 s)
    assert dut.route_clock(Line(), 0.0, 10.0, [1.3, 1.0, 0.75], 3.0, 0.1,
                           0.3) == pytest.approx(3.0)
    # never past t
    assert dut.route_clock(Line(), 0.0, 2.0, [1.3, 1.0, 0.75], 3.0, 0.1,
                           0.3) == pytest.approx(2.0)
    assert dut.route_clock(Line(), 0.0, 10.0, [9.0, 1.0, 0.75], 3.0, 0.1,
                           0.3) == 0.0
