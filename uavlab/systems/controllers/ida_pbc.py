"""IDA-PBC swing-free transport law, ch. 6.2 (6.5)-(6.6).

The law regulates the drone to a set-point (x_D, z_D) using only the
quadrotor's own state -- no swing angle (the point of the method):

    f     = -k_b xd - k_d zd - k_e thetad + (M+m) g - K_pz (z - z_D)     (6.5)
    tau_t = -(k_a + k_c) xd - (k_b + k_e) zd - (k_c + k_f) thetad
            - K_px (x - x_D) - K_ptheta (theta - theta_D)               (6.6)

The thesis applies one such law per vertical plane, "one plane at a time":
the transverse plane (y, phi, beta) uses the same law with y for x and -phi
for theta (with R = Rz Ry Rx (1.5) a positive roll pushes towards -y, a
positive pitch towards +x; (6.1)'s sign is the opposite, see
:mod:`uavlab.systems.plants.cable_payload`). Both planes share the thrust's z terms;
each adds its own k_b, k_e cross terms. Yaw, which the thesis leaves to the
drone, is held by a PD.

Gains. The thesis gives none ([37] holds the derivation). In IDA-PBC the
proportional terms come from the shaped potential V_d (its minimum at the
target with zero swing) and the velocity terms from damping injection
through the shaped inertia; for the swing the only handle is how the drone's
own motion dissipates the load's energy. :func:`design_ida_pbc_gains` picks
them on the linearisation of the full model (6.1)-(6.4) *with* the load about
hover: it maximises the smallest damping ratio of all six closed-loop modes,
the two swing-dominated ones included, with the potential's stiffness ratio
K_px / K_ptheta (the tilt asked for per metre of error) fixed and every mode
decaying at least at ``min_decay``. The result places the attitude mode on
the pendulum's frequency, a tuned absorber for the unmeasured swing. At
hover the thrust does not couple into x, so k_b = k_e = 0 there; k_c only
splits the damping between the x and theta channels and is 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.plants.cable_payload import CablePayloadParams
from uavlab.systems.state import (
    PITCH,
    PITCH_RATE,
    REF_X,
    REF_Y,
    REF_Z,
    ROLL,
    ROLL_RATE,
    VX,
    VY,
    VZ,
    X,
    Y,
    YAW,
    YAW_RATE,
    Z,
)
from uavlab.systems.validation import require, require_positive


@dataclass(frozen=True)
class IdaPbcGains:
    """The nine constants of (6.5)-(6.6) for the longitudinal plane.

    Defaults: :func:`design_ida_pbc_gains` for the AR.Drone (I_theta =
    2.9e-3 kg m^2) with the 0.05 kg load on a 0.4 m rod, tilt_per_metre =
    0.2 rad/m, min_decay = 0.8 1/s (every mode damped at zeta >= 0.14);
    the altitude pair is a critically damped 2.5 rad/s loop on M + m.
    Units: on the torque (6.6) k_a, k_c [N s], k_f [N m s], K_px [N],
    K_ptheta [N m]; on the thrust (6.5) k_b, k_d [N s/m], k_e [N s],
    K_pz [N/m] (k_b, k_e also enter (6.6) through k_b + k_e on zd).
    """

    k_a: float = 0.05288
    k_b: float = 0.0
    k_c: float = 0.0
    k_d: float = 2.35
    k_e: float = 0.0
    k_f: float = 0.02277
    k_px: float = 0.03272
    k_pz: float = 2.9375
    k_ptheta: float = 0.16360

    def __post_init__(self):
        require_positive(self, ("k_a", "k_d", "k_f", "k_px", "k_pz",
                                "k_ptheta"))
        for name in ("k_b", "k_c", "k_e"):
            v = getattr(self, name)
            require(math.isfinite(v), name, f"must be finite, got {v}")


@dataclass(frozen=True)
class IdaPbcParams:
    """Controller parameters.

    gains: (6.5)-(6.6), longitudinal plane.
    total_mass: M + m of (6.5) [kg] (AR.Drone 0.42 + load 0.05).
    transverse_inertia_ratio: Ixx / Iyy; the transverse plane's torque gains
        are the longitudinal ones times this (the same closed loop about
        the roll axis's smaller inertia). AR.Drone 2.2e-3 / 2.9e-3.
    k_ppsi, k_dpsi: yaw hold PD on tau_psi [N m, N m s] (not in ch. 6).
    max_thrust: thrust ceiling [N] (twice the weight).
    max_position_error: |x - x_D|, |y - y_D| are clipped to this in (6.6)
        [m] (a saturated shaped potential: a far set-point asks for at
        most K_px/K_ptheta * this tilt, as the AR.Drone's tilt limit does
        for its own autopilot); inf: the law exactly as (6.6).
    period: control rate, 100 Hz (ch. 2.2.1) [s].
    gravity: g [m/s^2].
    """

    # inf allowed here (the law as (6.6)); uavlab.config rejects it elsewhere
    _ALLOW_INF = ("max_position_error",)

    gains: IdaPbcGains = field(default_factory=IdaPbcGains)
    total_mass: float = 0.47
    transverse_inertia_ratio: float = 2.2e-3 / 2.9e-3
    k_ppsi: float = 0.05
    k_dpsi: float = 0.02
    max_thrust: float = 2.0 * 0.47 * 9.81
    max_position_error: float = math.inf
    period: float = 0.01
    gravity: float = 9.81

    def __post_init__(self):
        require_positive(self, ("total_mass", "transverse_inertia_ratio",
                                "max_thrust", "max_position_error", "period",
                                "gravity"))


def plane_torque(position_error, velocity, vertical_velocity, angle, rate,
                 gains: IdaPbcGains, scale: float = 1.0) -> float:
    """tau of (6.6) in one plane (theta_D = 0), ``scale`` on every gain."""
    g = gains
    return -scale * ((g.k_a + g.k_c) * velocity
                     + (g.k_b + g.k_e) * vertical_velocity
                     + (g.k_c + g.k_f) * rate
                     + g.k_px * position_error
                     + g.k_ptheta * angle)


def ida_pbc_command(state, reference, params: IdaPbcParams):
    """``(f, tau_phi, tau_theta, tau_psi)`` from the 12-state and the
    9-reference (only its position, the set-point, is used): (6.5)-(6.6)
    in the longitudinal (x, theta) and transverse (y, -phi) planes."""
    g = params.gains
    x, y, z, phi, theta, psi = (state[X], state[Y], state[Z], state[ROLL],
                                state[PITCH], state[YAW])
    xd, yd, zd, phid, thetad, psid = (
        state[VX], state[VY], state[VZ], state[ROLL_RATE], state[PITCH_RATE],
        state[YAW_RATE])
    lim = params.max_position_error
    ex = min(max(x - reference[REF_X], -lim), lim)
    ey = min(max(y - reference[REF_Y], -lim), lim)
    tau_theta = plane_torque(ex, xd, zd, theta, thetad, g)
    tau_phi = -plane_torque(ey, yd, zd, -phi, -phid, g,
                            params.transverse_inertia_ratio)
    f = (params.total_mass * params.gravity - g.k_pz * (z - reference[REF_Z])
         - g.k_d * zd - g.k_b * (xd + yd) - g.k_e * (thetad - phid))
    f = min(max(f, 0.0), params.max_thrust)
    tau_psi = -params.k_ppsi * math.remainder(psi, 2 * math.pi) \
        - params.k_dpsi * psid
    return f, tau_phi, tau_theta, tau_psi


class SampledThrustTorqueController(LeafSystem):
    """A static law ``(state, reference) -> [T, tau_phi, tau_theta, tau_psi]``
    sampled at ``period`` and held (the 100 Hz ground-station loop).

    .. pydrake_system::
        name: SampledThrustTorqueController
        input_ports:
        - state
        - reference
        output_ports:
        - thrust_torque
    """

    def __init__(self, law, period: float, initial_command=(0, 0, 0, 0)):
        super().__init__()
        self._law = law
        self._state = self.DeclareVectorInputPort("state", 12)
        self._reference = self.DeclareVectorInputPort("reference", 9)
        index = self.DeclareDiscreteState(
            BasicVector(np.asarray(initial_command, float)))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("thrust_torque", index)

    def _update(self, context, discrete_state):
        s = self._state.Eval(context)
        r = self._reference.Eval(context)
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(r))):
            return  # hold the last command; a NaN must not poison it
        discrete_state.get_mutable_vector().SetFromVector(
            np.array(self._law(s, r)))


class IdaPbcController(SampledThrustTorqueController):
    """IDA-PBC (6.5)-(6.6), both planes, 100 Hz. Inputs: the quadrotor's
    ``"state"`` (12) and ``"reference"`` (9); no swing input."""

    def __init__(self, params: IdaPbcParams = IdaPbcParams()):
        self.params = params
        super().__init__(lambda s, r: ida_pbc_command(s, r, params),
                         params.period,
                         (params.total_mass * params.gravity, 0, 0, 0))


# --------------------------------------------------------------------------
# Gain design on the linearised planar model with the load
# --------------------------------------------------------------------------


def planar_closed_loop(torque_gains, plant: CablePayloadParams,
                       inertia: float | None = None) -> np.ndarray:
    """A of the linearised (6.1)-(6.4) about hover in closed loop with
    tau = -(c_x xd + K_px x + c_theta thetad + K_ptheta theta); state
    ``[x theta alpha xd thetad alphad]``. ``torque_gains`` = (c_x, K_px,
    c_theta, K_ptheta)."""
    c_x, k_px, c_t, k_pt = torque_gains
    big_m, m, l, g = (plant.quadrotor_mass, plant.payload_mass,
                      plant.rod_length, plant.gravity)
    mt = big_m + m
    i_t = plant.inertia[1] if inertia is None else inertia
    a = np.zeros((6, 6))
    a[0, 3] = a[1, 4] = a[2, 5] = 1.0
    # M xdd = Mt g theta + m g alpha ; l alphadd = -(g Mt / M)(theta + alpha)
    a[3, 1] = mt * g / big_m
    a[3, 2] = m * g / big_m
    a[5, 1] = a[5, 2] = -(g / l) * mt / big_m
    a[4, :] = np.array([-k_px, -k_pt, 0.0, -c_x, -c_t, 0.0]) / i_t
    return a


def damping_ratios(a: np.ndarray):
    """Eigenvalues of ``a`` and their damping ratios -Re/|.|."""
    ev = np.linalg.eigvals(a)
    return ev, -ev.real / np.maximum(np.abs(ev), 1e-12)


def design_ida_pbc_gains(plant: CablePayloadParams = CablePayloadParams(),
                         tilt_per_metre: float = 0.2,
                         min_decay: float = 0.8,
                         altitude_frequency: float = 2.5) -> IdaPbcGains:
    """Gains of (6.5)-(6.6) that damp every mode of the linearised loop
    with the load (module docstring)."""
    from scipy.optimize import minimize

    def unpack(p):
        c_x, c_t, k_pt = np.exp(p)
        return c_x, tilt_per_metre * k_pt, c_t, k_pt

    def cost(p):
        ev, zeta = damping_ratios(planar_closed_loop(unpack(p), plant))
        if np.max(ev.real) >= 0:
            return 10.0 + np.max(ev.real)
        return -np.min(zeta) + 20.0 * max(0.0, min_decay - np.min(-ev.real))

    i_t = plant.inertia[1]
    best = None
    for scale in (0.5, 1.0, 2.0, 4.0):  # deterministic multi-start
        p0 = np.log(np.array([18.0, 8.0, 56.0]) * i_t * scale)
        r = minimize(cost, p0, method="Nelder-Mead",
                     options=dict(maxiter=4000, xatol=1e-8, fatol=1e-12))
        if best is None or r.fun < best.fun:
            best = r
    c_x, k_px, c_t, k_pt = unpack(best.x)
    mt = plant.total_mass
    return IdaPbcGains(k_a=float(c_x), k_b=0.0, k_c=0.0,
                       k_d=float(2.0 * altitude_frequency * mt),
                       k_e=0.0, k_f=float(c_t), k_px=float(k_px),
                       k_pz=float(altitude_frequency ** 2 * mt),
                       k_ptheta=float(k_pt))
