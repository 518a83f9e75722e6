"""Braking-distance limit on the speed toward the sparse map's points.

The saturated field (4.23)-(4.25) pushes away from the nearest obstacle of
the corridor along the direction of travel, but it does not bound the speed
at which the drone arrives: a drone that was held back and then released
(the tracking error large, the command saturated) swings around an obstacle
at over 1 m/s, and when the corridor turns with the velocity the obstacle
drops out of it for a frame. This safety filter sits between the
controller and the AR.Drone and checks every map point within ``range`` of
the drone, in every direction. A point at distance d_i in unit direction
u_i (drone -> point) is approached at s_i = v . u_i. The drone can still
stop short of it, at ``stop_distance`` (centre to point), only while

    s_i <= v_max(d_i) = -a tau + sqrt((a tau)^2 + 2 a max(d_i - d_stop, 0)),

the speed from which a constant deceleration a, applied after the loop's
reaction time tau, stops within the gap (v tau + v^2 / (2 a) = gap).
Inside the stop distance the limit turns negative, v_max = -k_in (d_stop
- d) with ``intrusion_gain`` k_in: a drone that got closer must move back
out (0: it need only not come closer). The
excess e_i = s_i - v_max(d_i) > 0 marks a violation. One point alone does
not count: the sparse map has outliers. The filter binds on the
``min_points``-th largest excess e and on the mean direction u of the
points with the largest excesses. Then the command's own acceleration
toward u is removed (tilt: a_f = g theta_d, a_l = -g phi_d in the heading
frame; climb: zdot_d), and a braking term -gain e u is added (horizontal
as tilt, vertical as climb rate). Motion across u stays free, so the drone
slides along the obstacle toward its reference. This is a discrete
control-barrier condition on the braking distance.

A map holds only what the camera has seen. With ``unseen_speed`` finite,
the drone also may not fly faster than that in a direction the forward
camera does not look: while its horizontal velocity is more than
``view_half_angle`` off the heading, the excess |v_h| - unseen_speed along
v_h binds like a map point's (the travel heading turns more slowly than
the lemniscate at its tips, and an obstacle past the turn is not in the
map yet). While the map is not current (``map_valid`` 0: the SLAM lost,
a new map without its scale yet) every direction counts as not looked at.
``max_speed`` caps the horizontal speed in every direction the same way
(a drone that fell behind its reference otherwise sprints after it at the
tilt limit: 2.2 m/s measured, where the SLAM loses its track).

The map's unknown space (`uavlab.systems.vision.free_space.FreeSpaceMap`'s
``unknown_points``: voxels no line of sight has crossed, seen and not
crossed when the map tells; ``unobserved_points``: those never in the
camera's view, the same but never slower than ``unobserved_speed``, so
that a drone may creep into space it has not looked at while it turns to
look), when connected, binds the same way with its own stop distance ``unknown_stop_distance``
(a voxel's centre, so the hull and half the voxel's diagonal), in each of
``unknown_sectors`` azimuth sectors around the drone: every sector's
binding points are braked for at once (`brake_command_all`: the
horizontal acceleration kept within every sector's braking bound by
cyclic projections): unknown space often surrounds the drone, and a brake
along one direction leaves the others to the tracking command
(measured with one sector: a drone bound by unknown space sped sideways,
``bench/RESULTS.md``). The drone enters
space it has not seen only as fast as it can stop short of it.

With ``std_margin`` k > 0 and the estimate's ``position_std`` connected,
the stop distance grows with the estimate's uncertainty,
d_stop = stop_distance + k max(sigma_x, sigma_y, sigma_z): a map in the
world frame is only as near as the estimate knows where the drone is.

`allowed_speed`, `sector_violations`, `binding_violation`,
`unseen_violation`, `brake_command` and `brake_command_all` are the
kernels;
`ApproachLimit` is the Drake system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from uavlab.systems.state import POSITION, VELOCITY, VX, VY, VZ, X, Y, YAW, Z
from uavlab.systems.validation import require
from uavlab.systems.vectors import row_norm


@dataclass(frozen=True)
class ApproachLimitParams:
    """The braking-distance limit (module doc).

    stop_distance: centre distance to a map point at which the approach
        speed must be zero [m] (the AR.Drone's 0.265 m hull and a margin).
    deceleration: the braking deceleration a assumed [m/s^2] (the tilt
        limit allows g tan(0.21) = 2.1).
    reaction_time: tau, the loop's latency [s]: attitude response and the
        estimate's delay.
    range: map points farther than this are not checked [m].
    min_points: how many points must violate the limit before it binds
        (one outlier alone does not).
    gain: braking acceleration per m/s of excess approach speed [1/s].
    intrusion_gain: k_in, the speed away required per metre inside the
        stop distance [1/s] (0: none).
    gravity: [m/s^2], tilt to acceleration.
    max_tilt: clamp on the filtered roll and pitch [rad].
    unseen_speed: the horizontal speed allowed in a direction the camera
        does not look [m/s] (inf: no such limit).
    view_half_angle: a direction more than this off the heading counts as
        not looked at [rad] (the forward camera's half width is 0.73).
    max_speed: the horizontal speed allowed in any direction [m/s] (inf:
        none).
    unknown_stop_distance: the stop distance to an unknown voxel's centre
        [m] (``unknown_points`` input).
    unknown_vertical_scale: k >= 1, an unknown voxel's vertical offset
        from the drone counts k times (the hull is flat: the stop distance
        up and down is unknown_stop_distance / k; 1: a sphere).
    unknown_sectors: azimuth sectors braked for separately in the unknown
        space.
    unobserved_speed: the approach speed always allowed toward voxels the
        camera never looked at [m/s] (``unobserved_points``; 0: as
        unknown).
    std_margin: k, the stop distance's growth per metre of the position
        estimate's largest standard deviation (0: none).
    enabled: False passes the command through unchanged.
    """

    _ALLOW_INF = ("unseen_speed", "max_speed")

    stop_distance: float = 0.5
    deceleration: float = 1.0
    reaction_time: float = 0.3
    range: float = 2.0
    min_points: int = 3
    gain: float = 3.0
    intrusion_gain: float = 0.0
    gravity: float = 9.81
    max_tilt: float = 0.21
    unseen_speed: float = math.inf
    view_half_angle: float = 0.6
    max_speed: float = math.inf
    unknown_stop_distance: float = 0.45
    unknown_vertical_scale: float = 1.0
    unknown_sectors: int = 8
    unobserved_speed: float = 0.0
    std_margin: float = 0.0
    enabled: bool = True

    def __post_init__(self):
        for name in ("stop_distance", "unknown_stop_distance",
                     "deceleration", "range", "gain",
                     "gravity", "max_tilt"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, "must be > 0")
        require(math.isfinite(self.reaction_time) and self.reaction_time >= 0,
                "reaction_time", "must be >= 0 s")
        require(math.isfinite(self.unknown_vertical_scale)
                and self.unknown_vertical_scale >= 1.0,
                "unknown_vertical_scale", "must be >= 1 (1: a sphere)")
        require(self.range > max(self.stop_distance,
                                 self.unknown_stop_distance), "range",
                "must be > stop_distance and unknown_stop_distance")
        require(self.min_points >= 1, "min_points", "must be >= 1")
        require(math.isfinite(self.intrusion_gain)
                and self.intrusion_gain >= 0, "intrusion_gain",
                "must be >= 0 1/s")
        require(self.unknown_sectors >= 1, "unknown_sectors", "must be >= 1")
        require(math.isfinite(self.unobserved_speed)
                and self.unobserved_speed >= 0, "unobserved_speed",
                "must be >= 0 m/s")
        require(self.unseen_speed >= 0, "unseen_speed",
                "must be >= 0 m/s (inf: off)")
        require(math.isfinite(self.std_margin) and self.std_margin >= 0,
                "std_margin", "must be >= 0")
        require(self.max_speed > 0, "max_speed", "must be > 0 m/s (inf: off)")
        require(0 < self.view_half_angle < math.pi, "view_half_angle",
                "must be in (0, pi) rad")


def allowed_speed(distance, params: ApproachLimitParams,
                  margin: float = 0.0) -> np.ndarray:
    """v_max(d) of the module doc: the highest approach speed [m/s] from
    which the drone stops at ``stop_distance`` + ``margin`` (0 at it;
    inside it -intrusion_gain times the intrusion)."""
    a, tau = params.deceleration, params.reaction_time
    gap = np.asarray(distance, float) - params.stop_distance - margin
    return np.where(gap >= 0.0, -a * tau + np.sqrt(
        (a * tau) ** 2 + 2.0 * a * np.maximum(gap, 0.0)),
        params.intrusion_gain * gap)


def sector_violations(points, position, velocity,
                      params: ApproachLimitParams, margin: float = 0.0,
                      sectors: int = 1, speed_floor: float = 0.0
                      ) -> list[tuple[float, np.ndarray, float]]:
    """[(e, u, d), ...] of the module doc, one per azimuth sector of the
    directions drone -> point (``sectors`` equal sectors around the
    vertical; 1: all points together) in which at least ``min_points``
    points violate the limit: the ``min_points``-th largest excess e
    [m/s], the mean direction u (unit) of the points with the largest
    excesses and their nearest distance d [m]; largest e first. ``margin``
    [m] is added to the stop distance; the approach speed allowed is never
    below ``speed_floor`` [m/s] (0: the limit alone)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    p = np.asarray(position, float).reshape(3)
    v = np.asarray(velocity, float).reshape(3)
    if pts.shape[0] < params.min_points or not (
            np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        return []
    r = pts - p
    d = row_norm(r)
    near = np.isfinite(d) & (d < params.range + margin) & (d > 1e-9)
    if int(near.sum()) < params.min_points:
        return []
    r, d = r[near], d[near]
    u = r / d[:, None]
    excess = u @ v - allowed_speed(d, params, margin)
    if speed_floor > 0.0:
        excess = np.minimum(excess, u @ v - speed_floor)
    sector = (np.floor((np.arctan2(u[:, 1], u[:, 0]) + math.pi)
                       * sectors / (2 * math.pi)).astype(int) % sectors
              if sectors > 1 else np.zeros(len(u), int))
    k = params.min_points
    out = []
    for j in np.unique(sector[excess > 0.0]):
        inside = np.flatnonzero(sector == j)
        if len(inside) < k:
            continue
        top = inside[np.argpartition(-excess[inside], k - 1)[:k]]
        e = float(excess[top].min())
        direction = u[top].sum(axis=0)
        n = float(np.linalg.norm(direction))
        if e > 0.0 and n > 1e-9:
            out.append((e, direction / n, float(d[top].min())))
    return sorted(out, key=lambda c: -c[0])


def binding_violation(points, position, velocity,
                      params: ApproachLimitParams, margin: float = 0.0
                      ) -> tuple[float, np.ndarray, float]:
    """(e, u, d) of the module doc for world points (N, 3), the drone's
    position and velocity (3): `sector_violations` over one sector, or
    (0, zeros, nan) when fewer than ``min_points`` points violate the
    limit."""
    found = sector_violations(points, position, velocity, params, margin)
    return found[0] if found else (0.0, np.zeros(3), math.nan)


def unseen_violation(velocity, yaw: float, params: ApproachLimitParams,
                     blind: bool = False) -> tuple[float, np.ndarray]:
    """(e, u): the excess of the horizontal speed |v_h| over its limit
    [m/s] and the horizontal direction of travel u; the limit is
    ``unseen_speed`` when v_h is more than ``view_half_angle`` off the
    heading ``yaw`` or when ``blind``, else ``max_speed`` (module doc);
    (0, zeros) within it."""
    v = np.asarray(velocity, float).reshape(3)
    speed = float(np.hypot(v[0], v[1]))
    if not (math.isfinite(yaw) and math.isfinite(speed)) or speed <= min(
            params.unseen_speed, params.max_speed):
        return 0.0, np.zeros(3)
    off = math.atan2(v[1], v[0]) - yaw
    off = math.atan2(math.sin(off), math.cos(off))
    unseen = blind or abs(off) > params.view_half_angle
    limit = min(params.unseen_speed, params.max_speed) if unseen \
        else params.max_speed
    if speed <= limit:
        return 0.0, np.zeros(3)
    return speed - limit, np.array([v[0] / speed, v[1] / speed, 0.0])


def _horizontal_acceleration(command, yaw: float, g: float) -> np.ndarray:
    """World horizontal acceleration (2) of the command's tilt (a_f = g
    theta, a_l = -g phi in the heading frame)."""
    c, s = math.cos(yaw), math.sin(yaw)
    a_f, a_l = g * math.tan(command[1]), -g * math.tan(command[0])
    return np.array([c * a_f - s * a_l, s * a_f + c * a_l])


def _set_tilt(out: np.ndarray, a, yaw: float,
              params: ApproachLimitParams) -> None:
    """Sets the command's roll and pitch (in place) to the world horizontal
    acceleration ``a``, clamped to ``max_tilt``."""
    g, c, s = params.gravity, math.cos(yaw), math.sin(yaw)
    a_f, a_l = c * a[0] + s * a[1], -s * a[0] + c * a[1]
    out[1] = float(np.clip(math.atan(a_f / g), -params.max_tilt,
                           params.max_tilt))
    out[0] = float(np.clip(math.atan(-a_l / g), -params.max_tilt,
                           params.max_tilt))


def _brake_climb(out: np.ndarray, excess: float, u) -> None:
    """The climb rate (in place) without its part toward ``u`` and with
    the braking term -excess u_z."""
    if out[2] * u[2] > 0.0:  # climbing toward it
        out[2] = out[2] * (1.0 - u[2] * u[2])
    out[2] -= excess * u[2]


def brake_command(command, excess: float, direction, yaw: float,
                  params: ApproachLimitParams) -> np.ndarray:
    """The AR.Drone command (phi_d, theta_d, zdot_d, psidot_d) without its
    part toward ``direction`` (unit, world) and with the braking term
    -gain * excess along it (module doc); unchanged for excess <= 0."""
    out = np.array(command, float).reshape(4)
    u = np.asarray(direction, float).reshape(3)
    if excess <= 0.0 or not np.all(np.isfinite(u)) or not math.isfinite(yaw):
        return out
    u_h = u[:2]
    n_h = float(np.linalg.norm(u_h))
    if n_h > 1e-9:
        a = _horizontal_acceleration(out, yaw, params.gravity)
        w = u_h / n_h
        toward = float(a @ w)
        if toward > 0.0:
            a = a - toward * w
        a = a - params.gain * excess * n_h * w
        _set_tilt(out, a, yaw, params)
    _brake_climb(out, excess, u)
    return out


def brake_command_all(command, constraints, yaw: float,
                      params: ApproachLimitParams,
                      iterations: int = 30) -> np.ndarray:
    """The AR.Drone command braked for every (excess, direction) of
    ``constraints``: one alone is `brake_command`; several at once bound
    the horizontal acceleration a (from the tilt) by a . w_k <= -gain e_k
    |u_k,h| for each (w_k the horizontal unit of u_k), the command's a
    moved onto them by cyclic projections (``iterations`` sweeps: the
    nearest point that meets them all when one exists, a compromise when
    opposite sides both push; applied one after another instead, the last
    undid the first's braking), and the climb rate braked for each in
    turn."""
    active = [(e, np.asarray(u, float).reshape(3)) for e, u in constraints
              if e > 0.0 and np.all(np.isfinite(u))]
    out = np.array(command, float).reshape(4)
    if len(active) <= 1 or not math.isfinite(yaw):
        for e, u in active:
            out = brake_command(out, e, u, yaw, params)
        return out
    a = _horizontal_acceleration(out, yaw, params.gravity)
    planes = []
    for e, u in active:
        n_h = float(np.linalg.norm(u[:2]))
        if n_h > 1e-9:
            planes.append((u[:2] / n_h, -params.gain * e * n_h))
    for _ in range(iterations):
        moved = 0.0
        for w, bound in planes:
            over = float(a @ w) - bound
            if over > 0.0:
                a = a - over * w
                moved = max(moved, over)
        if moved < 1e-9:
            break
    _set_tilt(out, a, yaw, params)
    for e, u in active:
        _brake_climb(out, e, u)
    return out


def _same_inputs(a, b) -> bool:
    """Whether two (state entries, margin, blind, clouds) are equal."""
    return (np.array_equal(a[0], b[0]) and a[1] == b[1] and a[2] == b[2]
            and all((p is None) == (q is None) and (p is None or (
                np.shape(p) == np.shape(q) and np.array_equal(p, q)))
                for p, q in zip(a[3], b[3])))


class ApproachLimit(LeafSystem):
    """The braking-distance safety filter on the AR.Drone command.

    .. pydrake_system::
        name: ApproachLimit
        input_ports:
        - command
        - sparse_map
        - estimated_state
        - map_valid (optional)
        - position_std (optional)
        - unknown_points (optional)
        - unobserved_points (optional)
        output_ports:
        - command
        - limit

    ``command`` (4) ``[phi_d, theta_d, zdot_d, psidot_d]`` in and out;
    ``sparse_map``: abstract (N, 3) world points (the 3-D distance's map);
    ``estimated_state`` (12): position, yaw and velocity; ``map_valid`` (1,
    0/1; unconnected: valid): 0 while the map is not current;
    ``position_std`` (3, the estimate's; unconnected: no margin) for
    ``std_margin``; ``unknown_points``: abstract (M, 3) world, the unknown
    voxels' centres (unconnected: none); ``unobserved_points``: the same,
    never looked at (unconnected: none). ``limit`` (3): the binding excess
    e [m/s] (0: free), the nearest distance of its points [m] (NaN: free or
    a speed limit) and what binds: 1 the map, 2 a speed limit, 3 unknown
    space, 0 nothing.
    """

    def __init__(self, params: ApproachLimitParams = ApproachLimitParams()):
        super().__init__()
        self._params = params
        self._command = self.DeclareVectorInputPort("command", 4)
        self._map = self.DeclareAbstractInputPort(
            "sparse_map", AbstractValue.Make(np.zeros((0, 3))))
        self._state = self.DeclareVectorInputPort("estimated_state", 12)
        self._map_valid = self.DeclareVectorInputPort("map_valid", 1)
        self._position_std = self.DeclareVectorInputPort("position_std", 3)
        self._unknown = self.DeclareAbstractInputPort(
            "unknown_points", AbstractValue.Make(np.zeros((0, 3))))
        self._unobserved = self.DeclareAbstractInputPort(
            "unobserved_points", AbstractValue.Make(np.zeros((0, 3))))
        self._unknown_params = replace(
            params, stop_distance=params.unknown_stop_distance)
        # both outputs read one evaluation of the map (not the command)
        self._violation_cache = self.DeclareCacheEntry(
            "violation", ValueProducer(
                allocate=AbstractValue.Make([(0.0, np.zeros(3), math.nan,
                                              0)]).Clone,
                calc=lambda c, v: v.set_value(self._violation(c))),
            {port.ticket() for port in (self._map, self._state,
                                        self._map_valid, self._position_std,
                                        self._unknown, self._unobserved)})
        self.DeclareVectorOutputPort("command", 4, self._calc_command)
        self.DeclareVectorOutputPort("limit", 3, self._calc_limit)
        self._last = None  # (inputs, violations) of the last evaluation

    @property
    def params(self) -> ApproachLimitParams:
        return self._params

    def _violation(self, context) -> list:
        """[(e, u, d, which), ...]: the map's, the speed limits' and the
        unknown space's (one per sector) violations, largest e first;
        which 1 (map), 2 (a speed limit) or 3 (unknown space); [] free.

        A function of the values it reads only (position, yaw, velocity,
        the margin, map_valid and the three clouds): the cache entry is
        invalidated by ``estimated_state``'s other entries too (the IMU's
        rates, at the IMU's rate), so the last result is reused while
        those values are the same (measured: 45 % of the evaluations of
        a cluttered run)."""
        if not self._params.enabled:
            return []
        x = self._state.Eval(context)
        margin = 0.0
        if self._params.std_margin > 0 and self._position_std.HasValue(
                context):
            sigma = float(np.max(self._position_std.Eval(context)))
            if math.isfinite(sigma):
                margin = self._params.std_margin * sigma
        blind = (self._map_valid.HasValue(context)
                 and self._map_valid.Eval(context)[0] < 0.5)
        clouds = [self._map.Eval(context)] + [
            port.Eval(context) if port.HasValue(context) else None
            for port in (self._unknown, self._unobserved)]
        inputs = (np.asarray(x, float)[[X, Y, Z, YAW, VX, VY, VZ]], margin,
                  blind, clouds)
        if self._last is not None and _same_inputs(inputs, self._last[0]):
            return self._last[1]
        found = [(*c, 1) for c in sector_violations(
            clouds[0], x[POSITION], x[VELOCITY], self._params, margin)]
        e_view, u_view = unseen_violation(x[VELOCITY], float(x[YAW]),
                                          self._params, blind)
        if e_view > 0.0:
            found.append((e_view, u_view, math.nan, 2))
        k = self._params.unknown_vertical_scale
        for cloud, floor in zip(clouds[1:], (
                0.0, self._params.unobserved_speed)):
            if cloud is not None and k != 1.0 and len(cloud):
                # the flat hull: vertical offsets count k times
                cloud = x[0:3] + (np.asarray(cloud, float) - x[0:3]) \
                    * np.array([1.0, 1.0, k])
            if cloud is not None:
                found += [(*c, 3) for c in sector_violations(
                    cloud, x[POSITION], x[VELOCITY], self._unknown_params,
                    margin,
                    sectors=self._params.unknown_sectors, speed_floor=floor)]
        found = sorted(found, key=lambda c: -c[0])
        self._last = ((inputs[0], margin, blind, [
            None if c is None else np.array(c, float) for c in clouds]),
            found)
        return found

    def _calc_command(self, context, output):
        u = self._command.Eval(context)
        yaw = float(self._state.Eval(context)[YAW])
        found = self._violation_cache.Eval(context)
        output.SetFromVector(brake_command_all(
            u, [(e, direction) for e, direction, _, _ in found], yaw,
            self._params))

    def _calc_limit(self, context, output):
        found = self._violation_cache.Eval(context)
        e, _, d, which = found[0] if found else (0.0, None, math.nan, 0)
        output.SetFromVector([e, d, which])
