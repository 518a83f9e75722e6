"""Embedded PD attitude stabilisation and PD altitude regulation, ch. 2.1.

The outdoor platform's DSP "is programmed in C for automatic attitude
stabilization using a linear PD controller", and altitude and its estimated
speed "are used for automatic altitude regulation using a PD control"
(ch. 2.1.1). For the rigid body (1.3)-(1.4) this is

    tau_phi   = k_p,att (phi_d - phi)     - k_d,att phid
    tau_theta = k_p,att (theta_d - theta) - k_d,att thetad
    tau_psi   = k_p,psi wrap(psi_d - psi) - k_d,psi psid
    T = m (g - k_p,z (z - z_d) - k_d,z (zd - zd_d)) / (cos phi cos theta)

the thrust compensated by 1/(cos phi cos theta) so that its vertical part
stays m g plus the PD term when the airframe tilts. ``zd_d`` is the
set-point's own rate (the take-off/landing ramps of
:mod:`uavlab.systems.controllers.flight_modes`; 0 for a fixed altitude), fed
forward so that ramps are followed without lag.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.plants.quadrotor import QuadrotorParams
from uavlab.systems.state import (
    PITCH,
    PITCH_RATE,
    ROLL,
    ROLL_RATE,
    VZ,
    YAW,
    YAW_RATE,
    Z,
)
from uavlab.systems.validation import require, require_positive

# the native PD (attitude_altitude_pd's operations in the same order)
KERNEL = Path(__file__).with_name("attitude_kernel.c")


@dataclass(frozen=True)
class AttitudeGains:
    """Embedded PD gains (physical units) and the DSP loop rate.

    The thesis tunes them online and gives no values; the defaults place
    the roll/pitch loop at ~15 rad/s with damping 0.8 and yaw at ~6 rad/s
    for the outdoor platform's estimated inertia, altitude at 2 rad/s with
    damping 0.9 (k_p,z = w^2, k_d,z = 2 zeta w, per unit mass).
    k_p_att [N m/rad], k_d_att [N m s/rad]: roll and pitch.
    k_p_psi [N m/rad], k_d_psi [N m s/rad]: yaw.
    k_p_z [1/s^2], k_d_z [1/s]: altitude.
    max_thrust_to_weight: motor saturation.
    max_tilt_compensation: the 1/(cos phi cos theta) factor is capped (at
        ~60 deg of combined tilt) so a tumbling airframe does not ask for
        unbounded thrust.
    period: the DSP loop, at the IMU's 150 Hz (ch. 2.1.1) [s].
    """

    k_p_att: float = 3.6
    k_d_att: float = 0.384
    k_p_psi: float = 1.08
    k_d_psi: float = 0.324
    k_p_z: float = 4.0
    k_d_z: float = 3.6
    max_thrust_to_weight: float = 2.0
    max_tilt_compensation: float = 2.0
    period: float = 1.0 / 150.0

    def __post_init__(self):
        require_positive(self, (
            "k_p_att",
            "k_d_att",
            "k_p_psi",
            "k_d_psi",
            "k_p_z",
            "k_d_z",
            "period",
        ))
        require(
            self.max_thrust_to_weight > 1, "max_thrust_to_weight", "must be > 1"
        )
        require(
            self.max_tilt_compensation >= 1,
            "max_tilt_compensation",
            "must be >= 1",
        )


def attitude_altitude_pd(
    state, setpoint, gains: AttitudeGains, mass: float, gravity: float
):
    """``(T, tau_phi, tau_theta, tau_psi)`` of the embedded PD, plain floats.

    setpoint: ``[phi_d, theta_d, psi_d, z_d, zd_d]``.
    """
    g = gains
    phi, theta, psi = state[ROLL], state[PITCH], state[YAW]
    phi_d, theta_d, psi_d, z_d, zd_d = setpoint
    tau_phi = g.k_p_att * (phi_d - phi) - g.k_d_att * state[ROLL_RATE]
    tau_theta = g.k_p_att * (theta_d - theta) - g.k_d_att * state[PITCH_RATE]
    tau_psi = (
        g.k_p_psi * math.remainder(psi_d - psi, 2.0 * math.pi)
        - g.k_d_psi * state[YAW_RATE]
    )
    comp = math.cos(phi) * math.cos(theta)
    comp = (
        1.0 / comp
        if comp > 1.0 / g.max_tilt_compensation
        else (g.max_tilt_compensation)
    )
    thrust = (
        mass
        * (gravity - g.k_p_z * (state[Z] - z_d) - g.k_d_z * (state[VZ] - zd_d))
        * comp
    )
    t_max = g.max_thrust_to_weight * mass * gravity
    thrust = 0.0 if thrust < 0.0 else (t_max if thrust > t_max else thrust)
    return thrust, tau_phi, tau_theta, tau_psi


def gains_array(gains: AttitudeGains, params: QuadrotorParams):
    """The native kernel's ``g`` (attitude_kernel.c)."""
    return np.array([gains.k_p_att, gains.k_d_att, gains.k_p_psi,
                     gains.k_d_psi, gains.k_p_z, gains.k_d_z,
                     gains.max_tilt_compensation,
                     gains.max_thrust_to_weight, params.mass,
                     params.gravity], dtype=float)


def _has_nan(values) -> bool:
    """Whether a list of floats holds a NaN (one sum first: only a NaN,
    or inf - inf, makes it NaN)."""
    total = sum(values)
    return total != total and any(v != v for v in values)


class AttitudeAltitudeController(LeafSystem):
    """The outdoor platform's embedded PD loops (ch. 2.1), discrete 150 Hz.

    The output is held in discrete state, refreshed every ``gains.period``
    (one DSP period of delay). A state or set-point with a NaN is rejected
    and the previous output held. The update runs the native kernel
    ``attitude_kernel.c`` (`attitude_altitude_pd`'s arithmetic, which is
    the fallback without a C compiler: the same bits).

    .. pydrake_system::
        name: AttitudeAltitudeController
        input_ports:
        - state (12)
        - setpoint (5: phi_d, theta_d, psi_d [rad], z_d [m], zd_d [m/s])
        output_ports:
        - thrust_torque (4: T [N], tau_phi, tau_theta, tau_psi [N m])
    """

    def __init__(
        self,
        gains: AttitudeGains = AttitudeGains(),
        params: QuadrotorParams | None = None,
    ):
        super().__init__()
        self.gains = gains
        self.params = QuadrotorParams() if params is None else params
        self._state = self.DeclareVectorInputPort("state", 12)
        self._setpoint = self.DeclareVectorInputPort("setpoint", 5)
        # the native kernel's buffers: state, set-point, gains, output
        self._x, self._sp, self._out = np.zeros(12), np.zeros(5), np.zeros(4)
        self._g = gains_array(gains, self.params)
        lib = native.load(KERNEL)
        self._native = None if lib is None else native.bind(
            lib, "attitude_pd", [self._x, self._sp, self._g, self._out],
            restype=ctypes.c_int)
        held = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(gains.period, 0.0, self._update)
        # the output at t = 0 is the law at the initial state, not a zero
        # placeholder (the periodic update at t = 0 gives the same value)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        # the held output, read by Drake itself (no Python call per read)
        self.DeclareStateOutputPort("thrust_torque", held)

    def _update(self, context, discrete_state):
        if self._native is not None:
            self._x[:] = self._state.Eval(context)
            self._sp[:] = self._setpoint.Eval(context)
            if self._native():
                discrete_state.set_value(self._out)
            return  # a NaN: hold the previous output
        x = self._state.Eval(context).tolist()
        sp = self._setpoint.Eval(context).tolist()
        if _has_nan(x) or _has_nan(sp):
            return  # hold the previous output
        discrete_state.set_value(
            np.array(
                attitude_altitude_pd(
                    x,
                    sp,
                    self.gains,
                    self.params.mass,
                    self.params.gravity,
                )
            )
        )
