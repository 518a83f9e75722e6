"""Frontal collision avoidance by a repulsive potential, (4.23)-(4.25).

    F_rep = 0                                   if d > d_s
    F_rep = -k_rep (1/d - 1/d_s) (1/d^2)        if d <= d_s          (4.23)

``F_rep -> -inf`` as ``d -> 0``, so it is saturated (the thesis: "F_rep is
saturated at a maximum value").

Units. The thesis sent its commands to the AR.Drone through the
ardrone_autonomy / tum_ardrone interface, whose roll and pitch inputs are
*normalised* to [-1, 1] of the firmware's ``euler_angle_max``. Read in
radians, Table 4.1's k_rep = 4, d_s = 5 m would tilt the drone back by
17 deg at 2 m and more than the 12 deg limit everywhere closer: the drone
could not fly the lemniscate at all. Read as a normalised command, F_rep is
-0.06 (0.7 deg) at 3 m, -0.3 (3.6 deg) at 2 m and reaches a full-scale
command (-1) at 1.1 m. So the angle added is ``command_unit * F_rep`` with
``command_unit`` = the AR.Drone's ``euler_angle_max`` (0.21 rad), and F_rep
is saturated at ``-max_command`` = 1.5: it must exceed 1 to overcome a
full-scale forward command of the tracking controller (the sliding mode's
high gains saturate it for errors of a few cm), and a larger value makes the
stiff, undamped field bounce the drone off the wall (tuned in the
``collision-free`` scenario). It is added to the
sliding-mode attitude command on the axis that moves the drone along its
camera's optical axis, (4.24)-(4.25). The thesis writes it on phi_d because
its map frame has y as the depth axis; in this project's body frame (x
forward, the forward camera's axis, see ``uavlab/systems/sensors/cameras.py``) a
positive pitch accelerates the drone forward (R e3 ~ (s theta, -s phi, 1)
at psi = 0, (4.19)), so the same push away from the obstacle is
``theta_d + F_rep`` (F_rep <= 0). ``axis="roll"`` keeps the thesis's literal
form for a camera looking along body -y.

``CollisionAvoidance`` is a thin stateless system computing F_rep from the
obstacle distance when that estimate is valid. Its ``"angle_offset"`` (2:
added to phi_d, theta_d) feeds the ``angle_offset`` input of
``uavlab.systems.controllers.sliding_mode.SlidingModeController``, which adds it
after the angle extraction (4.20)-(4.21), i.e. (4.24)-(4.25). For any other
controller, its ``"command"`` output adds F_rep to an AR.Drone command
(4: phi_d, theta_d, zdot_d, psidot_d) passed through it.

3-D repulsion (future work 7.3). With the 3-D sparse-map distance
(:class:`uavlab.systems.vision.obstacle_distance.ObstacleDistance3d`: distance d
and unit direction u, drone -> obstacle, world frame), the field is a
vector of the saturated (4.23)'s magnitude pointing away from the
obstacle, in the same normalised command units:

    F = -min(|F_rep(d)|, max_command) u                    (4.23) in 3-D

and it is mapped like (4.24)-(4.25) onto the three commands that move the
drone in 3-D, in its heading frame (f = (cos psi, sin psi, 0), l = (-sin
psi, cos psi, 0)):

    theta_d += command_unit (F . f)    (positive pitch: forward)
    phi_d   -= command_unit (F . l)    (positive roll: towards -l)
    zdot_d  += climb_unit F_z          (climb rate [m/s])

For an obstacle straight ahead on the heading this is exactly the 1-D
law's theta_d + F_rep. ``climb_unit`` is the vertical speed of one unit
(0.5 m/s: the saturated field, 1.5 units, asks for 0.75 m/s, about the
AR.Drone's comfortable climb; ardrone_autonomy's normalised gaz). A pure
repulsion can stall the drone head-on in front of a wide obstacle (the
classic local minimum): the sideways/vertical components come from where
the nearest points are, off the travel axis. ``CollisionAvoidance3d`` is
the system.

Yielding (not in the thesis). Saturated at 1.5 units (0.315 rad), the
field only just outweighs a saturated tracking command, 0.21 rad on each
of roll and pitch (0.30 rad together): where the reference runs through
an obstacle the two balance and the drone is pressed into it. Within
``yield_distance`` of the nearest obstacle (d, valid) the tracking
command's component toward it is removed before the field is added
(:func:`yield_command`, in the same normalised units as F; a control
barrier's "no approach" half-space):

    w = (theta_d f + (-phi_d) l) / command_unit + zdot_d e3 / climb_unit
    w <- w - max(0, w . u) u                     if d < yield_distance

so that the field alone acts along u and the tracking command keeps only
its sideways part, which slides the drone around the obstacle after its
reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems.state import YAW
from uavlab.systems.validation import require


@dataclass(frozen=True)
class PotentialFieldParams:
    """(4.23) gains; ``k_rep`` and ``d_s`` from Table 4.1."""

    k_rep: float = 4.0  # repulsive gain [m^3], Table 4.1
    safe_distance: float = 5.0  # d_s [m], Table 4.1
    max_command: float = 1.5  # saturation |F_rep| <= this [normalised]
    command_unit: float = 0.21  # rad per unit of F_rep (euler_angle_max)
    min_distance: float = 0.05  # d clipped here (F_rep finite) [m]
    axis: Literal["pitch", "roll"] = "pitch"  # command entry F_rep is added to
    enabled: bool = True  # False: the command passes through unchanged

    def __post_init__(self):
        require(self.k_rep >= 0, "k_rep", "must be >= 0")
        require(self.safe_distance > 0, "safe_distance", "must be > 0 m")
        require(self.max_command > 0, "max_command", "must be > 0")
        require(self.command_unit > 0, "command_unit", "must be > 0 rad")
        require(0 < self.min_distance < self.safe_distance, "min_distance",
                "must be in (0, safe_distance) m")
        require(self.axis in ("pitch", "roll"), "axis", "must be pitch|roll")


def repulsive_force(d: float, gain: float, safe_distance: float) -> float:
    """(4.23) unsaturated: 0 beyond d_s, -gain (1/d - 1/d_s) / d^2 inside.

    ``d`` must be > 0. Also the repulsive term of the haptic law (4.27)
    (with ``gain = h_rep``, sign as the caller's axis needs).
    """
    if d > safe_distance:
        return 0.0
    return -gain * (1.0 / d - 1.0 / safe_distance) / (d * d)


def saturated_repulsion(d: float, params: PotentialFieldParams) -> float:
    """(4.23) saturated at ``-max_command``, as an angle [rad]
    (``command_unit`` per unit); NaN or d beyond d_s gives 0."""
    if not math.isfinite(d) or d > params.safe_distance:
        return 0.0
    f = repulsive_force(max(d, params.min_distance), params.k_rep,
                        params.safe_distance)
    return params.command_unit * max(f, -params.max_command)


class CollisionAvoidance(LeafSystem):
    """Adds the saturated repulsion (4.23) to the attitude command, (4.24).

    .. pydrake_system::
        name: CollisionAvoidance
        input_ports:
        - distance
        - valid (optional)
        - command (optional)
        output_ports:
        - angle_offset
        - repulsive_force
        - command

    ``distance`` (1) [m] and ``valid`` (1, 0/1) from ``ObstacleDistance``
    (``valid`` unconnected means valid); ``angle_offset`` (2): (F_rep, 0)
    or (0, F_rep) on (phi_d, theta_d) by ``axis``; ``repulsive_force``
    (1) [rad] the F_rep as an angle; ``command`` in/out (4): ``[phi_d,
    theta_d, zdot_d, psidot_d]`` with F_rep added (only if the command input is connected).
    """

    def __init__(self, params: PotentialFieldParams = PotentialFieldParams()):
        super().__init__()
        self._params = params
        self._index = 1 if params.axis == "pitch" else 0
        self._distance = self.DeclareVectorInputPort("distance", 1)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._command_in = self.DeclareVectorInputPort("command", 4)
        self.DeclareVectorOutputPort("angle_offset", 2, self._calc_offset)
        self.DeclareVectorOutputPort("repulsive_force", 1, self._calc_force)
        self.DeclareVectorOutputPort("command", 4, self._calc_command)

    @property
    def params(self) -> PotentialFieldParams:
        return self._params

    def _force(self, context) -> float:
        if not self._params.enabled:
            return 0.0
        if self._valid.HasValue(context) and self._valid.Eval(context)[0] < 0.5:
            return 0.0
        return saturated_repulsion(float(self._distance.Eval(context)[0]),
                                   self._params)

    def _calc_command(self, context, output):
        u = self._command_in.Eval(context)
        out = output.get_mutable_value()
        out[:] = u
        out[self._index] += self._force(context)

    def _calc_offset(self, context, output):
        out = output.get_mutable_value()
        out[:] = 0.0
        out[self._index] = self._force(context)

    def _calc_force(self, context, output):
        output.SetAtIndex(0, self._force(context))


# --------------------------------------------------------------------------
# 3-D repulsion
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Repulsion3dParams:
    """The 3-D field (module doc): ``repulsion`` the (4.23) gains,
    saturation and angle unit; ``climb_unit`` [m/s per unit of F];
    ``command_offsets``: what the ``command`` output adds -- "all" (roll,
    pitch and climb: wire it between any controller and the AR.Drone) or
    "climb" (only zdot_d, when the angles go through the sliding mode's
    ``angle_offset`` input as in (4.24)-(4.25))."""

    repulsion: PotentialFieldParams = field(
        default_factory=PotentialFieldParams)
    climb_unit: float = 0.5
    command_offsets: Literal["all", "climb"] = "all"
    yield_distance: float = 0.0  # [m]; 0: the thesis's sum, never yields

    def __post_init__(self):
        require(self.climb_unit >= 0, "climb_unit", "must be >= 0 m/s")
        require(math.isfinite(self.yield_distance)
                and self.yield_distance >= 0, "yield_distance",
                "must be >= 0 m")
        require(self.command_offsets in ("all", "climb"), "command_offsets",
                "must be all|climb")


def repulsion_vector(d: float, direction, params: PotentialFieldParams
                     ) -> np.ndarray:
    """F (3, world, normalised units) = -min(|F_rep(d)|, max_command) u:
    away from the obstacle seen at distance d in unit direction u; zero
    beyond d_s, for NaN d or a zero direction."""
    u = np.asarray(direction, float).reshape(3)
    n = float(np.linalg.norm(u))
    if not params.enabled or not math.isfinite(d) or n < 1e-12 \
            or not np.all(np.isfinite(u)):
        return np.zeros(3)
    magnitude = -saturated_repulsion(d, params) / params.command_unit
    return -magnitude * u / n


def repulsion_offsets(vector, yaw: float, command_unit: float,
                      climb_unit: float) -> np.ndarray:
    """(d phi_d, d theta_d, d zdot_d) for a repulsive vector (3, world,
    normalised): theta_d += unit F.f, phi_d -= unit F.l, zdot_d +=
    climb_unit F_z (heading frame f, l of ``yaw``)."""
    fx, fy, fz = (float(v) for v in np.asarray(vector, float).reshape(3))
    c, s = math.cos(yaw), math.sin(yaw)
    forward = c * fx + s * fy
    left = -s * fx + c * fy
    return np.array([-command_unit * left, command_unit * forward,
                     climb_unit * fz])


def yield_command(command, direction, yaw: float, command_unit: float,
                  climb_unit: float) -> np.ndarray:
    """The AR.Drone command (phi_d, theta_d, zdot_d, psidot_d) without its
    component toward the obstacle in unit direction u (world), in the
    field's normalised units (module doc, yielding); unchanged when it
    points away or u is degenerate."""
    out = np.array(command, float).reshape(4)
    u = np.asarray(direction, float).reshape(3)
    n = float(np.linalg.norm(u))
    if n < 1e-12 or not np.all(np.isfinite(u)) or not math.isfinite(yaw):
        return out
    u = u / n
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left = out[1] / command_unit, -out[0] / command_unit
    w = np.array([c * forward - s * left, s * forward + c * left,
                  out[2] / climb_unit if climb_unit > 0 else 0.0])
    toward = float(w @ u)
    if toward <= 0.0:
        return out
    angles_and_climb = repulsion_offsets(w - toward * u, yaw, command_unit,
                                         climb_unit)
    out[:2] = angles_and_climb[:2]
    if climb_unit > 0:
        out[2] = angles_and_climb[2]
    return out


class CollisionAvoidance3d(LeafSystem):
    """The 3-D saturated repulsion on roll, pitch and climb rate.

    .. pydrake_system::
        name: CollisionAvoidance3d
        input_ports:
        - distance
        - direction
        - valid (optional)
        - estimated_state
        - command (optional)
        output_ports:
        - angle_offset
        - climb_rate_offset
        - repulsive_vector
        - command

    ``distance`` (1) [m], ``direction`` (3, unit, world, drone ->
    obstacle) and ``valid`` (1, 0/1; unconnected: valid) from
    ``ObstacleDistance3d``; ``estimated_state`` (12): its yaw sets the
    heading frame. ``angle_offset`` (2): (d phi_d, d theta_d) [rad] for the
    sliding mode's ``angle_offset``; ``climb_rate_offset`` (1) [m/s];
    ``repulsive_vector`` (3) F in normalised units (world);
    ``command`` (4) ``[phi_d, theta_d, zdot_d, psidot_d]`` in plus the
    offsets (``command_offsets``: all three, or the climb rate only, the
    angles then already in the command in through the sliding mode's
    ``angle_offset``); within ``yield_distance`` of a valid obstacle the
    tracking part of the command in first loses its component toward it
    (:func:`yield_command`; the angle offsets are taken out and put back).
    """

    def __init__(self, params: Repulsion3dParams = Repulsion3dParams()):
        super().__init__()
        self._params = params
        self._distance = self.DeclareVectorInputPort("distance", 1)
        self._direction = self.DeclareVectorInputPort("direction", 3)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._state = self.DeclareVectorInputPort("estimated_state", 12)
        self._command_in = self.DeclareVectorInputPort("command", 4)
        self.DeclareVectorOutputPort("angle_offset", 2, self._calc_angles)
        self.DeclareVectorOutputPort("climb_rate_offset", 1,
                                     self._calc_climb)
        self.DeclareVectorOutputPort("repulsive_vector", 3,
                                     self._calc_vector)
        self.DeclareVectorOutputPort("command", 4, self._calc_command)

    @property
    def params(self) -> Repulsion3dParams:
        return self._params

    def _vector(self, context) -> np.ndarray:
        if self._valid.HasValue(context) and self._valid.Eval(context)[0] < 0.5:
            return np.zeros(3)
        return repulsion_vector(float(self._distance.Eval(context)[0]),
                                self._direction.Eval(context),
                                self._params.repulsion)

    def _offsets(self, context) -> np.ndarray:
        yaw = float(self._state.Eval(context)[YAW])
        if not math.isfinite(yaw):
            return np.zeros(3)
        p = self._params
        return repulsion_offsets(self._vector(context), yaw,
                                 p.repulsion.command_unit, p.climb_unit)

    def _calc_angles(self, context, output):
        output.SetFromVector(self._offsets(context)[:2])

    def _calc_climb(self, context, output):
        output.SetAtIndex(0, self._offsets(context)[2])

    def _calc_vector(self, context, output):
        output.SetFromVector(self._vector(context))

    def _yielding(self, context) -> bool:
        p = self._params
        if p.yield_distance <= 0.0 or not p.repulsion.enabled:
            return False
        if self._valid.HasValue(context) and self._valid.Eval(context)[0] < 0.5:
            return False
        d = float(self._distance.Eval(context)[0])
        return math.isfinite(d) and d < p.yield_distance

    def _calc_command(self, context, output):
        p = self._params
        u = np.array(self._command_in.Eval(context), float)
        off = self._offsets(context)
        if self._yielding(context):
            if p.command_offsets == "climb":
                u[:2] -= off[:2]  # the tracking command alone
            u = yield_command(u, self._direction.Eval(context),
                              float(self._state.Eval(context)[YAW]),
                              p.repulsion.command_unit, p.climb_unit)
            u[:3] += off
        elif p.command_offsets == "all":
            u[:3] += off
        else:
            u[2] += off[2]
        output.SetFromVector(u)
