"""PD position controller for the AR.Drone's autopilot inputs, (5.9)-(5.15).

Ch. 5.4.1 linearises the translational dynamics (1.3) about level flight,
m [xdd, ydd] ~ T [[s psi, c psi], [-c psi, s psi]] [phi_d, theta_d] (5.9)-(5.11)
(the autopilot makes phi ~ phi_d, theta ~ theta_d), and inverts it with a PD
law on the position error (5.12)-(5.13). Generalised here to trajectory
tracking with acceleration feed-forward: with the desired accelerations

    u_x = xdd_r - k_px (x - x_r) - k_dx (xd - xd_r)
    u_y = ydd_r - k_py (y - y_r) - k_dy (yd - yd_r)

the commands are (5.13), with T/m = g + zdd_r (hover thrust plus the
reference's vertical acceleration):

    phi_d   = (m/T) ( s psi u_x - c psi u_y)
    theta_d = (m/T) ( c psi u_x + s psi u_y)

so theta_d > 0 (nose down about body y, R = Rz Ry Rx) flies toward +x of the
body and phi_d > 0 toward -y (body y is left). Altitude and yaw follow
(5.15) and (5.14), the altitude with the reference's vertical speed fed
forward:

    zdot_d   = zd_r - k_pz (z - z_r) - k_dz (zd - zd_r)            (5.15)
    psidot_d = -k_ppsi wrap(psi - psi_d) - k_dpsi psid              (5.14)

The reference (9) carries no yaw: psi_d is a gain-set constant.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.sensors.kinematics import wrap_angle
from uavlab.systems.state import (
    REF_AX,
    REF_AY,
    REF_AZ,
    REF_VX,
    REF_VY,
    REF_VZ,
    REF_X,
    REF_Y,
    REF_Z,
    VX,
    VY,
    VZ,
    X,
    Y,
    YAW,
    YAW_RATE,
    Z,
)
from uavlab.systems.validation import require_nonnegative, require_positive


@dataclass(frozen=True)
class PDGains:
    """Gains of (5.13)-(5.15) and the loop's rate.

    The thesis gives no values for (5.13); these are tuned for the AR.Drone
    model (closed loop natural frequency ~1.4 rad/s, damping ~0.9 per axis,
    well below the autopilot's ~12 rad/s attitude loop: the time-scale
    separation ch. 5.4 relies on).
    k_px, k_py [1/s^2], k_dx, k_dy [1/s]: horizontal PD (5.12).
    k_pz [1/s], k_dz [-]: altitude (5.15).
    k_ppsi [1/s], k_dpsi [-]: yaw (5.14); psi_d the desired yaw [rad].
    gravity: g [m/s^2] (T/m at hover).
    max_tilt: clip of phi_d, theta_d [rad] (the firmware's 30 deg ceiling;
        the drone clips again at its own euler_angle_max).
    period: control rate, 100 Hz (ch. 2.2.1) [s].
    """

    k_px: float = 2.0
    k_py: float = 2.0
    k_dx: float = 2.5
    k_dy: float = 2.5
    k_pz: float = 1.5
    k_dz: float = 0.0
    k_ppsi: float = 1.5
    k_dpsi: float = 0.0
    psi_d: float = 0.0
    gravity: float = 9.81
    max_tilt: float = 0.52
    period: float = 0.01

    def __post_init__(self):
        require_nonnegative(self, (
            "k_px",
            "k_py",
            "k_dx",
            "k_dy",
            "k_pz",
            "k_dz",
            "k_ppsi",
            "k_dpsi",
        ))
        require_positive(self, ("gravity", "max_tilt", "period"))


KERNEL = Path(__file__).with_name("pd_kernel.c")


def gains_array(gains: PDGains) -> np.ndarray:
    """The native kernel's gains ``g`` (pd_kernel.c)."""
    return np.array([gains.k_px, gains.k_py, gains.k_dx, gains.k_dy,
                     gains.k_pz, gains.k_dz, gains.k_ppsi, gains.k_dpsi,
                     gains.psi_d, gains.gravity, gains.max_tilt],
                    dtype=float)


def pd_position_command(state, reference, gains: PDGains):
    """``[phi_d, theta_d, zdot_d, psidot_d]`` from a 12-state and a 9-reference.

    Plain floats, (5.13)-(5.15) with feed-forward (module docstring).
    """
    g = gains
    x, y, z, psi = state[X], state[Y], state[Z], state[YAW]
    xd, yd, zd, psid = state[VX], state[VY], state[VZ], state[YAW_RATE]
    ux = (
        reference[REF_AX]
        - g.k_px * (x - reference[REF_X])
        - g.k_dx * (xd - reference[REF_VX])
    )
    uy = (
        reference[REF_AY]
        - g.k_py * (y - reference[REF_Y])
        - g.k_dy * (yd - reference[REF_VY])
    )
    t_over_m = g.gravity + reference[REF_AZ]
    if t_over_m < 0.5 * g.gravity:
        t_over_m = 0.5 * g.gravity
    c, s = math.cos(psi), math.sin(psi)
    phi_d = (s * ux - c * uy) / t_over_m
    theta_d = (c * ux + s * uy) / t_over_m
    lim = g.max_tilt
    phi_d = -lim if phi_d < -lim else (lim if phi_d > lim else phi_d)
    theta_d = -lim if theta_d < -lim else (lim if theta_d > lim else theta_d)
    zdot_d = (
        reference[REF_VZ]
        - g.k_pz * (z - reference[REF_Z])
        - g.k_dz * (zd - reference[REF_VZ])
    )
    psidot_d = -g.k_ppsi * wrap_angle(psi - g.psi_d) - g.k_dpsi * psid
    return phi_d, theta_d, zdot_d, psidot_d


class PDPositionController(LeafSystem):
    """Position-tracking PD for the AR.Drone (5.13)-(5.15), discrete 100 Hz.

    The command is held in discrete state and refreshed every
    ``gains.period`` from the sampled state and reference, so it reaches the
    drone one control period later (the ground station's loop delay). A
    state or reference with a NaN is rejected: the previous command is held.
    The update runs the native kernel `KERNEL` (the arithmetic of
    `pd_position_command`, which is the fallback without a C compiler);
    the output port is the state itself (C++).

    .. pydrake_system::
        name: PDPositionController
        input_ports:
        - state (12: true or estimated quadrotor state)
        - reference (9: position, velocity, acceleration)
        output_ports:
        - command (4: phi_d, theta_d, zdot_d, psidot_d)
    """

    def __init__(self, gains: PDGains = PDGains()):
        super().__init__()
        self.gains = gains
        # the kernel's buffers: state, reference, gains, command
        self._x, self._r = np.zeros(12), np.zeros(9)
        self._g, self._out = gains_array(gains), np.zeros(4)
        lib = native.load(KERNEL)
        self._native = None if lib is None else native.bind(
            lib, "pd_command", [self._x, self._r, self._g, self._out],
            restype=ctypes.c_int)
        self._state = self.DeclareVectorInputPort("state", 12)
        self._reference = self.DeclareVectorInputPort("reference", 9)
        index = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(gains.period, 0.0, self._update)
        self.DeclareStateOutputPort("command", index)

    def _update(self, context, discrete_state):
        self._x[:] = self._state.Eval(context)
        self._r[:] = self._reference.Eval(context)
        if self._native is not None:
            if not self._native():
                return  # a NaN: hold the previous command
        else:
            if np.isnan(self._x).any() or np.isnan(self._r).any():
                return
            self._out[:] = pd_position_command(
                self._x.tolist(), self._r.tolist(), self.gains)
        discrete_state.set_value(self._out)
