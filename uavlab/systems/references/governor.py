"""A reference governor: the path flown more slowly where it is not safe to
fly it at its nominal pace (future work 7.3, avoidance among many
obstacles, on the SLAM's own sparse map).

The nominal reference ``r(s)`` (any ``evaluate(s) -> (p, v, a)`` object,
`uavlab.systems.references.make_reference`) is flown at a phase ``s(t)`` whose
rate ``sigma = ds/dt`` lies in [0, 1] (1: the nominal pace). The governed
reference is the chain rule,

    p_g = p(s),  v_g = p'(s) sigma,  a_g = p''(s) sigma^2 + p'(s) sigma_dot,

so that the tracking controller sees a consistent (p, v, a). The wanted
pace is the smallest of three factors:

* map: ``no_map_factor`` while the visual chain has no metric map (SLAM not
  tracking, or the visual EKF's scale not yet known): the sparse map cannot
  say what is ahead, so the drone creeps on (it is not stopped: a
  monocular SLAM needs motion to (re)initialise);
* view: 1 while the camera (the estimated yaw) looks within
  ``view_full_angle`` of the path's direction at s, falling linearly to
  ``view_min_factor`` at ``view_stop_angle``: the drone turns to look
  before it goes (with `uavlab.systems.references.heading.TravelHeading` turning
  the camera toward the path);
* obstacle: 1 when the sparse-map distance ahead (the 3-D distance of
  `uavlab.systems.vision.obstacle_distance.ObstacleDistance3d`) is beyond
  ``go_distance`` or invalid, falling linearly to ``obstacle_min_factor``
  at ``stop_distance``: the repulsion (4.23) gets time to bend the path and
  the SLAM time to triangulate the obstacle;
* lag: 1 while the drone's estimated position is within ``lag_full_error``
  of the governed reference, falling linearly to ``lag_min_factor`` at
  ``lag_stop_error``: a drone held back (by an obstacle, or by the braking
  filter before space it has not seen) is waited for instead of being
  left behind, to cut across to a reference far ahead (1: off).

While the nominal reference rests (before its start time) the phase runs at
the nominal pace. ``sigma`` follows the wanted pace with its change limited
to ``max_pace_change`` per second (smooth accelerations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.state import POSITION, YAW
from uavlab.systems.validation import require


@dataclass(frozen=True)
class GovernorParams:
    """The pace factors (module doc).

    no_map_factor: pace while the SLAM has no metric map (1: off; slower
        flight starves the visual EKF's scale pairs and the SLAM's
        initialisation of motion: ``bench/RESULTS.md``).
    view_full_angle, view_stop_angle: camera-to-path angles of full pace
        and of ``view_min_factor`` [rad].
    view_min_factor: pace when the camera looks away from the path.
    go_distance, stop_distance: sparse-map distances ahead of full pace and
        of ``obstacle_min_factor`` [m].
    obstacle_min_factor: pace at ``stop_distance`` and closer.
    lag_full_error, lag_stop_error: the drone's distance from the governed
        reference of full pace and of ``lag_min_factor`` [m].
    lag_min_factor: pace at ``lag_stop_error`` and farther (1: off).
    max_pace_change: limit on d(sigma)/dt [1/s].
    rate: update rate [Hz].
    """

    no_map_factor: float = 1.0
    view_full_angle: float = math.radians(35.0)
    view_stop_angle: float = math.radians(90.0)
    view_min_factor: float = 0.4
    go_distance: float = 2.0
    stop_distance: float = 0.8
    obstacle_min_factor: float = 0.4
    lag_full_error: float = 0.5
    lag_stop_error: float = 1.5
    lag_min_factor: float = 1.0
    max_pace_change: float = 0.8
    rate: float = 100.0

    def __post_init__(self):
        for name in ("no_map_factor", "view_min_factor",
                     "obstacle_min_factor", "lag_min_factor"):
            value = getattr(self, name)
            require(math.isfinite(value) and 0 <= value <= 1, name,
                    "must be in [0, 1]")
        require(0 <= self.view_full_angle < self.view_stop_angle <= math.pi,
                "view_full_angle", "must be >= 0 and < view_stop_angle <= pi")
        require(0 < self.stop_distance < self.go_distance, "stop_distance",
                "must be > 0 and < go_distance")
        require(0 <= self.lag_full_error < self.lag_stop_error
                < math.inf, "lag_full_error",
                "must be >= 0 and < lag_stop_error (finite) [m]")
        require(math.isfinite(self.max_pace_change)
                and self.max_pace_change > 0, "max_pace_change", "must be > 0")
        require(math.isfinite(self.rate) and self.rate > 0, "rate",
                "must be > 0 Hz")


def ramp(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """y0 at x <= x0, y1 at x >= x1, linear between."""
    if x <= x0:
        return y0
    if x >= x1:
        return y1
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


def pace_factors(params: GovernorParams, *, map_ready: bool,
                 view_angle: float | None, distance: float | None,
                 lag: float | None = None
                 ) -> tuple[float, float, float, float]:
    """(map, view, obstacle, lag) factors of the wanted pace;
    ``view_angle`` [rad] between the camera and the path (None: no
    direction, 1), ``distance`` [m] the valid sparse-map distance ahead
    (None: nothing seen, 1), ``lag`` [m] the drone's distance from the
    governed reference (None: unknown, 1)."""
    p = params
    f_map = 1.0 if map_ready else p.no_map_factor
    f_view = 1.0 if view_angle is None else ramp(
        abs(view_angle), p.view_full_angle, p.view_stop_angle, 1.0,
        p.view_min_factor)
    f_obs = 1.0 if distance is None or not math.isfinite(distance) else ramp(
        distance, p.stop_distance, p.go_distance, p.obstacle_min_factor, 1.0)
    f_lag = 1.0 if lag is None or not math.isfinite(lag) else ramp(
        lag, p.lag_full_error, p.lag_stop_error, 1.0, p.lag_min_factor)
    return f_map, f_view, f_obs, f_lag


def governed(reference, s: float, sigma: float, sigma_dot: float):
    """(p, v, a) of the governed reference at phase s (module doc) and the
    nominal (p, v, a) at s."""
    p, v, a = reference.evaluate(s)
    v = np.asarray(v, float)
    a = np.asarray(a, float)
    return (np.asarray(p, float), v * sigma,
            a * sigma * sigma + v * sigma_dot), (np.asarray(p, float), v, a)


class ReferenceGovernor(LeafSystem):
    """The nominal reference flown at a governed pace (module doc).

    .. pydrake_system::
        name: ReferenceGovernor
        input_ports:
        - estimated_state
        - distance (optional)
        - valid (optional)
        - map_tracking (optional)
        - map_scale (optional)
        output_ports:
        - reference
        - path
        - pace

    ``estimated_state`` (12): its yaw is the camera's heading;
    ``distance``, ``valid`` (1 each): the sparse-map distance ahead
    (unconnected: nothing seen); ``map_tracking`` (1, 0/1) and
    ``map_scale`` (1, NaN until known): the map is ready when the SLAM
    tracks and the scale is known (unconnected: ready). ``reference`` (9):
    the governed (p, v, a); ``path`` (9): the nominal (p, v, a) at the
    phase s (the direction of the path, also when stopped: feed it to
    `TravelHeading`); ``pace`` (7): s, sigma, sigma_dot and the map, view,
    obstacle, lag factors. State: s, sigma, sigma_dot and the factors.
    """

    def __init__(self, reference, params: GovernorParams = GovernorParams()):
        super().__init__()
        self._reference = reference
        self._params = params
        self._dt = 1.0 / params.rate
        self._state = self.DeclareVectorInputPort("estimated_state", 12)
        self._distance = self.DeclareVectorInputPort("distance", 1)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._tracking = self.DeclareVectorInputPort("map_tracking", 1)
        self._scale = self.DeclareVectorInputPort("map_scale", 1)
        self._held = self.DeclareDiscreteState(
            BasicVector([0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        deps = {self.xd_ticket()}
        self.DeclareVectorOutputPort("reference", 9, self._calc_reference,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("path", 9, self._calc_path,
                                     prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("pace", self._held)

    @property
    def params(self) -> GovernorParams:
        return self._params

    def _both(self, context):
        s, sigma, sigma_dot = context.get_discrete_state(
            self._held).get_value()[:3]
        return governed(self._reference, float(s), float(sigma),
                        float(sigma_dot))

    def _calc_reference(self, context, output):
        p, v, a = self._both(context)[0]
        output.SetFromVector(np.concatenate((p, v, a)))

    def _calc_path(self, context, output):
        p, v, a = self._both(context)[1]
        output.SetFromVector(np.concatenate((p, v, a)))

    def _map_ready(self, context) -> bool:
        if self._tracking.HasValue(context) and \
                not self._tracking.Eval(context)[0] > 0.5:
            return False
        if self._scale.HasValue(context) and \
                not math.isfinite(float(self._scale.Eval(context)[0])):
            return False
        return True

    def _update(self, context, discrete_state):
        p = self._params
        s, sigma, sigma_dot = context.get_discrete_state(
            self._held).get_value()[:3]
        _, v, a = self._reference.evaluate(float(s))
        moving = math.hypot(v[0], v[1]) > 1e-6 or math.hypot(a[0], a[1]) \
            > 1e-6
        factors = (1.0, 1.0, 1.0, 1.0)
        if moving:
            x = np.asarray(self._state.Eval(context), float)
            view = None
            if math.hypot(v[0], v[1]) > 1e-3 and math.isfinite(x[YAW]):
                view = math.remainder(math.atan2(v[1], v[0]) - x[YAW],
                                      2 * math.pi)
            distance = None
            if self._distance.HasValue(context) and (
                    not self._valid.HasValue(context)
                    or self._valid.Eval(context)[0] > 0.5):
                distance = float(self._distance.Eval(context)[0])
            p_ref = self._reference.evaluate(float(s))[0]
            lag = float(np.linalg.norm(np.asarray(p_ref, float) - x[POSITION]))
            factors = pace_factors(p, map_ready=self._map_ready(context),
                                   view_angle=view, distance=distance,
                                   lag=lag)
        wanted = min(factors) if moving else 1.0
        dv = p.max_pace_change * self._dt
        change = max(-dv, min(dv, wanted - float(sigma)))
        sigma_new = float(sigma) + change
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            [float(s) + sigma_new * self._dt, sigma_new, change / self._dt,
             *factors])
