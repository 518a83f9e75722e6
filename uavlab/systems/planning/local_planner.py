"""A local planner in the carved free-space map: detours through known
free space where the reference runs through unknown or occupied space
(future work 7.3).

The drone tracks a time-parametrised reference r(t) (the lemniscate); the
free-space map (`uavlab.systems.vision.free_space.FreeSpaceMap`) knows where the
SLAM has seen through. Every ``1/rate`` s the planner samples the
reference ahead, S_k = r(t + k h) for k = 0..horizon/h, and checks them
against the passable voxels (`uavlab.systems.planning.voxel_search.passable`:
free and ``clearance`` from every non-free voxel):

- the way ahead is clear when S_0 .. S_m (m h = ``clear_ahead``) are all
  passable and the segment from the drone to S_0 crosses free voxels
  only: the reference itself is flown (a detour is left there: the
  reference rejoined);
- otherwise a path is planned (`voxel_search.plan_path`: Dijkstra on the
  26-connected passable voxels) from the drone to the earliest passable
  and reachable S_k past the first blocked one (past S_0 when only the
  segment to it is blocked) and at most ``max_skip`` past it, "the next
  reachable point of the reference"; when
  none is, to the reachable voxel nearest the first blocked S_k (the
  edge of the known space toward it: go as far as is known and look),
  and when not even that, the drone holds where it is (the safe stop).

On a detour the controller tracks a carrot moving along the path at
``speed``, never more than ``lead`` (arc length) ahead of the drone's
projection on the path, so a drone held back by the braking filter does
not lose it; its velocity is speed times the path's tangent while it
moves, 0 when held. Every path lies in known free space and carving only
frees voxels, so the path stays flyable while the map grows; the
braking-distance filter (`uavlab.systems.controllers.approach_limit`) still
checks the flown command: a safe stop is always available (FASTER's
"safe in known free space, optimistic in unknown": Tordesillas et al.,
IEEE T-RO 2021, with the unknown left to the braking filter).

With ``max_lead`` finite, the reference is flown on a route clock
instead of the wall clock (the route in order, at the drone's pace): the
route time tau advances to the latest reference time in [tau, tau +
``route_window``] whose point lies within ``route_tolerance`` of the
drone (never past t), and the reference flown, and sampled, is

    r(sigma),   sigma = min(t, tau + max_lead),

so it never runs more than max_lead ahead of where the drone has got
along the route (a drone held back by the unknown space otherwise chases
a reference that has gone on, and looks where it went); its velocity is
scaled by tau's rate while it waits.

The ``look_target`` output is where the one camera should look
(perception-aware yaw, as in Falanga et al.'s PAMPC, IROS 2018): the
unknown space the drone is about to enter. Flying the reference, the first
sample S_k not passable (or the reference ``look_time`` ahead, all clear);
on a detour to a reference point, that goal; at the edge of the known
space (no reference point reachable) or holding, the first blocked sample
with the scan flag (`uavlab.systems.references.heading.TravelHeading` sweeps the
yaw about it).

`LocalPlanner` is the Drake system; the math is in
`uavlab.systems.planning.voxel_search` and `uavlab.systems.planning.polyline`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from uavlab.systems.planning.polyline import arc_lengths, point_at, project
from uavlab.systems.planning.voxel_search import (
    passable,
    plan_path,
    segment_passable,
)
from uavlab.systems.validation import require

# status codes (the ``status`` output's 2nd entry)
NOMINAL, TO_REFERENCE, TO_FRONTIER, HOLD = 0, 1, 2, 3
MAX_VERTICES = 12  # the ``path`` output's vertices (the rest left out)


@dataclass(frozen=True)
class LocalPlannerParams:
    """The local planner (module doc).

    clearance: a passable voxel's distance to every non-free voxel's
        centre [m] (the hull 0.265 m and a margin: the braking filter's
        unknown_stop_distance 0.45 m).
    vertical_clearance: the clearance up and down [m] (the hull is
        flat; at most ``clearance``; 0: ``clearance``).
    start_radius: a drone in no passable voxel starts from one this near
        [m].
    horizon: the reference is sampled this far ahead [s].
    sample_step: h, the samples' spacing [s].
    clear_ahead: the reference is flown while this much of it ahead is
        passable [s].
    max_skip: a detour's goal is at most this far (in the reference's
        time) past the first blocked sample [s]: a farther one would skip
        a stretch of the route (the lemniscate's crossing point, reachable
        from the start, is always a few seconds ahead); farther, the edge
        of the known space toward the blocked sample is the goal.
    look_time: the look target when all is clear: the reference this far
        ahead [s].
    speed: the carrot's speed along a detour [m/s].
    lead: the carrot at most this far (arc length) ahead of the drone's
        projection on the path [m].
    max_lead: the reference flown at most this far ahead of the route
        clock [s] (module doc; inf: the wall clock, r(t)).
    route_window: the route clock looks this far ahead [s].
    route_tolerance: a route point this near the drone counts as reached
        [m].
    rate: re-planning rate [Hz].
    step_rate: the carrot's update rate [Hz].
    enabled: False: the reference passes through, nothing is planned.
    """

    clearance: float = 0.5
    vertical_clearance: float = 0.0
    start_radius: float = 0.6
    horizon: float = 6.0
    sample_step: float = 0.1
    clear_ahead: float = 1.0
    max_skip: float = 2.5
    look_time: float = 1.5
    speed: float = 0.5
    lead: float = 0.6
    max_lead: float = math.inf
    route_window: float = 3.0
    route_tolerance: float = 0.5
    rate: float = 4.0
    step_rate: float = 20.0
    enabled: bool = True
    _ALLOW_INF = ("max_lead",)

    def __post_init__(self):
        require(self.max_lead > 0, "max_lead", "must be > 0 s (inf: off)")
        for name in ("clearance", "start_radius", "horizon", "sample_step",
                     "speed", "lead", "rate", "step_rate", "route_window",
                     "route_tolerance"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, "must be > 0")
        for name in ("clear_ahead", "look_time", "max_skip"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name,
                    "must be >= 0 s")
        require(math.isfinite(self.vertical_clearance)
                and 0 <= self.vertical_clearance <= self.clearance,
                "vertical_clearance", f"must be in [0, clearance "
                f"{self.clearance:g}] m")
        require(self.clear_ahead <= self.horizon, "clear_ahead",
                f"must be <= horizon {self.horizon:g} s")
        require(self.step_rate >= self.rate, "step_rate",
                f"must be >= rate {self.rate:g} Hz")


@dataclass
class PlannerState:
    """The active detour (``path`` None: flying the reference), the
    carrot's arc length and whether it moves, the status code, goal and
    look target, and the update counter (re-planning every few carrot
    steps)."""

    path: np.ndarray | None = None
    carrot: float = 0.0
    moving: bool = False
    status: int = NOMINAL
    goal: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    look: np.ndarray = field(default_factory=lambda: np.array(
        [np.nan, np.nan, np.nan, 0.0]))
    hold: np.ndarray | None = None
    ticks: int = 0
    route: float = 0.0
    route_rate: float = 1.0


def in_mask(samples: np.ndarray, mask: np.ndarray, grid) -> np.ndarray:
    """Which samples (N, 3) lie in ``mask`` voxels of the grid."""
    idx, inside = grid.index(samples)
    return inside & mask[idx[:, 0], idx[:, 1], idx[:, 2]]


def first_blocked(samples: np.ndarray, mask: np.ndarray, grid) -> int:
    """Index of the first sample (N, 3) outside the ``mask`` voxels (or
    outside the grid); len(samples) when none."""
    bad = np.flatnonzero(~in_mask(samples, mask, grid))
    return int(bad[0]) if len(bad) else len(samples)


def plan_step(state: PlannerState, params: LocalPlannerParams, free, grid,
              position, samples: np.ndarray, steps_clear: int,
              look_index: int) -> PlannerState:
    """One re-planning decision (module doc) on the free grid ``free``,
    the drone's ``position`` and the reference ``samples`` (N, 3); returns
    the new state (the carrot and counter untouched)."""
    s = PlannerState(ticks=state.ticks)
    p = np.asarray(position, float)
    mask = passable(free, grid.voxel, params.clearance,
                    params.vertical_clearance or None)
    kb = first_blocked(samples, mask, grid)
    straight = segment_passable(free, grid, p, samples[0])
    if kb > steps_clear and straight:
        s.look = np.array([*samples[min(kb, look_index, len(samples) - 1)],
                           1.0])
        return s
    # past the blocked stretch (the samples before it lead into it); from
    # the first when only the segment to it is blocked
    allowed = np.flatnonzero(in_mask(samples, mask, grid))
    if kb <= steps_clear:
        allowed = allowed[allowed > kb]
    allowed = allowed[allowed <= kb + int(round(
        params.max_skip / params.sample_step))]
    found = plan_path(free, grid, p, samples[allowed], params.clearance,
                      params.start_radius, fallback=True, mask=mask,
                      toward=samples[min(kb, len(samples) - 1)])
    blocked = samples[min(kb, len(samples) - 1)]
    if found is None:
        s.status = HOLD
        s.hold = p.copy() if state.hold is None else state.hold
        s.goal = s.hold.copy()
        s.look = np.array([*blocked, 2.0])
        return s
    s.path = found.points
    s.carrot = 0.0
    s.moving = True
    if found.goal >= 0:
        s.status = TO_REFERENCE
        s.goal = samples[allowed[found.goal]].copy()
        s.look = np.array([*s.goal, 1.0])
    else:
        s.status = TO_FRONTIER
        s.goal = found.points[-1].copy()
        s.look = np.array([*blocked, 2.0])
    return s


def route_clock(reference, tau: float, t: float, position,
                window: float, step: float, tolerance: float) -> float:
    """The route time (module doc): the latest reference time in [tau,
    min(t, tau + window)] (every ``step``) whose point lies within
    ``tolerance`` of ``position``; ``tau`` when none does."""
    p = np.asarray(position, float)
    hi = min(t, tau + window)
    if hi <= tau:
        return tau
    times = tau + np.arange(1, int(math.floor((hi - tau) / step + 1e-9))
                            + 1) * step
    if len(times) == 0:
        return tau
    pts = np.array([reference.evaluate(float(u))[0] for u in times])
    near = np.flatnonzero(np.linalg.norm(pts - p, axis=1) < tolerance)
    return float(times[near[-1]]) if len(near) else tau


def advance_carrot(state: PlannerState, position, params: LocalPlannerParams,
                   dt: float) -> None:
    """Moves the carrot (in place) ``speed dt`` along the path, no more
    than ``lead`` ahead of the drone's projection, nor past the end."""
    if state.path is None:
        return
    L = float(arc_lengths(state.path)[-1])
    limit = min(L, project(state.path, position) + params.lead)
    target = min(state.carrot + params.speed * dt, limit)
    state.moving = target > state.carrot + 1e-9
    state.carrot = max(state.carrot, target)


class LocalPlanner(LeafSystem):
    """The local planner in the carved free-space map (module doc).

    .. pydrake_system::
        name: LocalPlanner
        input_ports:
        - free_voxels
        - estimated_state
        output_ports:
        - reference
        - look_target
        - status
        - path

    ``reference`` (constructor): the flown reference, an object with
    ``evaluate(t) -> (p, v, a)`` (`uavlab.systems.references`); ``grid``: the
    free-space map's `uavlab.systems.vision.free_space.VoxelGrid`.
    ``free_voxels``: abstract bool array of the grid's shape (True: carved
    free; the map's ``free_voxels``); ``estimated_state`` (12): the
    position. ``reference`` (9): r(t) while flying it, on a detour the
    carrot (position, speed x tangent while it moves, zero acceleration),
    holding the hold point at rest. ``look_target`` (4): (x, y, z, mode)
    world, mode 0 none, 1 look at it, 2 look at it and scan. ``status``
    (7): detour 0/1, the status code (0 flying the reference, 1 detour to
    a reference point, 2 detour to the edge of the known space toward it,
    3 holding), the goal (3), the active path's length [m] and the
    carrot's arc length on it [m]. ``path`` (1 + 3 MAX_VERTICES): the
    number of the active path's vertices, then the first MAX_VERTICES of
    them (NaN after).
    """

    def __init__(self, reference, grid, params: LocalPlannerParams =
                 LocalPlannerParams()):
        super().__init__()
        self._path = reference
        self._grid = grid
        self._params = params
        self._dt = 1.0 / params.step_rate
        self._every = max(1, int(round(params.step_rate / params.rate)))
        n = int(math.floor(params.horizon / params.sample_step + 1e-9)) + 1
        self._offsets = np.arange(n) * params.sample_step
        self._steps_clear = int(round(params.clear_ahead
                                      / params.sample_step))
        self._look_index = int(round(params.look_time / params.sample_step))
        self._free = self.DeclareAbstractInputPort(
            "free_voxels", AbstractValue.Make(np.zeros((1, 1, 1), bool)))
        self._state_in = self.DeclareVectorInputPort("estimated_state", 12)
        self._held = self.DeclareAbstractState(AbstractValue.Make(
            PlannerState()))
        if params.enabled:
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, 0.0,
                                                        self._update)
            self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        deps = {self.abstract_state_ticket(self._held)}
        self.DeclareVectorOutputPort("reference", 9, self._calc_reference,
                                     prerequisites_of_calc={
                                         self.time_ticket(),
                                         *deps})
        self.DeclareVectorOutputPort(
            "look_target", 4, lambda c, o: o.SetFromVector(
                self.planner(c).look), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("status", 8, self._calc_status,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("path", 1 + 3 * MAX_VERTICES,
                                     self._calc_path,
                                     prerequisites_of_calc=deps)

    @property
    def params(self) -> LocalPlannerParams:
        return self._params

    def planner(self, context) -> PlannerState:
        return context.get_abstract_state(self._held).get_value()

    def samples(self, t: float) -> np.ndarray:
        """The reference's positions S_k (N, 3) from ``t`` on."""
        return np.array([self._path.evaluate(t + dt)[0]
                         for dt in self._offsets])

    def _update(self, context, state):
        s = self.planner(context)
        x = self._state_in.Eval(context)
        p = np.asarray(x[0:3], float)
        if not np.all(np.isfinite(p)):
            return
        free = np.asarray(self._free.Eval(context), bool)
        prm = self._params
        t = context.get_time()
        route = s.route
        if not math.isinf(prm.max_lead):
            route = route_clock(self._path, s.route, t, p, prm.route_window,
                                prm.sample_step, prm.route_tolerance)
        if s.ticks % self._every == 0 and free.shape == self._grid.shape \
                and free.any():
            new = plan_step(s, prm, free, self._grid, p,
                            self.samples(min(t, route + prm.max_lead)),
                            self._steps_clear, self._look_index)
        else:
            new = PlannerState(
                path=s.path, carrot=s.carrot, moving=s.moving,
                status=s.status, goal=s.goal, look=s.look, hold=s.hold,
                ticks=s.ticks)
        advance_carrot(new, p, prm, self._dt)
        new.ticks = s.ticks + 1
        new.route = route
        new.route_rate = min(1.0, max(0.0, (route - s.route) / self._dt))
        state.get_mutable_abstract_state(self._held).set_value(new)

    def _calc_reference(self, context, output):
        s = self.planner(context)
        if s.status == HOLD and s.hold is not None:
            output.SetFromVector(np.concatenate((s.hold, np.zeros(6))))
            return
        if s.path is None:
            t = context.get_time()
            cap = s.route + self._params.max_lead
            if t <= cap:
                pos, vel, acc = self._path.evaluate(t)
                output.SetFromVector([*pos, *vel, *acc])
            else:  # waiting for the drone: on the route clock
                pos, vel, _ = self._path.evaluate(cap)
                output.SetFromVector([*pos, *(s.route_rate * np.asarray(
                    vel)), 0.0, 0.0, 0.0])
            return
        pos, tangent = point_at(s.path, s.carrot)
        vel = self._params.speed * tangent if s.moving else np.zeros(3)
        output.SetFromVector(np.concatenate((pos, vel, np.zeros(3))))

    def _calc_status(self, context, output):
        s = self.planner(context)
        length = float(arc_lengths(s.path)[-1]) if s.path is not None \
            else 0.0
        output.SetFromVector([float(s.status != NOMINAL), float(s.status),
                              *s.goal, length, s.carrot, s.route])

    def _calc_path(self, context, output):
        s = self.planner(context)
        out = np.full(1 + 3 * MAX_VERTICES, np.nan)
        if s.path is not None:
            k = min(len(s.path), MAX_VERTICES)
            out[0] = len(s.path)
            out[1:1 + 3 * k] = s.path[:k].ravel()
        else:
            out[0] = 0.0
        output.SetFromVector(out)
