"""Distance to frontal obstacles from the sparse map, (4.22).

The thesis projects PTAM's sparse map ``P = {p_i}`` on the horizontal plane
and averages the depth of the points inside a lateral window of half-width
``epsilon`` around the drone:

    d = y - (1/eta) sum_{i in Omega} y_i,
    Omega = {p_i in P : x_i in [x - epsilon, x + epsilon]}            (4.22)

In the thesis's map frame y is the depth axis (the camera's forward
direction) and x the lateral one. Here the same is done in the drone's
heading frame, so that it holds for any yaw: with the horizontal heading
``u = (cos psi, sin psi)`` and its left normal ``l = (-sin psi, cos psi)``,

    forward_i = u . (p_i - p),  lateral_i = l . (p_i - p),
    Omega = {i : |lateral_i| <= epsilon, forward_min < forward_i <= max_range}
    d = mean_{i in Omega} forward_i.

With fewer than ``min_points`` points in the window the estimate is marked
invalid and ``d = max_range`` (nothing seen: no repulsion). ``statistic``
``"median"`` is offered because the sparse map is noisy (the thesis notes
it); the default is the thesis's mean.

3-D variant (the thesis's future work 7.3, avoidance among many obstacles):
:func:`nearest_in_travel` and :class:`ObstacleDistance3d` look along the
direction of *travel* (the estimated velocity; the camera's axis when
hovering) instead of the heading, and keep the points of the map that

* lie inside the forward camera's field of view (its frustum, with the
  drone's full attitude; ``use_field_of_view=False`` uses the whole map,
  i.e. also obstacles seen before and now out of view),
* lie inside the corridor of radius ``radius`` around the travel ray
  (above and below it as well as left and right: the 3-D window of (4.22)),
  ahead by more than ``forward_min`` and within ``max_range``:

    r_i = p_i - p,  a_i = v_hat . r_i,  Omega = {i : a_i > forward_min,
    |r_i - a_i v_hat| <= radius, |r_i| <= max_range, p_i in view}.

``proximity_radius`` > 0 also keeps every point closer than it to the drone,
in any direction (a hanging box just above, a crate just beside, an
obstacle passed: the corridor ahead no longer holds it):

    Omega = corridor ahead  U  {i : |r_i| <= proximity_radius}.

The distance is the mean (or median, or min) Euclidean distance |r_i| of
the ``nearest`` closest points of Omega and the direction the normalised
sum of their unit vectors r_i / |r_i| (world frame, drone -> obstacle): an
obstacle above the path gives a direction tilted up, one to the left a
direction tilted left. Fewer than ``min_points`` points: invalid, d =
``max_range`` and the direction of travel.

:class:`ObstacleDistance3d` can hold the nearest obstacle for ``hold_s``
seconds: each update reports the nearest of this update's estimate and the
held one (its distance grown by the distance flown since it was held), so
that an obstacle that drops out of the corridor for a frame (a noisy
velocity turns the corridor) keeps repelling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import require
from uavlab.systems.vectors import row_norm


@dataclass(frozen=True)
class ObstacleDistanceParams:
    """(4.22) settings; ``epsilon`` from Table 4.1."""

    epsilon: float = 0.5  # lateral half-window [m], Table 4.1
    min_points: int = 5  # eta below this -> invalid
    forward_min: float = 0.05  # points closer/behind are ignored [m]
    max_range: float = 10.0  # points farther are ignored; d when invalid [m]
    statistic: Literal["mean", "median"] = "mean"  # (4.22) is the mean
    rate: float = 30.0  # update rate [Hz] (the forward camera's)

    def __post_init__(self):
        require(self.epsilon > 0, "epsilon", "must be > 0 m")
        require(self.min_points >= 1, "min_points", "must be >= 1")
        require(0 <= self.forward_min < self.max_range, "forward_min",
                "must be >= 0 and < max_range")
        require(self.statistic in ("mean", "median"), "statistic",
                "must be mean|median")
        require(self.rate > 0, "rate", "must be > 0 Hz")


def window_points(points, position, yaw: float,
                  params: ObstacleDistanceParams):
    """(forward, lateral) offsets of the points of Omega (4.22), each (n,)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if pts.shape[0] == 0:
        empty = np.zeros(0)
        return empty, empty
    c, s = math.cos(yaw), math.sin(yaw)
    dx = pts[:, 0] - float(position[0])
    dy = pts[:, 1] - float(position[1])
    forward = c * dx + s * dy
    lateral = -s * dx + c * dy
    keep = ((np.abs(lateral) <= params.epsilon)
            & (forward > params.forward_min)
            & (forward <= params.max_range)
            & np.isfinite(forward) & np.isfinite(lateral))
    return forward[keep], lateral[keep]


def frontal_distance(points, position, yaw: float,
                     params: ObstacleDistanceParams = ObstacleDistanceParams()
                     ) -> tuple[float, int, bool]:
    """(d, eta, valid) of (4.22) for a world-frame point cloud (N, 3), the
    drone's ``position`` (x, y, ...) and heading ``yaw`` [rad]."""
    forward, _ = window_points(points, position, yaw, params)
    n = int(forward.size)
    if n < params.min_points:
        return params.max_range, n, False
    if params.statistic == "median":
        d = float(np.median(forward))
    else:
        d = float(np.mean(forward))
    return d, n, True


# The forward camera (uavlab.systems.sensors.cameras.FORWARD_CAMERA): 640 x 360,
# 92 deg diagonal -> 84.1 deg horizontal, 53.8 deg vertical.
_F_FORWARD = 0.5 * math.hypot(640, 360) / math.tan(math.radians(46.0))
FORWARD_HFOV = 2.0 * math.atan(320.0 / _F_FORWARD)
FORWARD_VFOV = 2.0 * math.atan(180.0 / _F_FORWARD)


@dataclass(frozen=True)
class ObstacleDistance3dParams:
    """The 3-D sparse-map distance (module doc).

    radius: corridor radius around the travel ray [m] (Table 4.1's epsilon,
        now in every direction across the ray).
    nearest: how many of the closest corridor points give d and u.
    min_points: fewer corridor points -> invalid.
    forward_min, max_range: along-ray / range bounds [m] (max_range is d
        when invalid).
    min_speed: below this speed [m/s] the direction of travel is the
        camera's axis (body x).
    use_field_of_view: keep only points inside the camera's frustum.
    horizontal_fov, vertical_fov: the forward camera's [rad].
    statistic: mean | median | min of the ``nearest`` distances.
    proximity_radius: points closer than this, in any direction, count
        too [m] (0: the corridor only).
    hold_s: the nearest obstacle is held this long [s] (0: none).
    rate: update rate [Hz] (the forward camera's).
    """

    radius: float = 0.5
    nearest: int = 5
    min_points: int = 5
    forward_min: float = 0.05
    max_range: float = 10.0
    min_speed: float = 0.1
    use_field_of_view: bool = True
    horizontal_fov: float = FORWARD_HFOV
    vertical_fov: float = FORWARD_VFOV
    statistic: Literal["mean", "median", "min"] = "mean"
    proximity_radius: float = 0.0
    hold_s: float = 0.0
    rate: float = 30.0

    def __post_init__(self):
        require(self.radius > 0, "radius", "must be > 0 m")
        require(math.isfinite(self.proximity_radius)
                and self.proximity_radius >= 0, "proximity_radius",
                "must be >= 0 m")
        require(math.isfinite(self.hold_s) and self.hold_s >= 0, "hold_s",
                "must be >= 0 s")
        require(self.nearest >= 1, "nearest", "must be >= 1")
        require(self.min_points >= 1, "min_points", "must be >= 1")
        require(0 <= self.forward_min < self.max_range, "forward_min",
                "must be >= 0 and < max_range")
        require(self.min_speed >= 0, "min_speed", "must be >= 0 m/s")
        require(0 < self.horizontal_fov < math.pi
                and 0 < self.vertical_fov < math.pi, "horizontal_fov",
                "fields of view must be in (0, pi) rad")
        require(self.statistic in ("mean", "median", "min"), "statistic",
                "must be mean|median|min")
        require(self.rate > 0, "rate", "must be > 0 Hz")


def body_rotation(rpy) -> np.ndarray:
    """R_WB = Rz(psi) Ry(theta) Rx(phi) (1.5)."""
    phi, theta, psi = (float(a) for a in rpy)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf]])


def travel_direction(state, min_speed: float = 0.1) -> np.ndarray:
    """Unit direction of travel (world) from a 12-state: the velocity, or
    the camera's axis (body x) below ``min_speed``."""
    x = np.asarray(state, float)
    v = x[6:9]
    speed = float(np.linalg.norm(v))
    if speed > min_speed and speed > 0:
        return v / speed
    return body_rotation(x[3:6])[:, 0]


def in_field_of_view(points, position, rpy, horizontal_fov: float,
                     vertical_fov: float, forward_min: float = 0.0
                     ) -> np.ndarray:
    """Mask of the points (N, 3) inside the forward camera's frustum: ahead
    of the drone along body x by more than ``forward_min`` and within half
    the fields of view left/right (body y) and up/down (body z)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    b = (pts - np.asarray(position, float)[:3]) @ body_rotation(rpy)
    ahead = b[:, 0] > max(forward_min, 1e-9)
    safe = np.where(ahead, b[:, 0], 1.0)
    return (ahead & (np.abs(b[:, 1]) <= math.tan(0.5 * horizontal_fov) * safe)
            & (np.abs(b[:, 2]) <= math.tan(0.5 * vertical_fov) * safe))


def nearest_in_travel(points, state, params: ObstacleDistance3dParams =
                      ObstacleDistance3dParams(), direction=None):
    """(d, u (3), eta, valid) of the 3-D distance (module doc) for a
    world-frame map (N, 3) and a 12-state (position, rpy, velocity used);
    ``direction`` overrides the direction of travel (unit, world)."""
    x = np.asarray(state, float)
    p = x[:3]
    v = (travel_direction(x, params.min_speed) if direction is None
         else np.asarray(direction, float) / np.linalg.norm(direction))
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if pts.shape[0] == 0:
        return params.max_range, v, 0, False
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    r = pts - p
    along = r @ v
    across = row_norm(r - along[:, None] * v)
    dist = row_norm(r)
    keep = ((along > params.forward_min) & (across <= params.radius)
            & (dist <= params.max_range))
    if params.use_field_of_view:
        keep &= in_field_of_view(pts, p, x[3:6], params.horizontal_fov,
                                 params.vertical_fov)
    if params.proximity_radius > 0:
        keep |= dist <= params.proximity_radius
    n = int(np.count_nonzero(keep))
    if n < params.min_points:
        return params.max_range, v, n, False
    r, dist = r[keep], dist[keep]
    k = min(params.nearest, n)
    idx = np.argpartition(dist, k - 1)[:k] if k < n else np.arange(n)
    dk = dist[idx]
    if params.statistic == "median":
        d = float(np.median(dk))
    elif params.statistic == "min":
        d = float(np.min(dk))
    else:
        d = float(np.mean(dk))
    u = np.sum(r[idx] / dk[:, None], axis=0)
    norm = float(np.linalg.norm(u))
    u = u / norm if norm > 1e-12 else v
    return d, u, n, True


class ObstacleDistance(LeafSystem):
    """(4.22) on the sparse map at the camera rate.

    .. pydrake_system::
        name: ObstacleDistance
        input_ports:
        - sparse_map
        - estimated_state
        output_ports:
        - distance
        - valid
        - num_points
        - estimate

    ``sparse_map``: abstract ``np.ndarray`` (N, 3), metric, world frame;
    ``estimated_state`` (12): the drone's (estimated) state, position and
    yaw used. ``distance`` (1) [m], ``valid`` (1) 0/1, ``num_points`` (1) eta.
    The three are held in discrete state, updated every ``1/rate`` s.
    """

    def __init__(self,
                 params: ObstacleDistanceParams = ObstacleDistanceParams()):
        super().__init__()
        self._params = params
        self._map_port = self.DeclareAbstractInputPort(
            "sparse_map", AbstractValue.Make(np.zeros((0, 3))))
        self._state_port = self.DeclareVectorInputPort("estimated_state", 12)
        self._held = self.DeclareDiscreteState(
            BasicVector([params.max_range, 0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / params.rate, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("estimate", self._held)  # d, valid, eta
        for k, name in enumerate(("distance", "valid", "num_points")):
            self.DeclareVectorOutputPort(
                name, 1, lambda ctx, out, k=k: out.SetAtIndex(
                    0, ctx.get_discrete_state(self._held).GetAtIndex(k)),
                prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        points = self._map_port.Eval(context)
        state = self._state_port.Eval(context)
        if not all(math.isfinite(v) for v in state[:6]):
            return  # keep the last estimate; a NaN state is not used
        d, n, valid = frontal_distance(points, state, float(state[5]),
                                       self._params)
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            [d, 1.0 if valid else 0.0, float(n)])


class ObstacleDistance3d(LeafSystem):
    """The 3-D sparse-map distance (:func:`nearest_in_travel`) at the camera
    rate.

    .. pydrake_system::
        name: ObstacleDistance3d
        input_ports:
        - sparse_map
        - estimated_state
        output_ports:
        - distance
        - direction
        - valid
        - num_points
        - estimate

    ``sparse_map``: abstract ``np.ndarray`` (N, 3), metric, world frame;
    ``estimated_state`` (12): position, attitude (the camera's frustum) and
    velocity (the direction of travel). ``distance`` (1) [m], ``direction``
    (3) unit vector drone -> obstacle (world), ``valid`` (1) 0/1,
    ``num_points`` (1) eta; ``estimate`` (6) all of them [d, u, valid,
    eta]. Held in discrete state, updated every ``1/rate`` s; a non-finite
    state keeps the last estimate.
    """

    def __init__(self, params: ObstacleDistance3dParams =
                 ObstacleDistance3dParams()):
        super().__init__()
        self._params = params
        self._map_port = self.DeclareAbstractInputPort(
            "sparse_map", AbstractValue.Make(np.zeros((0, 3))))
        self._state_port = self.DeclareVectorInputPort("estimated_state", 12)
        self._held = self.DeclareDiscreteState(
            BasicVector([params.max_range, 1.0, 0.0, 0.0, 0.0, 0.0]))
        # the held nearest obstacle: d, u (3), time held, position then (3)
        self._memory = self.DeclareDiscreteState(
            BasicVector([math.inf, 1.0, 0.0, 0.0, -math.inf, 0.0, 0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / params.rate, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("estimate", self._held)
        for name, rows in (("distance", slice(0, 1)),
                           ("direction", slice(1, 4)),
                           ("valid", slice(4, 5)),
                           ("num_points", slice(5, 6))):
            self.DeclareVectorOutputPort(
                name, rows.stop - rows.start,
                lambda ctx, out, rows=rows: out.SetFromVector(
                    ctx.get_discrete_state(self._held).get_value()[rows]),
                prerequisites_of_calc={self.xd_ticket()})

    @property
    def params(self) -> ObstacleDistance3dParams:
        return self._params

    def _update(self, context, discrete_state):
        points = self._map_port.Eval(context)
        state = np.asarray(self._state_port.Eval(context), float)
        if not np.all(np.isfinite(state[:9])):
            return
        d, u, n, valid = nearest_in_travel(points, state, self._params)
        if self._params.hold_s > 0:
            t = context.get_time()
            mem = context.get_discrete_state(self._memory).get_value()
            fresh = t - mem[4] <= self._params.hold_s + 1e-9
            d_held = (mem[0] + float(np.linalg.norm(state[:3] - mem[5:8]))
                      if fresh else math.inf)
            if valid and d <= d_held:
                mem = [d, *u, t, *state[:3]]
            elif fresh:
                d, u, valid = d_held, np.asarray(mem[1:4]), True
            discrete_state.get_mutable_vector(self._memory).SetFromVector(mem)
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            [d, *u, 1.0 if valid else 0.0, float(n)])
