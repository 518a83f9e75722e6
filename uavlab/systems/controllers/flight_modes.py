"""Flight-mode manager: automatic take-off and landing (ch. 2.1).

The outdoor platform's ground station sends "high order commands ... for
taking-off and landing, changing the operation mode" and the DSP runs
"automatic take-off and landing routines" (ch. 2.1.1-2.1.2). Here the
commands come from a schedule (``takeoff_time``, ``land_time``) and the
routines are altitude set-point ramps for the embedded altitude PD
(:mod:`uavlab.systems.controllers.attitude`):

    LANDED (0)  -> at takeoff_time: TAKEOFF
    TAKEOFF (1) z_d climbs from the current height at climb_rate, easing
                in near hover_altitude; within 5 mm of it: MISSION
    MISSION (2) hover at hover_altitude, or follow the "mission_setpoint"
                input when connected; at land_time: LANDING
    LANDING (3) z_d descends at descent_rate, slowing to flare_rate below
                flare_height; touchdown (z <= touchdown_height) or z_d at
                landed_setpoint: LANDED
    LANDED      z_d = landed_setpoint (below the floor), so the altitude PD
                asks for less than the weight and the airframe rests.

The ramps are continuous in z_d and carry their rate zd_d (fed forward by
the altitude PD), so the vertical speed at touchdown is about flare_rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems.state import YAW, Z
from uavlab.systems.validation import require, require_positive

LANDED, TAKEOFF, MISSION, LANDING = 0, 1, 2, 3
MODE_NAMES = {
    LANDED: "landed",
    TAKEOFF: "takeoff",
    MISSION: "mission",
    LANDING: "landing",
}


@dataclass(frozen=True)
class FlightModeParams:
    """Schedule and ramp rates of the automatic take-off and landing.

    takeoff_time, land_time: when the ground station commands them [s]
        (land_time = inf: never).
    hover_altitude: MISSION height without a mission set-point [m].
    climb_rate, descent_rate, flare_rate: set-point ramp speeds [m/s].
    flare_height: below it the descent slows to flare_rate [m].
    touchdown_height: measured height counted as on the floor [m].
    landed_setpoint: altitude set-point while landed, below the floor [m].
    period: the manager's update rate [s].
    """

    # inf allowed here (never land); uavlab.config rejects it elsewhere
    _ALLOW_INF = ("land_time",)

    takeoff_time: float = 1.0
    land_time: float = 20.0
    hover_altitude: float = 1.5
    climb_rate: float = 0.5
    descent_rate: float = 0.4
    flare_rate: float = 0.15
    flare_height: float = 0.4
    touchdown_height: float = 0.01
    landed_setpoint: float = -0.3
    period: float = 0.01

    def __post_init__(self):
        require_positive(self, (
            "hover_altitude",
            "climb_rate",
            "descent_rate",
            "flare_rate",
            "flare_height",
            "touchdown_height",
            "period",
        ))
        require(
            self.landed_setpoint < 0,
            "landed_setpoint",
            "must be < 0 (below the floor)",
        )
        require(
            0 <= self.takeoff_time < self.land_time,
            "takeoff_time",
            f"must be >= 0 and < land_time ({self.land_time})",
        )


def flight_mode_step(
    mode: int,
    z_d: float,
    t: float,
    z: float,
    mission_z: float,
    params: FlightModeParams,
):
    """One manager update: ``(mode, z_d, zd_d)`` after ``params.period``.

    ``mission_z``: the mission's altitude set-point (hover_altitude without
    one). Plain floats.
    """
    p = params
    h = p.period
    if mode == LANDED:
        if p.takeoff_time <= t < p.land_time:
            return TAKEOFF, max(z, 0.0), 0.0
        return LANDED, p.landed_setpoint, 0.0
    if mode in (TAKEOFF, MISSION) and t >= p.land_time:
        return LANDING, z_d, 0.0
    if mode == TAKEOFF:
        gap = mission_z - z_d
        if gap <= 0.005:
            return MISSION, mission_z, 0.0
        # Climb at climb_rate, easing in over the last climb_rate/2 metres
        # (rate 2/s x gap) so the hand-over to hover does not overshoot.
        rate = min(p.climb_rate, 2.0 * gap)
        return TAKEOFF, z_d + rate * h, rate
    if mode == MISSION:
        return MISSION, mission_z, 0.0
    # LANDING
    if z <= p.touchdown_height or z_d <= p.landed_setpoint:
        return LANDED, p.landed_setpoint, 0.0
    rate = p.flare_rate if z_d <= p.flare_height else p.descent_rate
    return LANDING, z_d - rate * h, -rate


class FlightModeManager(LeafSystem):
    """Take-off / mission / landing modes and the altitude set-point ramps.

    .. pydrake_system::
        name: FlightModeManager
        input_ports:
        - state (12: measured or true quadrotor state)
        - mission_setpoint (4: phi_d, theta_d, psi_d, z_d; optional: hover
          level at the current yaw and hover_altitude when unconnected)
        output_ports:
        - setpoint (5: phi_d, theta_d, psi_d, z_d, zd_d) for
          AttitudeAltitudeController
        - mode (1: 0 landed, 1 takeoff, 2 mission, 3 landing)

    Discrete state ``[mode, z_d, zd_d, psi_hold]``; psi_hold is the yaw
    held without a mission set-point (the yaw at take-off).
    """

    def __init__(self, params: FlightModeParams = FlightModeParams()):
        super().__init__()
        self.params = params
        self._state = self.DeclareVectorInputPort("state", 12)
        self._mission = self.DeclareVectorInputPort("mission_setpoint", 4)
        self._xd = self.DeclareDiscreteState(
            np.array([LANDED, params.landed_setpoint, 0.0, 0.0])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )
        self.DeclareVectorOutputPort(
            "setpoint",
            5,
            self._calc_setpoint,
            prerequisites_of_calc={self.xd_ticket(), self._mission.ticket()},
        )
        self.DeclareVectorOutputPort(
            "mode", 1, self._calc_mode, prerequisites_of_calc={self.xd_ticket()}
        )

    def _update(self, context, discrete_state):
        mode, z_d, _, psi_hold = context.get_discrete_state_vector().value()
        x = self._state.Eval(context)
        if math.isnan(x[Z]) or math.isnan(x[YAW]):
            return  # hold: a NaN measurement changes nothing
        if self._mission.HasValue(context):
            mission_z = float(self._mission.Eval(context)[3])
            if math.isnan(mission_z):
                mission_z = z_d
        else:
            mission_z = self.params.hover_altitude
        new_mode, z_d, zd_d = flight_mode_step(
            int(mode),
            float(z_d),
            context.get_time(),
            float(x[Z]),
            mission_z,
            self.params,
        )
        if int(mode) == LANDED:
            psi_hold = float(x[YAW])
        discrete_state.set_value(np.array([new_mode, z_d, zd_d, psi_hold]))

    def _calc_setpoint(self, context, output):
        mode, z_d, zd_d, psi_hold = context.get_discrete_state_vector().value()
        if mode != LANDED and self._mission.HasValue(context):
            m = self._mission.Eval(context)
            output.SetFromVector([m[0], m[1], m[2], z_d, zd_d])
        else:
            output.SetFromVector([0.0, 0.0, psi_hold, z_d, zd_d])

    def _calc_mode(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state_vector().GetAtIndex(0))
