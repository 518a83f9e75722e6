"""Haptic teleoperation: handle -> AR.Drone command (4.26), forces (4.27).

Axes. The thesis writes the wall along its y (depth) axis, and its depth
axis drives φ_d with gain k_hy and carries the repulsive force F_y. Here, as
everywhere in uavlab, forward is x (world and body, yaw 0) and the handle's
axes are the drone's (x_h forward, y_h left, z_h up; see
`uavlab.systems.operators.haptic_device`). So the depth axis is x_h: it drives the
pitch θ_d with the thesis's depth gain k_hy = 14.3 and carries the repulsive
force; the lateral axis y_h drives the roll φ_d with k_hx = 12.7. With
R = Rz Ry Rx (1.5) a positive pitch accelerates the drone toward +x and a
positive roll toward -y, hence the minus sign on the roll channel: pushing
the handle forward flies forward, pushing it left flies left.

Units (Table 4.1 made consistent).

- (4.26) in SI as printed: the handle position in metres (±5 cm of travel),
  k_hy = 14.3 rad/m, k_hx = 12.7 rad/m, k_hz = 18.2 (m/s)/m. The command is
  clipped to the AR.Drone's limits (``euler_angle_max`` 0.21 rad,
  ``control_vz_max`` 0.7 m/s, as its firmware does), so the tilt saturates
  at 1.5 cm of travel and the climb rate at 3.8 cm. (Reading the gains as
  giving the SDK's normalised [-1, 1] command instead, full tilt would need
  7 cm, beyond the 5 cm of travel, and the feedback could not make the
  drone brake hard enough: the fast attempt of 4.5.2 then reaches the wall.)
- (4.27): k_p = 100 N/m as printed (5 N at the edge of the workspace). The
  printed k_d = 500 taken as N s/m would give the 0.15 kg handle a time
  constant m/k_d = 0.3 ms, far below the 10 ms haptic loop, and the
  discrete loop would be unstable; we read it as acting on the position
  difference per 10 ms tick (m/tick), i.e. k_d = 500 x 0.01 s = 5 N s/m
  (damping ratio 0.6 on the device alone).
- h_rep = 2 N m^3 and d_s = 5 m (Table 4.1): 1.6 N at 1 m, 5 N at 0.7 m;
  the device saturates it at 8.9 N near 0.6 m.
- The repulsive term is added to the PD term on the depth axis: the sum is
  continuous at d = d_s (F_rep(d_s) = 0), whereas switching the PD off
  inside d_s, as (4.27) can be read, would jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.controllers.potential_field import (
    repulsive_force as potential_repulsion,
)
from uavlab.systems.validation import (
    ConfigError,
    require_nonnegative,
    require_positive,
)


@dataclass(frozen=True)
class HapticTeleopParams:
    """Gains of (4.26)-(4.27); defaults from Table 4.1 (see module doc)."""

    k_pitch: float = 14.3  # x_h -> θ_d, the thesis's k_hy [rad/m]
    k_roll: float = 12.7  # y_h -> φ_d, the thesis's k_hx [rad/m]
    k_climb: float = 18.2  # z_h -> ż_d, the thesis's k_hz [(m/s)/m]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # off_x,y,z [m]
    max_tilt: float = 0.21  # AR.Drone euler_angle_max [rad] (ArDroneParams)
    max_climb_rate: float = 0.7  # AR.Drone control_vz_max [m/s]
    k_p: tuple[float, float, float] = (100.0, 100.0, 100.0)  # [N/m]
    k_d: tuple[float, float, float] = (5.0, 5.0, 5.0)  # [N s/m], see doc
    h_rep: float = 2.0  # repulsive gain [N m^3] (Table 4.1)
    safe_distance: float = 5.0  # d_s [m] (Table 4.1)
    min_distance: float = 0.05  # d is clipped here: F_rep stays finite [m]
    repulsion: bool = True  # False: no obstacle force (PD centring kept)
    distance_hold: float = 0.5  # keep the last valid d this long [s]
    rate: float = 100.0  # haptic loop [Hz]

    def __post_init__(self):
        require_positive(self, ("k_pitch", "k_roll", "k_climb", "max_tilt",
                                "max_climb_rate", "safe_distance",
                                "min_distance", "rate"), finite=True)
        require_nonnegative(self, ("h_rep", "distance_hold"), finite=True)
        require_nonnegative(self, ("k_p", "k_d"), finite=True, entries=True)
        if self.min_distance >= self.safe_distance:
            raise ConfigError("min_distance", "must be < safe_distance")


def _clip(u: float, limit: float) -> float:
    return -limit if u < -limit else (limit if u > limit else u)


def teleop_command(handle_position, params: HapticTeleopParams):
    """(4.26): handle position [m] -> (φ_d [rad], θ_d [rad], ż_d [m/s]),
    clipped to the AR.Drone's tilt and climb-rate limits."""
    off = params.offset
    tilt = params.max_tilt
    theta_d = _clip(params.k_pitch * (handle_position[0] - off[0]), tilt)
    phi_d = _clip(-params.k_roll * (handle_position[1] - off[1]), tilt)
    zdot_d = _clip(params.k_climb * (handle_position[2] - off[2]),
                   params.max_climb_rate)
    return (phi_d, theta_d, zdot_d)


def repulsive_force(d: float, h_rep: float, safe_distance: float) -> float:
    """The magnitude of the repulsive term of (4.27), >= 0 [N].

    Zero beyond d_s, h_rep (1/d - 1/d_s) / d^2 inside; it pushes the handle
    away from the obstacle (toward -x_h for a frontal wall). The potential
    of (4.23) with gain h_rep.
    """
    if not d < safe_distance:
        return 0.0
    return -potential_repulsion(d, h_rep, safe_distance)


def feedback_force(position, velocity, distance, params: HapticTeleopParams):
    """(4.27): PD centring on every axis plus the repulsive force on x_h.

    `distance` is the frontal distance d [m], or None when no obstacle is
    known. Returns (force (3) [N], repulsive magnitude [N]).
    """
    kp, kd = params.k_p, params.k_d
    f = [-kp[i] * position[i] - kd[i] * velocity[i] for i in range(3)]
    rep = 0.0
    if params.repulsion and distance is not None:
        d = max(float(distance), params.min_distance)
        rep = repulsive_force(d, params.h_rep, params.safe_distance)
        f[0] -= rep
    return f, rep


# Discrete state layout of HapticTeleoperation.
_P_PREV = slice(0, 3)  # last handle reading [m]
_CMD = slice(3, 6)  # φ_d, θ_d, ż_d
_FORCE = slice(6, 9)  # force command [N]
_REP = 9  # repulsive magnitude [N]
_D_HELD = 10  # last valid distance [m]
_T_VALID = 11  # when it was measured [s]
_STARTED = 12  # 1 after the first tick (velocity needs two readings)
_STATE_SIZE = 13


class HapticTeleoperation(LeafSystem):
    """The haptic node: the handle drives the AR.Drone, the wall pushes back.

    .. pydrake_system::
        name: HapticTeleoperation
        input_ports:
        - handle_position
        - distance
        - valid
        output_ports:
        - command
        - force_command
        - repulsive_force

    ``handle_position`` (3, m): the device's encoder reading; ``distance``
    (1, m) and ``valid`` (1, 0/1): the frontal obstacle distance, from the
    vision (4.22) or a true-distance source. ``command`` (4): the AR.Drone
    input [φ_d, θ_d, ż_d, ψ̇_d = 0]; ``force_command`` (3, N): (4.27) for
    the device (which saturates it); ``repulsive_force`` (1, N): the
    repulsive term alone. The handle velocity is the backward difference of
    the readings at the loop rate. A distance that is invalid or not finite
    is ignored; the last valid one is kept for ``distance_hold`` seconds.
    """

    def __init__(self, params: HapticTeleopParams = HapticTeleopParams()):
        super().__init__()
        self._params = params
        self._dt = 1.0 / params.rate
        self._handle = self.DeclareVectorInputPort("handle_position", 3)
        self._distance = self.DeclareVectorInputPort("distance", 1)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        x0 = np.zeros(_STATE_SIZE)
        x0[_D_HELD] = math.inf
        x0[_T_VALID] = -math.inf
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        deps = {self.xd_ticket()}
        self.DeclareVectorOutputPort("command", 4, self._calc_command,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("force_command", 3, self._calc_force,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("repulsive_force", 1, self._calc_rep,
                                     prerequisites_of_calc=deps)

    @property
    def params(self) -> HapticTeleopParams:
        return self._params

    def _update(self, context, discrete_state):
        params = self._params
        x = context.get_discrete_state(self._state).get_value().copy()
        p = self._handle.Eval(context)
        if not np.all(np.isfinite(p)):
            raise ValueError(
                f"HapticTeleoperation: non-finite handle_position {list(p)}")
        t = context.get_time()
        d = float(self._distance.Eval(context)[0])
        valid = float(self._valid.Eval(context)[0]) > 0.5
        if valid and math.isfinite(d):
            x[_D_HELD], x[_T_VALID] = d, t
        distance = (x[_D_HELD]
                    if t - x[_T_VALID] <= params.distance_hold + 1e-9
                    else None)
        if x[_STARTED] > 0.5:
            v = [(p[i] - x[i]) / self._dt for i in range(3)]
        else:
            v = [0.0, 0.0, 0.0]
        force, rep = feedback_force(p, v, distance, params)
        x[_P_PREV] = p
        x[_CMD] = teleop_command(p, params)
        x[_FORCE] = force
        x[_REP] = rep
        x[_STARTED] = 1.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_command(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        output.SetFromVector([x[3], x[4], x[5], 0.0])

    def _calc_force(self, context, output: BasicVector):
        output.SetFromVector(
            context.get_discrete_state(self._state).get_value()[_FORCE])

    def _calc_rep(self, context, output: BasicVector):
        output.SetFromVector(
            [context.get_discrete_state(self._state).get_value()[_REP]])
