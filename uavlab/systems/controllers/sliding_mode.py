"""2-sliding-mode trajectory tracking, (4.3)-(4.21), and super-twisting.

Time-scale separation (4.3.1): the translational loop computes the virtual
control u = (T R e3)_d, a desired thrust vector, and the desired angles are
extracted from it, (4.18)-(4.21), for an inner attitude loop (the embedded
PD of the outdoor quadrotor, the AR.Drone's firmware).

Twisting, (4.4)-(4.7), with the switching function sigma = e + k1 int(e),
e = xi - xi_d:

    u = m (g e3 + xi_dd_d - k1 e_dot - r1 Sgn(sigma) - r2 Sgn(sigma_dot)
           - k2 sigma_dot)

(The thesis prints "-k1 xi_bar"; the term that cancels k1 xi_bar_dot in
(4.5) is -k1 e_dot, used here.) Sgn is replaced by the high-gain saturation
of (4.28), sat(s / epsilon). Convergence under ||w|| <= m a needs r2 > a and
r1 > r2 + a, (4.13)-(4.17).

Super-twisting (proposed in 4.5.1 and 7.3 against chattering), on the
relative-degree-one surface s = sigma_dot + c sigma:

    u = m (g e3 + xi_dd_d - k1 e_dot - c sigma_dot
           - lambda |s|^(1/2) sat(s/eps) - k_s s + v),
    v_dot = -alpha sat(s/eps)

so that s_dot = -lambda |s|^(1/2) sgn(s) - k_s s + v + w/m: continuous
control, finite-time convergence if |d(w/m)/dt| <= L with lambda =
1.5 sqrt(L), alpha = 1.1 L (Levant's classical choice). The linear term
k_s s (Moreno's generalised super-twisting) damps the loop inside the
boundary layer, where the pure STA linearises to s_dd + (alpha/eps) s = 0,
an undamped oscillation that the attitude loop's lag destabilises
(measured on the outdoor quadrotor: a growing +-3 m oscillation).

Three adapters read the same core: ``attitude_setpoint`` (phi_d, theta_d,
psi_d, z_d, zdot_d), the set-point of the outdoor quadrotor's embedded PD
(`uavlab.systems.controllers.attitude`, its ``setpoint`` input);
``ardrone_command`` (phi_d, theta_d, zdot_d, psidot_d) for the AR.Drone;
``attitude_command`` (T_d, phi_d, theta_d, psi_d), the thrust and angles
of (4.18)-(4.21) for an attitude loop that takes a thrust. The repulsive
term of (4.24) enters through ``angle_offset``.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.sensors.noise import nonnegative, positive
from uavlab.systems.state import (
    REF_ACCELERATION,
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
    Z,
)
from uavlab.systems.validation import require

# the native tick (sliding_mode_step's operations in the same order)
KERNEL = Path(__file__).with_name("sliding_mode_kernel.c")


def _three(name, value):
    require(len(value) == 3 and all(v >= 0 for v in value), name,
            "must be 3 non-negative numbers (x, y, z)")


@dataclass(frozen=True)
class TwistingGains:
    """Gains of (4.4)-(4.6), (4.28); x, y from Table 4.1, z the same.

    r1, r2 are not listed in Table 4.1 ("small gains have been chosen in the
    discontinuous terms"): they are chosen for the outdoor wind bound
    a = max ||w|| / m = 2 N / 1.38 kg = 1.45 m/s^2, r2 > a, r1 > r2 + a.
    """

    k1: tuple[float, float, float] = (2.0, 2.0, 2.0)  # Table 4.1 [1/s]
    k2: tuple[float, float, float] = (25.0, 25.0, 25.0)  # Table 4.1 [1/s]
    r1: float = 3.5  # [m/s^2], > r2 + a (4.17)
    r2: float = 1.6  # [m/s^2], > a (4.13)
    epsilon: float = 0.5  # Table 4.1, saturation width of (4.28) [m]

    def __post_init__(self):
        _three("k1", self.k1)
        _three("k2", self.k2)
        nonnegative("r1", self.r1)
        nonnegative("r2", self.r2)
        positive("epsilon", self.epsilon)

    def satisfies_convergence(self, a: float) -> bool:
        """r2 > a and r1 > r2 + a, (4.13)-(4.17)."""
        return self.r2 > a and self.r1 > self.r2 + a


@dataclass(frozen=True)
class SuperTwistingGains:
    """Super-twisting gains; lambda = 1.5 sqrt(L), alpha = 1.1 L, L = 1.5."""

    k1: tuple[float, float, float] = (2.0, 2.0, 2.0)  # Table 4.1 [1/s]
    c: tuple[float, float, float] = (1.5, 1.5, 1.5)  # s = sigma_dot + c sigma
    lam: float = 1.85  # 1.5 sqrt(L) [m^0.5/s^1.5]
    alpha: float = 1.65  # 1.1 L [m/s^3]
    k_s: float = 2.0  # linear term on s (generalised STA) [1/s]
    epsilon: float = 0.5  # boundary layer of sgn(s), Table 4.1's [m/s]

    def __post_init__(self):
        _three("k1", self.k1)
        _three("c", self.c)
        nonnegative("lam", self.lam)
        nonnegative("k_s", self.k_s)
        nonnegative("alpha", self.alpha)
        positive("epsilon", self.epsilon)


@dataclass(frozen=True)
class SlidingModeParams:
    """Controller configuration; ``mass`` and ``gravity`` of the airframe.

    The defaults are the thesis's AR.Drone loop (Table 4.1, the sliding
    mode of 4.5.1 holding z itself); the outdoor quadrotor flies
    `uavlab.blocks.vehicles.outdoor_sliding_mode` (k2 = 3, ``vertical =
    "external"``), which says why.

    law: ``twisting`` (4.4)-(4.7) or ``super_twisting`` (4.5.1, 7.3).
    vertical: who holds the altitude. ``sliding_mode``: this controller
        (the z channel like x and y). ``external``: an on-board altitude
        loop (the outdoor platform's embedded PD, ch. 2.1.1); the z channel
        then gives u_z = m (g + zdd_d) and its integrators stay at zero
        instead of winding up.
    """

    law: Literal["twisting", "super_twisting"] = "twisting"
    vertical: Literal["sliding_mode", "external"] = "sliding_mode"
    twisting: TwistingGains = field(default_factory=TwistingGains)
    super_twisting: SuperTwistingGains = field(
        default_factory=SuperTwistingGains
    )
    rate_hz: float = 100.0  # control loop, ch. 2
    mass: float = 1.38  # outdoor quadrotor, ch. 2.1.1
    gravity: float = 9.81
    yaw_d: float = 0.0  # the constant psi_d of (4.20)
    max_tilt: float = 0.5  # clamp on phi_d, theta_d [rad]
    max_thrust_to_weight: float = 2.0
    integral_limit: float = 5.0  # anti-windup on int(e) [m s]
    ardrone_vz_time_constant: float = 0.25  # AR.Drone vertical loop [s]
    yaw_rate_gain: float = 1.0  # psidot_d = -gain (psi - psi_d) [1/s]

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        positive("mass", self.mass)
        positive("gravity", self.gravity)
        require(0 < self.max_tilt < math.pi / 2, "max_tilt",
                "must be in (0, pi/2) rad")
        positive("max_thrust_to_weight", self.max_thrust_to_weight)
        positive("integral_limit", self.integral_limit)
        positive("ardrone_vz_time_constant", self.ardrone_vz_time_constant)
        nonnegative("yaw_rate_gain", self.yaw_rate_gain)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


def sat_sign(s: float, epsilon: float) -> float:
    """High-gain saturation replacing sgn, (4.28): sat(s / epsilon)."""
    v = s / epsilon
    return 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)


def twisting_control(e, e_dot, e_int, acc_d, gains: TwistingGains,
                     mass: float, gravity: float):
    """Virtual control u = (T R e3)_d of (4.6) with (4.28); plain floats.

    ``e``, ``e_dot``: position and velocity error xi - xi_d (3 each);
    ``e_int``: int(e) dt; ``acc_d``: reference acceleration. Returns a list.
    """
    r1, r2, eps = gains.r1, gains.r2, gains.epsilon
    u = [0.0, 0.0, 0.0]
    for i, k1, k2 in zip(range(3), gains.k1, gains.k2):
        sigma = e[i] + k1 * e_int[i]  # (4.4)
        sigma_dot = e_dot[i] + k1 * e[i]
        a = (acc_d[i] - k1 * e_dot[i]
             - r1 * sat_sign(sigma, eps)
             - r2 * sat_sign(sigma_dot, eps)
             - k2 * sigma_dot)
        u[i] = mass * (a + (gravity if i == 2 else 0.0))
    return u


def super_twisting_control(e, e_dot, e_int, v, acc_d,
                           gains: SuperTwistingGains, mass: float,
                           gravity: float):
    """Super-twisting virtual control and the derivative of its integral v.

    Returns ``(u, v_dot)`` (lists of 3).
    """
    u = [0.0, 0.0, 0.0]
    v_dot = [0.0, 0.0, 0.0]
    for i in range(3):
        k1, c = gains.k1[i], gains.c[i]
        sigma = e[i] + k1 * e_int[i]
        sigma_dot = e_dot[i] + k1 * e[i]
        s = sigma_dot + c * sigma
        sg = sat_sign(s, gains.epsilon)
        a = (acc_d[i] - k1 * e_dot[i] - c * sigma_dot
             - gains.lam * math.sqrt(abs(s)) * sg - gains.k_s * s + v[i])
        u[i] = mass * (a + (gravity if i == 2 else 0.0))
        v_dot[i] = -gains.alpha * sg
    return u, v_dot


def desired_attitude(u, psi_d: float, max_tilt: float, max_thrust: float):
    """(T_d, phi_d, theta_d) from u = (T R e3)_d, (4.18)-(4.21).

    R_d e3 = u / T_d with T_d = ||u||; the arcsin arguments are clipped to
    [-1, 1] and the angles to +-max_tilt; T_d is clipped to [0, max_thrust].
    """
    ux, uy, uz = u
    t_d = math.sqrt(ux * ux + uy * uy + uz * uz)
    if t_d < 1e-9:
        return 0.0, 0.0, 0.0
    rx, ry = ux / t_d, uy / t_d
    sp, cp = math.sin(psi_d), math.cos(psi_d)
    phi = math.asin(max(-1.0, min(1.0, rx * sp - ry * cp)))  # (4.20)
    arg = (rx * cp + ry * sp) / max(math.cos(phi), 1e-9)
    theta = math.asin(max(-1.0, min(1.0, arg)))  # (4.21)
    if uz <= 0.0:  # asked to push down: level and cut the thrust
        return 0.0, 0.0, 0.0
    phi = max(-max_tilt, min(max_tilt, phi))
    theta = max(-max_tilt, min(max_tilt, theta))
    return min(t_d, max_thrust), phi, theta


class SlidingModeController(LeafSystem):
    """Trajectory tracking by 2-sliding modes, (4.4)-(4.21), at 100 Hz.

    .. pydrake_system::
        name: SlidingModeController
        input_ports:
        - estimated_state
        - reference
        - angle_offset (optional)
        - yaw_reference (optional)
        output_ports:
        - attitude_command
        - attitude_setpoint
        - ardrone_command
        - virtual_control

    ``estimated_state``: the 12-state (truth or an estimate); ``reference``:
    (9) position, velocity, acceleration; ``angle_offset`` (2): added to
    (phi_d, theta_d) after extraction, e.g. the repulsive force of (4.24);
    ``yaw_reference`` (2): (psi_d, psi_d_dot) replacing the constant
    ``yaw_d`` (e.g. `uavlab.systems.references.heading.TravelHeading`): then
    psidot_d = psi_d_dot - k (psi - psi_d) and the angles are extracted
    (4.20)-(4.21) at the estimated yaw psi (the AR.Drone's phi_d, theta_d
    are body-frame tilts: with a moving psi_d the body lags it); unconnected,
    the constant ``yaw_d`` is used in both, as in the thesis.
    ``attitude_setpoint`` = (phi_d, theta_d, psi_d [rad], z_d [m],
    zdot_d [m/s]) with z_d, zdot_d the reference's: the embedded PD's
    ``setpoint`` (`AttitudeAltitudeController`);
    ``attitude_command`` = (T_d [N], phi_d, theta_d, psi_d);
    ``ardrone_command`` = (phi_d, theta_d, zdot_d, psidot_d) with
    zdot_d = zdot + tau_vz (u_z / m - g) (the AR.Drone's vertical-speed loop
    then yields the vertical acceleration u_z / m - g) and
    psidot_d = -k (psi - psi_d); ``virtual_control`` = u (3) [N].
    State: int(e) (3), the super-twisting integral v (3), the outputs.
    A tick runs the native kernel ``sliding_mode_kernel.c`` (the
    operations of `sliding_mode_step`, which is the fallback without a C
    compiler: the same bits).
    """

    def __init__(self, params: SlidingModeParams = SlidingModeParams()):
        super().__init__()
        self.params = params
        p = params
        self.dt = p.period
        self.max_thrust = p.max_thrust_to_weight * p.mass * p.gravity
        self._x = self.DeclareVectorInputPort("estimated_state", 12)
        self._ref = self.DeclareVectorInputPort("reference", 9)
        self._offset = self.DeclareVectorInputPort("angle_offset", 2)
        self._yaw_ref = self.DeclareVectorInputPort("yaw_reference", 2)
        # int(e) (3) and the super-twisting integral v (3)
        self._int = self.DeclareDiscreteState(6)
        hover = [p.mass * p.gravity, 0.0, 0.0, p.yaw_d]
        self._att = self.DeclareDiscreteState(np.array(hover))
        self._setpoint = self.DeclareDiscreteState(
            np.array([0.0, 0.0, p.yaw_d, 0.0, 0.0]))
        self._ardrone = self.DeclareDiscreteState(4)
        self._u = self.DeclareDiscreteState(np.array([0, 0, hover[0]]))
        self.DeclareStateOutputPort("attitude_command", self._att)
        self.DeclareStateOutputPort("attitude_setpoint", self._setpoint)
        self.DeclareStateOutputPort("ardrone_command", self._ardrone)
        self.DeclareStateOutputPort("virtual_control", self._u)
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._update)
        # the kernel's buffers: estimate, reference, int(e) and v, the
        # optional inputs (yaw_reference, angle_offset), parameters, out
        self._xb, self._rb, self._ib = np.zeros(12), np.zeros(9), np.zeros(6)
        self._opt, self._out = np.zeros(4), np.zeros(22)
        self._p, self._p_of = kernel_params(p, self.max_thrust), p
        self._groups = (self._int, self._att, self._setpoint, self._ardrone,
                        self._u)
        lib = native.load(KERNEL)
        self._native = None if lib is None else native.bind(
            lib, "smc_step", [self._xb, self._rb, self._ib, self._opt,
                              self._p, self._out],
            [ctypes.c_int], restype=ctypes.c_int)
        # the five groups from their views of the kernel's output, in one
        # Drake call
        self._writer = None if lib is None else native.GroupWriter(
            self, [self._out[part] for part in _PARTS])

    def integral(self, context) -> np.ndarray:
        """int(e) dt (3) held in ``context``."""
        return context.get_discrete_state(self._int).value()[0:3]

    def _update(self, context, discrete_state):
        x, r, opt = self._xb, self._rb, self._opt
        x[:] = self._x.Eval(context)
        r[:] = self._ref.Eval(context)
        flags = 0
        if self._yaw_ref.HasValue(context):
            opt[0:2] = self._yaw_ref.Eval(context)
            flags = 1
        if self._offset.HasValue(context):
            opt[2:4] = self._offset.Eval(context)
            flags |= 2
        # (the update's buffer holds the context's state: one call)
        self._ib[:] = discrete_state.value(self._int)
        if self._native is not None:
            if self.params is not self._p_of:  # replaced (live tuning)
                self._p[:] = kernel_params(self.params, self.max_thrust)
                self._p_of = self.params
            if not self._native(flags):
                return  # NaN feedback: hold the last command
            self._writer.write(discrete_state)
            return
        else:
            out = sliding_mode_step(
                x.tolist(), r.tolist(), self._ib.tolist(),
                opt[0:2].tolist() if flags & 1 else None,
                opt[2:4].tolist() if flags & 2 else None,
                self.params, self.max_thrust)
            if out is None:
                return
            out = np.array(out)
        # the five state groups from one array; set_value copies its views
        for index, part in zip(self._groups, _PARTS):
            discrete_state.set_value(index, out[part])


# the 22 numbers of a tick by state group: int(e) and v, attitude_command,
# attitude_setpoint, ardrone_command, virtual_control
_PARTS = (slice(0, 6), slice(6, 10), slice(10, 15), slice(15, 19),
          slice(19, 22))


def kernel_params(p: SlidingModeParams, max_thrust: float) -> np.ndarray:
    """The native kernel's parameters ``p`` (sliding_mode_kernel.c)."""
    tw, st = p.twisting, p.super_twisting
    return np.array([
        0.0 if p.law == "twisting" else 1.0,
        1.0 if p.vertical == "external" else 0.0,
        p.mass, p.gravity, p.period, p.integral_limit, p.max_tilt,
        max_thrust, p.yaw_d, p.ardrone_vz_time_constant, p.yaw_rate_gain,
        *tw.k1, *tw.k2, tw.r1, tw.r2, tw.epsilon,
        *st.k1, *st.c, st.lam, st.alpha, st.k_s, st.epsilon], dtype=float)


def sliding_mode_step(x, ref, internal, yaw_ref, offset,
                      p: SlidingModeParams, max_thrust: float):
    """One controller tick on plain floats (the kernel's reference).

    ``x`` (12) the estimate, ``ref`` (9), ``internal`` (6): int(e) and the
    super-twisting v; ``yaw_ref`` (psi_d, psi_d_dot) and ``offset`` (2)
    or None when unconnected. Returns the 22 numbers [int(e), v,
    attitude_command (4), attitude_setpoint (5), ardrone_command (4),
    virtual_control (3)], or None on NaN feedback (hold the command).
    """
    e = [x[X] - ref[REF_X], x[Y] - ref[REF_Y], x[Z] - ref[REF_Z]]
    e_dot = [x[VX] - ref[REF_VX], x[VY] - ref[REF_VY], x[VZ] - ref[REF_VZ]]
    if not math.isfinite(sum(e) + sum(e_dot)):
        return None
    if p.vertical == "external":
        e[2] = e_dot[2] = 0.0
    acc_d = ref[REF_ACCELERATION]
    e_int, v = internal[0:3], internal[3:6]
    dt = p.period
    if p.law == "twisting":
        u = twisting_control(e, e_dot, e_int, acc_d, p.twisting,
                             p.mass, p.gravity)
    else:
        u, v_dot = super_twisting_control(
            e, e_dot, e_int, v, acc_d, p.super_twisting, p.mass,
            p.gravity,
        )
        v = [v[0] + dt * v_dot[0], v[1] + dt * v_dot[1],
             v[2] + dt * v_dot[2]]
    lim = p.integral_limit
    e_int = [min(lim, max(-lim, e_int[i] + dt * e[i])) for i in range(3)]
    psi_d, psi_d_dot, psi_extract = p.yaw_d, 0.0, p.yaw_d
    if yaw_ref is not None:
        if math.isfinite(yaw_ref[0]) and math.isfinite(yaw_ref[1]):
            psi_d, psi_d_dot = float(yaw_ref[0]), float(yaw_ref[1])
            psi_extract = x[YAW] if math.isfinite(x[YAW]) else psi_d
    t_d, phi, theta = desired_attitude(u, psi_extract, p.max_tilt,
                                       max_thrust)
    if offset is not None:
        phi += float(offset[0])
        theta += float(offset[1])
    zdot_d = x[VZ] + p.ardrone_vz_time_constant * (
        u[2] / p.mass - p.gravity)
    psidot_d = psi_d_dot - p.yaw_rate_gain * math.remainder(
        x[YAW] - psi_d, 2 * math.pi)
    return [*e_int, *v, t_d, phi, theta, psi_d,
            phi, theta, psi_d, ref[REF_Z], ref[REF_VZ],
            phi, theta, zdot_d, psidot_d, *u]
