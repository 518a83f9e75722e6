"""A yaw reference that turns the forward camera toward the direction of
travel (future work 7.3: 3-D avoidance among many obstacles).

The thesis's collision-free flight (4.5.1) holds a constant yaw psi_d
(4.20), the forward camera on the front wall: its sparse map then holds
points only where the camera looks, and the legs of the lemniscate flown
sideways or backwards are flown blind. This reference turns the camera
toward where the drone is going, so that the SLAM maps what lies ahead.

The target heading is that of the reference velocity ``lookahead`` seconds
ahead (to first order, ``v + lookahead a``: the camera leads the turns),

    psi_t = atan2(v_y + T a_y, v_x + T a_x),

held while the reference is slower than ``min_speed``. The yaw reference
follows it through a first-order lag (``time_constant``) whose rate is
limited to ``max_rate`` and whose rate changes are limited to
``max_acceleration`` (a smooth command the SLAM's tracker can follow):

    r_t = clip(wrap(psi_t - psi_d) / tau, +-max_rate),
    psi_d_dot += clip(r_t - psi_d_dot, +-max_acceleration dt),
    psi_d += psi_d_dot dt.

A monocular SLAM maps a new view only by triangulating it from keyframes
a baseline apart: turned in place, the camera sees new ground it cannot
map, and loses its track (measured in the cluttered world, where a drone
held back by an obstacle turned after its reference). With
``turn_per_metre`` > 0 and the drone's estimated state connected, the rate
limit is also ``turn_per_metre`` times the drone's horizontal speed, so
the camera turns only as fast as it travels:

    max_rate_eff = min(max_rate, max(min_rate, turn_per_metre |v_xy|)),

with ``min_rate`` the turn a drone held in place still makes (a drone
stopped before space it has not seen must turn to see it).

A drone held back (by an obstacle, or by the braking filter before space
it has not seen) falls behind its reference, and then flies toward the
reference's position, not along its velocity. With ``chase_distance`` > 0
and the estimated state connected, the target is then the heading from the
drone to the reference while the drone is farther than that from it:

    psi_t = atan2(r_y - p_y, r_x - p_x)   if |r_xy - p_xy| > chase_distance.

Look before you go (perception-aware yaw, as in Falanga et al.'s PAMPC,
IROS 2018): with the optional ``look_target`` input (x, y, z, mode) from
a planner (`uavlab.systems.planning.local_planner.LocalPlanner`: the unknown
space the drone is about to enter), the target is the heading from the
drone to that point while it is farther than ``look_min_distance``
horizontally (mode 1), with a sweep about it when the way ahead is
unknown (mode 2, a short scan):

    psi_t = atan2(l_y - p_y, l_x - p_x) + A sin(2 pi t / T_scan) [mode 2],

and the speed-scaled rate limit's floor is ``look_min_rate`` meanwhile
(a drone stopped before space it has not seen turns to see it).

The output ``yaw_reference`` (2) = (psi_d, psi_d_dot) feeds the sliding
mode's yaw channel (`uavlab.systems.controllers.sliding_mode`: psidot_d = psi_d_dot
- k (psi - psi_d)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.state import POSITION, VX, VY
from uavlab.systems.validation import require


@dataclass(frozen=True)
class TravelHeadingParams:
    """The yaw reference toward the direction of travel (module doc).

    lookahead: the target is the heading of v + lookahead a [s].
    min_speed: below this reference speed the target is held [m/s].
    time_constant: first-order lag toward the target [s].
    max_rate: yaw-rate limit of the reference [rad/s] (the AR.Drone's
        control_yaw is 1.75 rad/s; the lemniscate's heading turns at up to
        1 rad/s).
    max_acceleration: limit on the change of that rate [rad/s^2].
    start_time: the initial yaw is held until then [s] (the SLAM builds
        its first map on the view it started with).
    turn_per_metre: the rate limit is also this times the drone's
        horizontal speed [rad/m] (module doc; 0: off).
    min_rate: the floor of that speed-scaled limit [rad/s].
    chase_distance: farther than this from the reference, the target is
        the heading toward it [m] (module doc; 0: off).
    rate: update rate [Hz] (the sliding mode's 100 Hz).
    look_min_distance: the look target counts when farther than this [m]
        (module doc; only with the ``look_target`` input connected).
    look_min_rate: the rate limit's floor while looking [rad/s].
    scan_amplitude: A, the scan's half sweep [rad].
    scan_period: T_scan, the scan's period [s].
    """

    lookahead: float = 0.5
    min_speed: float = 0.02
    time_constant: float = 0.4
    max_rate: float = 0.4
    max_acceleration: float = 2.0
    start_time: float = 0.0
    turn_per_metre: float = 0.0
    min_rate: float = 0.0
    chase_distance: float = 0.0
    rate: float = 100.0
    look_min_distance: float = 0.3
    look_min_rate: float = 0.2
    scan_amplitude: float = 0.5
    scan_period: float = 4.0

    def __post_init__(self):
        for name in ("lookahead", "min_speed", "start_time",
                     "turn_per_metre", "min_rate", "chase_distance",
                     "look_min_distance", "look_min_rate",
                     "scan_amplitude"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, "must be >= 0")
        for name in ("time_constant", "max_rate", "max_acceleration",
                     "rate", "scan_period"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, "must be > 0")


def travel_heading(reference, lookahead: float, min_speed: float
                   ) -> float | None:
    """Heading [rad] of v + lookahead a of a 9-reference (p, v, a), or
    None when the reference's horizontal speed is below ``min_speed``."""
    r = np.asarray(reference, float)
    vx, vy = float(r[3]), float(r[4])
    if not (math.isfinite(vx) and math.isfinite(vy)) or \
            math.hypot(vx, vy) < max(min_speed, 1e-9):
        return None
    hx = vx + lookahead * float(r[6])
    hy = vy + lookahead * float(r[7])
    if math.hypot(hx, hy) < 1e-9:
        return math.atan2(vy, vx)
    return math.atan2(hy, hx)


def rate_limit(params: TravelHeadingParams, speed: float | None) -> float:
    """The yaw-rate limit [rad/s]: max_rate, and turn_per_metre x the
    horizontal ``speed`` (no less than min_rate) when both are given
    (module doc)."""
    if params.turn_per_metre <= 0.0 or speed is None \
            or not math.isfinite(speed):
        return params.max_rate
    return min(params.max_rate, max(params.min_rate,
                                    params.turn_per_metre * abs(speed)))


def chase_heading(reference, position, chase_distance: float
                  ) -> float | None:
    """Heading [rad] from ``position`` to the reference's position when
    farther than ``chase_distance`` (> 0) horizontally, else None."""
    r = np.asarray(reference, float)
    p = np.asarray(position, float)
    dx, dy = float(r[0] - p[0]), float(r[1] - p[1])
    if chase_distance <= 0.0 or not (math.isfinite(dx)
                                     and math.isfinite(dy)) \
            or math.hypot(dx, dy) <= chase_distance:
        return None
    return math.atan2(dy, dx)


def look_heading(look, position, t: float, params: TravelHeadingParams
                 ) -> float | None:
    """The heading [rad] toward the look target (x, y, z, mode) from
    ``position``, swept by the scan in mode 2 (module doc); None in mode
    0, or when the target is not finite or within look_min_distance."""
    q = np.asarray(look, float).reshape(4)
    p = np.asarray(position, float)
    mode = int(round(q[3])) if math.isfinite(q[3]) else 0
    dx, dy = float(q[0] - p[0]), float(q[1] - p[1])
    if mode <= 0 or not (math.isfinite(dx) and math.isfinite(dy)) \
            or math.hypot(dx, dy) <= params.look_min_distance:
        return None
    psi = math.atan2(dy, dx)
    if mode >= 2:
        psi += params.scan_amplitude * math.sin(
            2.0 * math.pi * t / params.scan_period)
    return psi


def heading_step(psi: float, rate: float, target: float | None, dt: float,
                 params: TravelHeadingParams,
                 max_rate: float | None = None) -> tuple[float, float]:
    """One update of (psi_d, psi_d_dot) toward ``target`` (None: come to
    rest, rate to 0 within the acceleration limit); ``max_rate`` replaces
    params.max_rate (`rate_limit`)."""
    limit = params.max_rate if max_rate is None else max_rate
    if target is None:
        wanted = 0.0
    else:
        err = math.remainder(target - psi, 2.0 * math.pi)
        wanted = max(-limit, min(limit, err / params.time_constant))
    dv = params.max_acceleration * dt
    rate = rate + max(-dv, min(dv, wanted - rate))
    psi = math.remainder(psi + rate * dt, 2.0 * math.pi)
    return psi, rate


class TravelHeading(LeafSystem):
    """The yaw reference toward the direction of travel (module doc).

    .. pydrake_system::
        name: TravelHeading
        input_ports:
        - reference
        - estimated_state (optional)
        - look_target (optional)
        output_ports:
        - yaw_reference

    ``reference`` (9): position, velocity, acceleration (a
    `ReferenceSource`); ``estimated_state`` (12, optional): its horizontal
    velocity sets the ``turn_per_metre`` limit, its position the
    ``chase_distance`` target; ``look_target`` (4, optional, with
    ``estimated_state``): (x, y, z, mode) where to look (module doc);
    ``yaw_reference`` (2):
    (psi_d [rad], psi_d_dot
    [rad/s]), held in discrete state, updated every ``1/rate`` s, starting
    at ``initial_yaw`` at rest (held until ``start_time``).
    """

    def __init__(self, params: TravelHeadingParams = TravelHeadingParams(),
                 initial_yaw: float = 0.0):
        super().__init__()
        self._params = params
        self._dt = 1.0 / params.rate
        self._ref = self.DeclareVectorInputPort("reference", 9)
        self._state = self.DeclareVectorInputPort("estimated_state", 12)
        self._look = self.DeclareVectorInputPort("look_target", 4)
        self._held = self.DeclareDiscreteState(
            BasicVector([float(initial_yaw), 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("yaw_reference", self._held)

    @property
    def params(self) -> TravelHeadingParams:
        return self._params

    def _update(self, context, discrete_state):
        psi, rate = context.get_discrete_state(self._held).get_value()
        p = self._params
        target = speed = None
        x = self._state.Eval(context) if self._state.HasValue(context) \
            else None
        if x is not None:
            speed = math.hypot(float(x[VX]), float(x[VY]))
        if context.get_time() >= p.start_time - 1e-9:
            ref = self._ref.Eval(context)
            target = travel_heading(ref, p.lookahead, p.min_speed)
            if x is not None:
                chase = chase_heading(ref, x[POSITION], p.chase_distance)
                target = target if chase is None else chase
        limit = rate_limit(p, speed)
        if x is not None and self._look.HasValue(context) \
                and context.get_time() >= p.start_time - 1e-9:
            look = look_heading(self._look.Eval(context), x[0:3],
                                context.get_time(), p)
            if look is not None:
                target = look
                limit = max(limit, min(p.max_rate, p.look_min_rate))
        psi, rate = heading_step(float(psi), float(rate), target, self._dt, p,
                                 limit)
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            [psi, rate])
