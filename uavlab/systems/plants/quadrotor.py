"""Newton-Euler quadrotor rigid body, (1.3)-(1.8).

State ``[x y z phi theta psi xd yd zd phid thetad psid]`` (world position,
roll-pitch-yaw with R = Rz(psi) Ry(theta) Rx(phi) (1.5), and their time
derivatives), the same order as ``pydrake.examples.QuadrotorPlant``.

The numerical core is plain-float (no numpy in the hot path) so that it can
be reused, without a Diagram, by the AR.Drone wrapper (``ardrone.py``); the
Drake systems run its native twin, ``quadrotor_kernels.c`` (the same
operations in the same order, `uavlab.systems.native`; the Python functions here
are the reference, and the fallback without a C compiler):

* :func:`quadrotor_derivatives` -- (1.3) translational and (1.4) rotational
  dynamics with the Euler-rate kinematics (1.6), plus an optional flat ground.
* :func:`rk4_step` -- one classical Runge-Kutta step of it, with the ground
  projection (no penetration).
* :func:`rotor_thrust` (1.7) and :func:`mix_rotor_forces` (1.8).

Ground model (``QuadrotorParams.ground``): a flat floor at z = 0. While the
body touches it (z <= 0 and not moving up) and the net vertical force points
down, the floor supplies the normal force (vertical acceleration clipped at 0),
stops skidding (horizontal velocity decays with ``ground_time_constant``) and
levels the airframe (roll/pitch/yaw rates and roll/pitch angles decay with the
same time constant, as landing gear sitting flat would). As soon as
T cos(phi) cos(theta) exceeds the weight the body lifts off, so a take-off from
the floor works. Inside the floor (z < 0, only possible between steps of a
continuous integrator) a stiff critically damped unilateral penalty pushes
it back to z = 0; :func:`rk4_step` turns the penalty off and projects onto
z >= 0 instead, so the discrete plant never penetrates. With the continuous
plant, touching down at 1 m/s penetrates about v / ground_penalty_frequency
~ 3 mm (measured in the tests) and the error-controlled integrator takes
small steps during the touchdown.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems import native
from uavlab.systems.validation import require, require_positive

KERNELS = Path(__file__).with_name("quadrotor_kernels.c")


@dataclass(frozen=True)
class QuadrotorParams:
    """Rigid-body parameters of the outdoor platform (ch. 2.1).

    mass: 1.38 kg including the 0.46 kg battery (ch. 2.1.1).
    inertia: not given by the thesis; estimated for the 61 cm x 61 cm
        MikroKopter QuadroKopter with its protection ring: four 65 g motors at
        0.225 m (2 x 0.065 x 0.225^2 = 6.6e-3 kg m^2 about a horizontal axis),
        a ~150 g carbon ring of radius 0.30 m (m r^2 / 2 = 6.8e-3) and arms
        plus the central stack (~3e-3): Ixx = Iyy ~ 0.016 kg m^2; about z the
        motors and ring count fully: Izz ~ 0.030 kg m^2.
    arm_length: l of (1.8), the moment arm of each rotor about the roll and
        pitch axes [m] (MikroKopter Quadro: 0.225 m motor-to-centre).
    k_m: rotor thrust coefficient of (1.7), f = k_m omega^2 [N s^2]
        (ROXXY BL 2827-35 with a 10x4.5 propeller: ~9 N at ~840 rad/s).
    b: reactive-torque-to-thrust ratio of (1.8), tau_psi = b sum(+-f_i) [m]
        (typical 10-inch propeller drag/lift ratio).
    gravity: g [m/s^2].
    ground: flat floor at z = 0 (see the module docstring).
    ground_time_constant: how fast skidding, rotation and tilt die out on the
        floor [s].
    ground_penalty_frequency: natural frequency of the critically damped
        penalty that pushes a penetrating body out [rad/s] (continuous plant).
    """

    mass: float = 1.38
    inertia: tuple[float, float, float] = (0.016, 0.016, 0.030)
    arm_length: float = 0.225
    k_m: float = 1.2e-5
    b: float = 0.016
    gravity: float = 9.81
    ground: bool = True
    ground_time_constant: float = 0.02
    ground_penalty_frequency: float = 300.0

    def __post_init__(self):
        require_positive(self, (
            "mass",
            "arm_length",
            "k_m",
            "b",
            "gravity",
            "ground_time_constant",
            "ground_penalty_frequency",
        ))
        require(
            len(self.inertia) == 3 and all(i > 0 for i in self.inertia),
            "inertia",
            "must be three positive moments (Ixx, Iyy, Izz), "
            f"got {self.inertia}",
        )

    @property
    def weight(self) -> float:
        return self.mass * self.gravity


def body_array(params: QuadrotorParams) -> np.ndarray:
    """The native kernels' body parameters ``p`` (quadrotor_kernels.c)."""
    ixx, iyy, izz = params.inertia
    return np.array([params.mass, ixx, iyy, izz, params.gravity,
                     1.0 if params.ground else 0.0,
                     params.ground_time_constant,
                     params.ground_penalty_frequency], dtype=float)


def rotor_thrust(omega: float, k_m: float) -> float:
    """Thrust of one rotor, f = k_m omega^2 (1.7)."""
    return k_m * omega * omega


def mix_rotor_forces(f, arm_length: float, b: float):
    """Total thrust and body torques from the four rotor forces, (1.8).

    Returns ``(T, tau_phi, tau_theta, tau_psi)``. Read literally, (1.8) places
    rotors 0 and 2 at +y, 1 and 3 at -y (roll), 1 and 2 at +x, 0 and 3 at -x
    (pitch: tau_theta = -sum x_i f_i), with the diagonal pair 0/1 spinning
    opposite to 2/3 (yaw reaction +-b f_i): an X configuration with moment
    arm l about each axis.
    """
    f0, f1, f2, f3 = f
    return (
        f0 + f1 + f2 + f3,
        arm_length * (f0 - f1 + f2 - f3),
        arm_length * (f0 - f1 - f2 + f3),
        b * (f0 + f1 - f2 - f3),
    )


def quadrotor_derivatives(
    state,
    thrust,
    torque,
    force_ext,
    torque_ext,
    params: QuadrotorParams,
    penalty: bool = True,
):
    """Time derivative of the 12-state, (1.3)-(1.6), as a list of floats.

    state: 12 floats; thrust: T [N] along body z; torque: (tau_phi,
    tau_theta, tau_psi) body [N m]; force_ext: world force [N] (wind);
    torque_ext: body torque [N m]. Plain floats; no allocation beyond the
    returned list. ``penalty`` enables the floor's penetration penalty
    (for error-controlled continuous integration; :func:`rk4_step` turns it
    off and projects instead, since the stiff penalty would make a fixed
    step unstable).
    """
    (_x, _y, z, phi, theta, psi, xd, yd, zd, phid, thetad, psid) = state
    m = params.mass
    ixx, iyy, izz = params.inertia
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)

    # (1.3): m xi_dd = T R e3 - m g e3 + F_ext, R e3 the third column of (1.5).
    t_m = thrust / m
    xdd = t_m * (cpsi * sth * cphi + spsi * sphi) + force_ext[0] / m
    ydd = t_m * (spsi * sth * cphi - cpsi * sphi) + force_ext[1] / m
    zdd = t_m * (cth * cphi) + force_ext[2] / m - params.gravity

    # (1.6): body rates from Euler rates.
    p = phid - sth * psid
    q = cphi * thetad + cth * sphi * psid
    r = -sphi * thetad + cth * cphi * psid
    # (1.4): J Omega_dot = -Omega x J Omega + Gamma (J diagonal).
    pd = (torque[0] + torque_ext[0] + (iyy - izz) * q * r) / ixx
    qd = (torque[1] + torque_ext[1] + (izz - ixx) * r * p) / iyy
    rd = (torque[2] + torque_ext[2] + (ixx - iyy) * p * q) / izz
    # Invert d/dt (1.6): Omega_dot = W Phi_dd + W_dot Phi_d.
    a = pd + cth * thetad * psid
    bq = (
        qd
        + sphi * phid * thetad
        + sth * sphi * thetad * psid
        - cth * cphi * phid * psid
    )
    cr = (
        rd
        + cphi * phid * thetad
        + sth * cphi * thetad * psid
        + cth * sphi * phid * psid
    )
    psidd = (sphi * bq + cphi * cr) / cth
    thetadd = cphi * bq - sphi * cr
    phidd = a + sth * psidd

    if params.ground and (z < 0.0 or (z == 0.0 and zd <= 0.0)):
        if zdd <= 0.0:
            # Resting on the floor: normal force, friction, levelling.
            zdd = 0.0
            k = 1.0 / params.ground_time_constant
            xdd = -k * xd
            ydd = -k * yd
            kk = k * k
            phidd = -kk * phi - 2.0 * k * phid
            thetadd = -kk * theta - 2.0 * k * thetad
            psidd = -k * psid
        if penalty and z < 0.0:
            w = params.ground_penalty_frequency
            zdd += max(0.0, -w * w * z - 2.0 * w * zd)
    return [
        xd,
        yd,
        zd,
        phid,
        thetad,
        psid,
        xdd,
        ydd,
        zdd,
        phidd,
        thetadd,
        psidd,
    ]


def rk4_step(
    state,
    thrust,
    torque,
    force_ext,
    torque_ext,
    params: QuadrotorParams,
    h: float,
):
    """One RK4 step of :func:`quadrotor_derivatives` with inputs held.

    With ``params.ground`` the result is projected onto z >= 0 (a body that
    would end below the floor is put on it with its downward speed removed).
    """
    f = quadrotor_derivatives
    k1 = f(state, thrust, torque, force_ext, torque_ext, params, False)
    h2 = 0.5 * h
    s2 = [s + h2 * d for s, d in zip(state, k1)]
    k2 = f(s2, thrust, torque, force_ext, torque_ext, params, False)
    s3 = [s + h2 * d for s, d in zip(state, k2)]
    k3 = f(s3, thrust, torque, force_ext, torque_ext, params, False)
    s4 = [s + h * d for s, d in zip(state, k3)]
    k4 = f(s4, thrust, torque, force_ext, torque_ext, params, False)
    h6 = h / 6.0
    out = [
        s + h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
        for s, d1, d2, d3, d4 in zip(state, k1, k2, k3, k4)
    ]
    if params.ground and out[2] < 0.0:
        out[2] = 0.0
        if out[8] < 0.0:
            out[8] = 0.0
    return out


class QuadrotorPlant(LeafSystem):
    """The Newton-Euler quadrotor (1.3)-(1.6) as a Drake system.

    ``time_step == 0``: continuous state, integrated by the simulator.
    ``time_step > 0``: discrete state advanced by :func:`rk4_step` every
    ``time_step`` seconds with the inputs sampled at the step start.
    Both run the native kernels (`KERNELS`; no allocation per call) or,
    without them, the Python reference; the state output port is the state
    itself (C++).

    .. pydrake_system::
        name: QuadrotorPlant
        input_ports:
        - thrust_torque (4: T [N], tau_phi, tau_theta, tau_psi [N m] body)
        - external_force (3, world [N]; optional, zero when unconnected)
        - external_torque (3, body [N m]; optional)
        output_ports:
        - state (12)
    """

    def __init__(
        self,
        params: QuadrotorParams = QuadrotorParams(),
        time_step: float = 0.0,
        initial_state=None,
    ):
        super().__init__()
        if time_step < 0:
            raise ValueError("QuadrotorPlant.time_step must be >= 0")
        self.params = params
        self.time_step = float(time_step)
        x0 = (
            np.zeros(12)
            if initial_state is None
            else np.asarray(initial_state, dtype=float)
        )
        if x0.shape != (12,):
            raise ValueError("QuadrotorPlant.initial_state must have 12 values")
        self._thrust_torque = self.DeclareVectorInputPort("thrust_torque", 4)
        self._force = self.DeclareVectorInputPort("external_force", 3)
        self._torque = self.DeclareVectorInputPort("external_torque", 3)
        # the kernels' argument buffers: state, thrust_torque, force,
        # torque, parameters, result
        self._x, self._tt = np.zeros(12), np.zeros(4)
        self._fe, self._te = np.zeros(3), np.zeros(3)
        self._p, self._out = body_array(params), np.zeros(12)
        buffers = [self._x, self._tt, self._fe, self._te, self._p, self._out]
        lib = native.load(KERNELS)
        self._native_rk4 = self._native_derivatives = None
        if lib is not None:
            self._native_rk4 = native.bind(lib, "rk4", buffers,
                                           [ctypes.c_double])
            self._native_derivatives = native.bind(
                lib, "derivatives", buffers, [ctypes.c_int])
        if self.time_step == 0.0:
            index = self.DeclareContinuousState(BasicVector(x0), 6, 6, 0)
        else:
            index = self.DeclareDiscreteState(x0)
            self.DeclarePeriodicDiscreteUpdateEvent(
                self.time_step, 0.0, self._discrete_update
            )
        self.DeclareStateOutputPort("state", index)  # C++, no callback

    def set_initial_state(self, context, x0):
        """Write a 12-state into ``context`` (continuous or discrete)."""
        if self.time_step == 0.0:
            context.SetContinuousState(np.asarray(x0, dtype=float))
        else:
            context.SetDiscreteState(np.asarray(x0, dtype=float))

    def _read_inputs(self, context):
        """The inputs into the kernels' buffers (unconnected: zero)."""
        self._tt[:] = self._thrust_torque.Eval(context)
        if self._force.HasValue(context):
            self._fe[:] = self._force.Eval(context)
        else:
            self._fe[:] = 0.0
        if self._torque.HasValue(context):
            self._te[:] = self._torque.Eval(context)
        else:
            self._te[:] = 0.0

    def _reference_args(self):
        tt = self._tt.tolist()
        return (self._x.tolist(), tt[0], tuple(tt[1:]), self._fe.tolist(),
                self._te.tolist(), self.params)

    def DoCalcTimeDerivatives(self, context, derivatives):
        self._x[:] = context.get_continuous_state_vector().CopyToVector()
        self._read_inputs(context)
        if self._native_derivatives is not None:
            self._native_derivatives(1)
        else:
            self._out[:] = quadrotor_derivatives(*self._reference_args())
        derivatives.get_mutable_vector().SetFromVector(self._out)

    def _discrete_update(self, context, discrete_state):
        # (the update's buffer holds the context's state: one call)
        self._x[:] = discrete_state.value(0)
        self._read_inputs(context)
        if self._native_rk4 is not None:
            self._native_rk4(self.time_step)
        else:
            self._out[:] = rk4_step(*self._reference_args(), self.time_step)
        discrete_state.set_value(self._out)


class RotorMixer(LeafSystem):
    """Rotor forces to total thrust and body torques, (1.8).

    .. pydrake_system::
        name: RotorMixer
        input_ports:
        - rotor_forces (4: f0..f3 [N])
        output_ports:
        - thrust_torque (4)
    """

    def __init__(self, params: QuadrotorParams = QuadrotorParams()):
        super().__init__()
        self.params = params
        self._rotor_forces = self.DeclareVectorInputPort("rotor_forces", 4)
        self.DeclareVectorOutputPort("thrust_torque", 4, self._calc)

    def _calc(self, context, output):
        f = self._rotor_forces.Eval(context).tolist()
        output.SetFromVector(
            mix_rotor_forces(f, self.params.arm_length, self.params.b)
        )
