"""Quadrotor carrying a cable-suspended point payload, ch. 6 (6.1)-(6.4).

Two models of the same machine:

* :class:`CablePayloadPlanar` -- the Euler-Lagrange model (6.1)-(6.4) in one
  vertical plane: state ``[x z theta alpha xd zd thetad alphad]``, inputs
  ``"thrust"`` f (1) and ``"torque"`` tau_theta (1). The same model serves the
  transverse plane (y, z, -phi, beta).
* :func:`AddCablePayloadQuadrotor` -- the 3D machine as a Drake
  ``MultibodyPlant``: the quadrotor a floating body (six joints in the order
  of (1.5), so its coordinates are exactly ``x y z`` and ``psi theta phi``),
  a light rigid rod on a universal (two-degree-of-freedom) joint at the
  attachment point, a point payload at the rod's end, visual geometry for
  the replay, and :class:`CablePayloadAdapter` that applies the body thrust
  and torques and reports the team's 12-vector ``"state"`` plus the swing.

Sign conventions. The team's R = Rz(psi) Ry(theta) Rx(phi) (1.5) with body z
up makes a positive pitch push the drone towards +x (world force
f (sin theta, cos theta)). The thesis's (6.1) writes -f sin(theta): its pitch
is measured the other way round in its Fig. 6-3. Its (6.2) has f sin(theta) and
-alphad^2 cos(alpha), which do not follow from the Lagrangian of Fig. 6-3; the
derivation (payload at (x + l sin alpha, z - l cos alpha), alpha positive when
the payload swings towards +x) gives

    (M+m) xdd + m l (alphadd cos a - alphad^2 sin a) = f sin(theta)     (6.1)
    (M+m) zdd + m l (alphadd sin a + alphad^2 cos a) + (M+m) g
                                                   = f cos(theta)      (6.2)
    I_theta thetadd = tau_theta                                         (6.3)
    l alphadd + xdd cos a + zdd sin a + g sin a = 0                     (6.4)

which is what both models integrate.

Flexible cable (``cable="flexible"``, the thesis's future work 7.5): the rod
becomes a chain of ``links`` rigid links of length l / links, each hinged on
the previous one by a universal joint (two revolute joints, x of the parent
then y of the child, as the rod's own joint; twist about a link's axis is
not a degree of freedom) with viscous bending damping ``cable_damping``
(N m s / rad, on the joints between links; the attachment joint is
undamped as the rigid rod's). The total length and the total mass are the
rigid model's: the rod's mass is spread uniformly over the links and the
load sits at the last link's end. A massless chain (``rod_mass = 0``, the
default of (6.1)-(6.4)) would be singular and would hang as a straight
rod, so then ``cable_mass_fraction`` of the load's mass moves from the load
onto the links (M + m unchanged, so the hover thrust and the controllers'
(M+m) g are exact). ``links = 1`` is the rigid rod, the same model.
The controller interface is unchanged (the quadrotor's 12-state, thrust
and torques); ``"swing"`` is then the angle of the line quadrotor -> load
and ``"first_link_swing"`` that of the first link.

Swing angles are absolute (measured from
the downward vertical in the world x-z and y-z planes): alpha = atan2(d_x,
-d_z), beta = atan2(d_y, -d_z) with d the unit rod vector, quadrotor to load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
    UnitInertia,
    UniversalJoint,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.plants.ardrone import ArDroneParams
from uavlab.systems.validation import require, require_positive

_ARDRONE = ArDroneParams()

PLANAR_STATE_NAMES = ("x", "z", "theta", "alpha",
                      "xd", "zd", "thetad", "alphad")


@dataclass(frozen=True)
class CablePayloadParams:
    """The AR.Drone carrying a 0.05 kg load on a rigid rod (ch. 6.3).

    quadrotor_mass: M, the AR.Drone's 0.42 kg (ch. 2.2.1, ``ArDroneParams``).
    inertia: (Ixx, Iyy, Izz) [kg m^2], ``ArDroneParams``'s estimate
        (I_theta of (6.3) = Iyy).
    payload_mass: m, 0.05 kg (ch. 6.3).
    rod_length: l [m]; not in the thesis (Fig. 6-1 shows a rod of about the
        drone's half-size): 0.4 m, a 1.27 s pendulum period.
    rod_mass: mass of the rod, spread uniformly (0: massless, as (6.1)-(6.4)).
    attachment: the joint's position in the body frame [m]; (0, 0, 0) is the
        centre of gravity assumed by (6.1)-(6.4) (the real rod sat behind it,
        ch. 6.4).
    gravity: g [m/s^2].
    cable: "rigid" (the rod of (6.1)-(6.4)) or "flexible" (a chain of
        ``links`` rigid links with universal joints, see the module doc).
    links: number of links of the flexible cable (ignored when rigid).
    cable_damping: viscous bending damping of each joint between two links
        [N m s/rad]; None: ``8e-4 (2 / links)^3``, which gives the chain's
        fastest bending mode a damping ratio of 0.34-0.64 for 2 to 10
        links (a joint damper acts like stiffness-proportional damping: the
        fast modes are damped most) without adding faster, stiff poles
        (10 links: bending modes 7.8 ... 81 Hz, spectral radius 510 1/s
        either way; a uniform 2e-4 would put a 1.1e4 1/s pole there and
        choke an explicit integrator). The pendulum mode, which bends no
        joint, keeps the rigid rod's undamped 0.84 Hz swing.
    cable_mass_fraction: with ``rod_mass = 0`` and more than one link, the
        fraction of the load's mass carried by the links instead (0.1: 5 g
        of cord for the 50 g load), since massless links are singular.
    """

    quadrotor_mass: float = _ARDRONE.mass
    inertia: tuple[float, float, float] = _ARDRONE.inertia
    payload_mass: float = 0.05
    rod_length: float = 0.4
    rod_mass: float = 0.0
    attachment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity: float = 9.81
    cable: Literal["rigid", "flexible"] = "rigid"
    links: int = 5
    cable_damping: float | None = None
    cable_mass_fraction: float = 0.1

    def __post_init__(self):
        require_positive(self, ("quadrotor_mass", "payload_mass",
                                "rod_length", "gravity"))
        require(self.rod_mass >= 0, "rod_mass",
                f"must be >= 0, got {self.rod_mass}")
        require(self.cable in ("rigid", "flexible"), "cable",
                f"must be rigid|flexible, got {self.cable!r}")
        require(isinstance(self.links, int) and 1 <= self.links <= 50,
                "links", f"must be an integer in 1..50, got {self.links}")
        require(self.cable_damping is None or self.cable_damping >= 0,
                "cable_damping", "must be >= 0 N m s/rad (or None: auto)")
        require(0 < self.cable_mass_fraction < 1, "cable_mass_fraction",
                "must be in (0, 1)")
        require(len(self.inertia) == 3 and all(i > 0 for i in self.inertia),
                "inertia", "must be three positive moments (Ixx, Iyy, Izz)")
        require(len(self.attachment) == 3, "attachment",
                "must be a 3-vector in the body frame [m]")

    @property
    def total_mass(self) -> float:
        """M + m (+ rod): what the thrust carries at hover."""
        return self.quadrotor_mass + self.payload_mass + self.rod_mass

    @property
    def num_links(self) -> int:
        """Rigid bodies between the drone and the load's end (1: the rod)."""
        return 1 if self.cable == "rigid" else self.links

    @property
    def num_states(self) -> int:
        """The MultibodyPlant's state size: 12 + 4 per link."""
        return 12 + 4 * self.num_links

    def rigid_model(self) -> "CablePayloadParams":
        """The same machine with the rigid rod (what a controller designed
        on (6.1)-(6.4) assumes)."""
        return replace(self, cable="rigid")

    def bending_damping(self) -> float:
        """The joints' damping between links [N m s/rad] (see
        ``cable_damping``)."""
        if self.cable_damping is not None:
            return float(self.cable_damping)
        return 8e-4 * (2.0 / self.num_links) ** 3

    def link_masses(self) -> tuple[tuple[float, ...], float]:
        """(uniform mass of each link, point load at the last link's end)
        [kg]; they sum to payload_mass + rod_mass."""
        n = self.num_links
        if n > 1 and self.rod_mass == 0.0:
            cord = self.cable_mass_fraction * self.payload_mass
            return (cord / n,) * n, self.payload_mass - cord
        return (self.rod_mass / n,) * n, self.payload_mass


# --------------------------------------------------------------------------
# Planar model (6.1)-(6.4)
# --------------------------------------------------------------------------


def planar_derivatives(state, thrust, torque, params: CablePayloadParams,
                       inertia: float | None = None) -> np.ndarray:
    """Time derivative of ``[x z theta alpha xd zd thetad alphad]`` (6.1)-(6.4).

    The mass matrix of the Lagrangian of Fig. 6-3 is solved in closed form:
    eliminating alphadd with (6.4), the load's inertia acts on the drone only
    through the rod tension.
    """
    x, z, th, a, xd, zd, thd, ad = (float(s) for s in state)
    big_m = params.quadrotor_mass
    m = params.payload_mass
    l = params.rod_length
    g = params.gravity
    i_theta = params.inertia[1] if inertia is None else inertia
    sa, ca = math.sin(a), math.cos(a)
    fx = thrust * math.sin(th)
    fz = thrust * math.cos(th) - (big_m + m) * g
    # Generalised momentum equations: Mq qdd = rhs.
    # [Mt 0 mlc; 0 Mt mls; mlc mls ml^2] [xdd zdd add] = [rx rz ra]
    mt = big_m + m
    rx = fx + m * l * ad * ad * sa
    rz = fz - m * l * ad * ad * ca
    ra = -m * g * l * sa
    # Schur complement on alpha: (ml^2 - m^2 l^2 / Mt) add = ra - ml(c rx +
    # s rz)/Mt.
    add = (ra - m * l * (ca * rx + sa * rz) / mt) / (m * l * l * (1 - m / mt))
    xdd = (rx - m * l * ca * add) / mt
    zdd = (rz - m * l * sa * add) / mt
    thdd = torque / i_theta
    return np.array([xd, zd, thd, ad, xdd, zdd, thdd, add])


def planar_energy(state, params: CablePayloadParams,
                  inertia: float | None = None) -> float:
    """Total energy T + V of (6.1)-(6.4) (zero at rest at z = 0, alpha = 0)."""
    x, z, th, a, xd, zd, thd, ad = (float(s) for s in state)
    big_m, m, l, g = (params.quadrotor_mass, params.payload_mass,
                      params.rod_length, params.gravity)
    i_theta = params.inertia[1] if inertia is None else inertia
    vpx = xd + l * math.cos(a) * ad
    vpz = zd + l * math.sin(a) * ad
    kinetic = 0.5 * (big_m * (xd * xd + zd * zd) + i_theta * thd * thd
                     + m * (vpx * vpx + vpz * vpz))
    potential = big_m * g * z + m * g * (z - l * math.cos(a)) + m * g * l
    return kinetic + potential


class CablePayloadPlanar(LeafSystem):
    """The planar quadrotor-payload model (6.1)-(6.4), continuous time.

    .. pydrake_system::
        name: CablePayloadPlanar
        input_ports:
        - thrust
        - torque
        output_ports:
        - state
    """

    def __init__(self, params: CablePayloadParams = CablePayloadParams(),
                 initial_state=None, plane: str = "longitudinal"):
        """``plane``: "longitudinal" (x, theta, alpha; I_theta = Iyy) or
        "transverse" (y, -phi, beta; I = Ixx)."""
        super().__init__()
        if plane not in ("longitudinal", "transverse"):
            raise ValueError("plane must be 'longitudinal' or 'transverse'")
        self._params = params
        self._inertia = params.inertia[1 if plane == "longitudinal" else 0]
        self._thrust = self.DeclareVectorInputPort("thrust", 1)
        self._torque = self.DeclareVectorInputPort("torque", 1)
        x0 = np.zeros(8) if initial_state is None else np.asarray(
            initial_state, float)
        self.DeclareContinuousState(BasicVector(x0), 4, 4, 0)
        self.DeclareVectorOutputPort(
            "state", 8, self._copy_state,
            prerequisites_of_calc={self.xc_ticket()})

    def _copy_state(self, context, output):
        output.SetFromVector(
            context.get_continuous_state_vector().CopyToVector())

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        f = self._thrust.Eval(context)[0]
        tau = self._torque.Eval(context)[0]
        derivatives.get_mutable_vector().SetFromVector(
            planar_derivatives(x, f, tau, self._params, self._inertia))


# --------------------------------------------------------------------------
# 3D model: MultibodyPlant
# --------------------------------------------------------------------------

# MultibodyPlant coordinates, in joint order: [x y z psi theta phi u0 u1],
# u0 about the body x axis then u1 about the rotated y axis (UniversalJoint);
# a flexible cable appends (u0, u1) of each further link, positions then
# velocities: 12 + 4 * links states. NUM_MBP_STATES is the rigid rod's.
_EULER_CHAIN = (("x", "prismatic", (1.0, 0.0, 0.0)),
                ("y", "prismatic", (0.0, 1.0, 0.0)),
                ("z", "prismatic", (0.0, 0.0, 1.0)),
                ("yaw", "revolute", (0.0, 0.0, 1.0)),
                ("pitch", "revolute", (0.0, 1.0, 0.0)),
                ("roll", "revolute", (1.0, 0.0, 0.0)))
NUM_MBP_STATES = 16


def rod_direction(phi, theta, psi, u0, u1):
    """Unit rod vector d_W (drone to load) from the attitude (1.5) and the
    universal-joint angles: d = R_WB Rx(u0) Ry(u1) (0, 0, -1)."""
    # Body frame: Rx(u0) Ry(u1) (0,0,-1).
    bx = -math.sin(u1)
    by = math.sin(u0) * math.cos(u1)
    bz = -math.cos(u0) * math.cos(u1)
    return body_to_world(phi, theta, psi, bx, by, bz)


def body_to_world(phi, theta, psi, bx, by, bz):
    """R_WB (bx, by, bz) with R = Rz(psi) Ry(theta) Rx(phi) (1.5), floats."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # Rx(phi)
    y1 = cf * by - sf * bz
    z1 = sf * by + cf * bz
    # Ry(theta)
    x2 = ct * bx + st * z1
    z2 = -st * bx + ct * z1
    # Rz(psi)
    return (cp * x2 - sp * y1, sp * x2 + cp * y1, z2)


def swing_angles(dx, dy, dz):
    """Absolute swing (alpha, beta) of the rod vector d from the downward
    vertical, in the world x-z and y-z planes (alpha > 0 towards +x, beta > 0
    towards +y); meaningful while the load hangs below the drone."""
    return math.atan2(dx, -dz), math.atan2(dy, -dz)


def link_inertia(mass: float, length: float, tip_mass: float = 0.0
                 ) -> SpatialInertia:
    """A link hanging from its joint along -z: a uniform thin rod of
    ``mass`` and ``length`` plus a point mass ``tip_mass`` at its end."""
    total = mass + tip_mass
    com = np.array([0.0, 0.0, -(tip_mass * length + 0.5 * mass * length)
                    / total])
    i_perp = (tip_mass + mass / 3.0) * length * length
    return SpatialInertia(total, com, UnitInertia(i_perp / total,
                                                  i_perp / total, 0.0))


def payload_inertia(params: CablePayloadParams) -> SpatialInertia:
    """The rigid rod-plus-load body about the joint: a point mass m at
    (0, 0, -l) and, when ``rod_mass`` > 0, a uniform thin rod."""
    return link_inertia(params.rod_mass, params.rod_length,
                        params.payload_mass)


def chain_points(state, params: CablePayloadParams) -> np.ndarray:
    """World positions (links + 1, 3) of the attachment point, every joint
    between links and the load, from the MultibodyPlant state vector:
    R_k = R_WB Rx(u0_1) Ry(u1_1) ... Rx(u0_k) Ry(u1_k), each link along
    -z of its R_k."""
    s = np.asarray(state, float)
    n = params.num_links
    a = params.rod_length / n
    phi, theta, psi = s[5], s[4], s[3]
    r = _rz(psi) @ _ry(theta) @ _rx(phi)
    out = np.empty((n + 1, 3))
    out[0] = s[:3] + r @ np.asarray(params.attachment, float)
    for k in range(n):
        r = r @ _rx(s[6 + 2 * k]) @ _ry(s[7 + 2 * k])
        out[k + 1] = out[k] - a * r[:, 2]
    return out


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _swing_of(vector):
    d = np.asarray(vector, float)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    return swing_angles(*d)


class CablePayloadAdapter(LeafSystem):
    """Between the MultibodyPlant's coordinates and the team's contract.

    Thrust T along body z and body torques (1.3)-(1.4) become generalised
    forces on the six floating-base joints (virtual power: Q = E^T tau_B with
    omega_B = E(phi, theta) [phid thetad psid]); the plant's state
    (``params.num_states``: 16 for the rigid rod) becomes the quadrotor
    ``"state"`` (12, team order), the absolute ``"swing"`` (alpha, beta) of
    the line quadrotor's attachment -> load (the rod itself when rigid),
    ``"first_link_swing"`` (alpha, beta) of the first link (= ``"swing"``
    when rigid), the ``"payload_position"`` (3, world) and
    ``"cable_points"`` (3 (links + 1): attachment, joints, load).

    .. pydrake_system::
        name: CablePayloadAdapter
        input_ports:
        - plant_state
        - thrust_torque
        output_ports:
        - generalized_force
        - state
        - swing
        - first_link_swing
        - payload_position
        - cable_points
    """

    def __init__(self, params: CablePayloadParams = CablePayloadParams()):
        super().__init__()
        self._params = params
        n = params.num_links
        self._nq = 6 + 2 * n
        self._plant_state = self.DeclareVectorInputPort("plant_state",
                                                        params.num_states)
        self._thrust_torque = self.DeclareVectorInputPort("thrust_torque", 4)
        self.DeclareVectorOutputPort("generalized_force", self._nq,
                                     self._calc_generalized_force)
        self.DeclareVectorOutputPort("state", 12, self._calc_state)
        self.DeclareVectorOutputPort("swing", 2, self._calc_swing)
        self.DeclareVectorOutputPort("first_link_swing", 2,
                                     self._calc_first_link_swing)
        self.DeclareVectorOutputPort("payload_position", 3,
                                     self._calc_payload_position)
        self.DeclareVectorOutputPort("cable_points", 3 * (n + 1),
                                     self._calc_cable_points)
        nq = self._nq
        self._team = np.array([0, 1, 2, 5, 4, 3, nq, nq + 1, nq + 2, nq + 5,
                               nq + 4, nq + 3])

    def _calc_generalized_force(self, context, output):
        s = self._plant_state.Eval(context)
        thrust, tx, ty, tz = self._thrust_torque.Eval(context)
        psi, theta, phi = s[3], s[4], s[5]
        fx, fy, fz = body_to_world(phi, theta, psi, 0.0, 0.0, thrust)
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        q_psi = -st * tx + sf * ct * ty + cf * ct * tz
        q_theta = cf * ty - sf * tz
        q = np.zeros(self._nq)
        q[:6] = (fx, fy, fz, q_psi, q_theta, tx)
        output.SetFromVector(q)

    def _calc_state(self, context, output):
        s = self._plant_state.Eval(context)
        output.SetFromVector(s[self._team])

    def _points(self, context):
        return chain_points(self._plant_state.Eval(context), self._params)

    def _calc_swing(self, context, output):
        s = self._plant_state.Eval(context)
        if self._params.num_links == 1:
            d = rod_direction(s[5], s[4], s[3], s[6], s[7])
            output.SetFromVector(np.array(swing_angles(*d)))
            return
        pts = self._points(context)
        output.SetFromVector(np.array(_swing_of(pts[-1] - pts[0])))

    def _calc_first_link_swing(self, context, output):
        s = self._plant_state.Eval(context)
        d = rod_direction(s[5], s[4], s[3], s[6], s[7])
        output.SetFromVector(np.array(swing_angles(*d)))

    def _calc_payload_position(self, context, output):
        s = self._plant_state.Eval(context)
        if self._params.num_links == 1:  # the rigid rod, closed form
            phi, theta, psi = s[5], s[4], s[3]
            jx, jy, jz = body_to_world(phi, theta, psi,
                                       *self._params.attachment)
            dx, dy, dz = rod_direction(phi, theta, psi, s[6], s[7])
            l = self._params.rod_length
            output.SetFromVector(np.array([s[0] + jx + l * dx,
                                           s[1] + jy + l * dy,
                                           s[2] + jz + l * dz]))
            return
        output.SetFromVector(self._points(context)[-1])

    def _calc_cable_points(self, context, output):
        output.SetFromVector(self._points(context).reshape(-1))


@dataclass
class CablePayloadHandles:
    """What :func:`AddCablePayloadQuadrotor` added to the builder."""

    plant: object
    scene_graph: object
    adapter: CablePayloadAdapter
    params: CablePayloadParams

    @property
    def thrust_torque_input(self):
        return self.adapter.GetInputPort("thrust_torque")

    @property
    def state_output(self):
        return self.adapter.GetOutputPort("state")

    @property
    def swing_output(self):
        return self.adapter.GetOutputPort("swing")

    @property
    def first_link_swing_output(self):
        return self.adapter.GetOutputPort("first_link_swing")

    @property
    def payload_position_output(self):
        return self.adapter.GetOutputPort("payload_position")

    @property
    def cable_points_output(self):
        return self.adapter.GetOutputPort("cable_points")

    def set_state(self, root_context, quadrotor_state=None,
                  joint_angles=(0.0, 0.0), joint_rates=(0.0, 0.0)):
        """Set the plant from a team 12-vector and the universal-joint angles
        (u0 about body x, u1 about the rotated body y; 0 = rod along -z_B).
        For a flexible cable, 2 values set the first link (the others hang
        straight on it, zero rate) and 2 * links values set every joint."""
        s = np.zeros(12) if quadrotor_state is None else np.asarray(
            quadrotor_state, float)
        n2 = 2 * self.params.num_links
        angles = np.zeros(n2)
        rates = np.zeros(n2)
        ja, jr = np.ravel(joint_angles), np.ravel(joint_rates)
        angles[:ja.size], rates[:jr.size] = ja, jr
        q = np.concatenate([[s[0], s[1], s[2], s[5], s[4], s[3]], angles])
        v = np.concatenate([[s[6], s[7], s[8], s[11], s[10], s[9]], rates])
        ctx = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositions(ctx, q)
        self.plant.SetVelocities(ctx, v)


def AddCablePayloadQuadrotor(builder, params: CablePayloadParams =
                             CablePayloadParams(), time_step: float = 0.0,
                             visuals: bool = True) -> CablePayloadHandles:
    """Add the 3D quadrotor-rod-payload MultibodyPlant (+ SceneGraph) and its
    :class:`CablePayloadAdapter` to ``builder``; the plant's floating base is
    a chain of massless links x, y, z, yaw, pitch, roll (1.5), so joint
    coordinates are the team's position and Euler angles. The rod (or the
    flexible cable's chain of ``params.links`` links, see the module doc)
    hangs from the attachment point on universal joints."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_name("cable_payload_plant")
    plant.mutable_gravity_field().set_gravity_vector([0, 0, -params.gravity])
    links = [plant.AddRigidBody(f"link_{name}", SpatialInertia.Zero())
             for name, _, _ in _EULER_CHAIN[:-1]]
    quad = plant.AddRigidBody(
        "quadrotor", SpatialInertia.MakeFromCentralInertia(
            params.quadrotor_mass, np.zeros(3),
            RotationalInertia(*params.inertia)))
    parents = [plant.world_frame()] + [b.body_frame() for b in links]
    children = [b.body_frame() for b in links] + [quad.body_frame()]
    for (name, kind, axis), parent, child in zip(_EULER_CHAIN, parents,
                                                 children):
        joint_type = PrismaticJoint if kind == "prismatic" else RevoluteJoint
        plant.AddJoint(joint_type(name, parent, child, np.array(axis)))
    n = params.num_links
    a = params.rod_length / n
    masses, load_mass = params.link_masses()
    bodies = []
    for k in range(n):
        last = k == n - 1
        name = "payload" if last else f"cable_link{k}"
        bodies.append(plant.AddRigidBody(name, link_inertia(
            masses[k], a, load_mass if last else 0.0)))
    attach = plant.AddFrame(_fixed_frame("rod_attachment", quad,
                                         params.attachment))
    joints = [plant.AddJoint(UniversalJoint("rod_joint", attach,
                                            bodies[0].body_frame()))]
    for k in range(1, n):
        end = plant.AddFrame(_fixed_frame(f"cable_link{k - 1}_end",
                                          bodies[k - 1], (0.0, 0.0, -a)))
        joints.append(plant.AddJoint(UniversalJoint(
            f"cable_joint{k}", end, bodies[k].body_frame(),
            params.bending_damping())))
    if visuals:
        _register_visuals(plant, quad, bodies, params)
    plant.Finalize()
    for k, joint in enumerate(joints):  # the adapter's index arithmetic
        assert joint.position_start() == 6 + 2 * k
        assert joint.velocity_start() == 6 + 2 * k
    adapter = builder.AddSystem(CablePayloadAdapter(params))
    adapter.set_name("cable_payload_adapter")
    builder.Connect(plant.get_state_output_port(),
                    adapter.GetInputPort("plant_state"))
    builder.Connect(adapter.GetOutputPort("generalized_force"),
                    plant.get_applied_generalized_force_input_port())
    return CablePayloadHandles(plant, scene_graph, adapter, params)


def _fixed_frame(name, body, offset):

    return FixedOffsetFrame(name, body.body_frame(),
                            RigidTransform(np.asarray(offset, float)))


def _register_visuals(plant, quad, bodies, params):
    a = params.rod_length / len(bodies)
    plant.RegisterVisualGeometry(quad, RigidTransform(), Box(0.35, 0.35, 0.06),
                                 "airframe", np.array([0.2, 0.2, 0.25, 1.0]))
    for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        plant.RegisterVisualGeometry(
            quad, RigidTransform([0.17 * sx, 0.17 * sy, 0.04]),
            Cylinder(0.09, 0.01), f"rotor{k}", np.array([0.9, 0.5, 0.1, 0.7]))
    for k, body in enumerate(bodies):
        name = "rod" if len(bodies) == 1 else f"cable{k}"
        plant.RegisterVisualGeometry(
            body, RigidTransform(RotationMatrix(), [0, 0, -0.5 * a]),
            Cylinder(0.004, a), name, np.array([0.1, 0.1, 0.1, 1.0]))
    plant.RegisterVisualGeometry(
        bodies[-1], RigidTransform([0, 0, -a]), Sphere(0.03), "load",
        np.array([0.8, 0.1, 0.1, 1.0]))
