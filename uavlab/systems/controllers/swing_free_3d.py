"""Coupled 3D swing-free controller (beyond the thesis: its future work, 7.5).

Ch. 6 flies one vertical plane at a time because the planar law ignores the
coupling between them. This controller is designed on the 3D model itself:

* the 3D :func:`~uavlab.systems.plants.cable_payload.AddCablePayloadQuadrotor`
  MultibodyPlant (rigid body, Euler angles (1.5), universal-joint rod, point
  load) is linearised numerically about hover, all 16 states and the four
  inputs [T, tau_phi, tau_theta, tau_psi] at once, and discretised at the
  100 Hz control period;
* a discrete LQR on that model weighs the *absolute* swing (alpha, beta)
  alongside position, attitude and effort, so the optimal gain moves the
  drone to damp the load;
* the load is not measured: a steady-state Kalman observer on the same
  model reconstructs the rod's two joint angles and rates from the
  quadrotor's own 12-state and the applied inputs (the load pulls the drone,
  so the swing is observable from its motion), plus a constant thrust
  offset (an unknown weight: integral action on altitude). No swing sensor,
  as ch. 6;
* a nonlinear correction on the way out: the thrust is divided by
  cos(phi) cos(theta) so that tilting in both planes at once -- a diagonal
  path -- keeps the vertical force.

About hover the 3D linearisation splits into the two planes plus z and yaw
(the machine is symmetric; the linearisation is about psi = 0, which the
yaw channel holds), so what is coupled is the one optimisation over all
channels, the 3D estimator and the thrust compensation. On a diagonal square
the two planes move together; the comparison with the plane-at-a-time
IDA-PBC is the `payload-transport` scenario with ``square.diagonal=true``
(its ``swing_comparison.png``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from uavlab.systems.plants.cable_payload import (
    NUM_MBP_STATES,
    AddCablePayloadQuadrotor,
    CablePayloadParams,
)
from uavlab.systems.validation import require_positive

# Team 12-state -> MultibodyPlant order [x y z psi theta phi ...].
_TEAM_TO_MBP = np.array([0, 1, 2, 5, 4, 3, 6, 7, 8, 11, 10, 9])
# Measured MultibodyPlant states: the floating base's q and v.
_MEASURED = np.array([0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13])


@dataclass(frozen=True)
class SwingFree3dParams:
    """LQR weights (Bryson: 1 / acceptable excursion^2) and observer noise.

    position_scale [m], altitude_scale [m], swing_scale [rad], tilt_scale
        [rad], velocity_scale [m/s], rate_scale [rad/s], yaw_scale [rad]:
        acceptable excursions in the LQR cost.
    thrust_scale [N], torque_scale [N m]: acceptable input deviations.
    process_noise: observer process noise on the drone's accelerations
        (std, SI); swing_process_noise: on the rod's joint accelerations
        [rad/s^2] (the unknown the observer must learn quickly);
        thrust_offset_noise: random walk of the estimated thrust offset
        [N/s] (integral action on an unknown weight);
        measurement_noise: std on the measured 12-state (truth feedback:
        small; raise it for an estimator's output).
    period: 100 Hz, as the other laws [s].
    max_thrust_to_weight: thrust ceiling over the loaded weight.
    """

    position_scale: float = 0.3
    altitude_scale: float = 0.1
    swing_scale: float = 0.05
    tilt_scale: float = 0.3
    velocity_scale: float = 0.3
    rate_scale: float = 2.0
    yaw_scale: float = 0.2
    thrust_scale: float = 1.0
    torque_scale: float = 0.02
    process_noise: float = 0.05
    swing_process_noise: float = 0.5
    thrust_offset_noise: float = 2.0
    measurement_noise: float = 1e-4
    period: float = 0.01
    max_thrust_to_weight: float = 2.0

    def __post_init__(self):
        require_positive(self, ("position_scale", "altitude_scale",
                                "swing_scale", "tilt_scale", "velocity_scale",
                                "rate_scale", "yaw_scale", "thrust_scale",
                                "torque_scale", "process_noise",
                                "swing_process_noise", "thrust_offset_noise",
                                "measurement_noise", "period",
                                "max_thrust_to_weight"))


def linearize_hover(plant: CablePayloadParams):
    """Continuous (A, B) of the 3D MultibodyPlant + adapter about hover,
    states in MultibodyPlant order, inputs [T, tau_phi, tau_theta, tau_psi]."""
    builder = DiagramBuilder()
    h = AddCablePayloadQuadrotor(builder, plant, visuals=False)
    builder.ExportInput(h.thrust_torque_input, "thrust_torque")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    s0 = np.zeros(12)
    s0[2] = 1.0
    h.set_state(ctx, s0)
    u0 = np.array([plant.total_mass * plant.gravity, 0.0, 0.0, 0.0])
    # Central differences of the derivatives (the Python adapter has no
    # AutoDiff scalar type, so Drake's Linearize cannot be used).
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    port = diagram.get_input_port(0)

    def xdot(x, u):
        ctx.SetContinuousState(x)
        port.FixValue(ctx, u)
        return diagram.EvalTimeDerivatives(ctx).CopyToVector()

    eps = 1e-6
    n, m = x0.size, u0.size
    a = np.column_stack([(xdot(x0 + eps * e, u0) - xdot(x0 - eps * e, u0))
                         / (2 * eps) for e in np.eye(n)])
    b = np.column_stack([(xdot(x0, u0 + eps * e) - xdot(x0, u0 - eps * e))
                         / (2 * eps) for e in np.eye(m)])
    return a, b, u0


def discretize(a, b, h):
    """Zero-order-hold discretisation."""
    from scipy.linalg import expm
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a * h
    big[:n, n:] = b * h
    e = expm(big)
    return e[:n, :n], e[:n, n:]


def swing_rows():
    """Rows of the absolute swing in MultibodyPlant states, linearised:
    alpha = -(theta + u1), beta = phi + u0 (see ``rod_direction``)."""
    c = np.zeros((2, NUM_MBP_STATES))
    c[0, 4], c[0, 7] = -1.0, -1.0
    c[1, 5], c[1, 6] = 1.0, 1.0
    return c


@dataclass(frozen=True)
class SwingFree3dDesign:
    """The observer's discrete model (16 states + the thrust offset), the
    LQR gain K (on the 16 states) and the observer gain L."""

    a: np.ndarray
    b: np.ndarray
    u0: np.ndarray
    k: np.ndarray
    l: np.ndarray


def design_swing_free_3d(params: SwingFree3dParams,
                         plant: CablePayloadParams) -> SwingFree3dDesign:
    """LQR + steady-state Kalman observer on the 3D linearisation of
    ``plant`` (the load's mass and rod length known to the designer, as
    IDA-PBC's (M+m) g knows them). Always the rigid rod's model, also
    for a flexible cable (``plant.cable``): the design is unchanged."""
    from scipy.linalg import solve_discrete_are
    p = params
    a_c, b_c, u0 = linearize_hover(plant.rigid_model())
    a, b = discretize(a_c, b_c, p.period)
    n = NUM_MBP_STATES
    rows, weights = [], []

    def penalise(row, scale):
        rows.append(row)
        weights.append(1.0 / scale ** 2)

    eye = np.eye(n)
    penalise(eye[0], p.position_scale)
    penalise(eye[1], p.position_scale)
    penalise(eye[2], p.altitude_scale)
    penalise(eye[3], p.yaw_scale)
    penalise(eye[4], p.tilt_scale)
    penalise(eye[5], p.tilt_scale)
    for r in swing_rows():
        penalise(r, p.swing_scale)
    for i in (8, 9, 10):
        penalise(eye[i], p.velocity_scale)
    for i in (11, 12, 13):
        penalise(eye[i], p.rate_scale)
    c = np.array(rows)
    q = c.T @ np.diag(weights) @ c
    r = np.diag([1.0 / p.thrust_scale ** 2] + [1.0 / p.torque_scale ** 2] * 3)
    s = solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)
    # Observer on the model augmented with a constant thrust offset d [N]
    # (an unknown load weight, a thrust-model error): x+ = A x + B du +
    # B_T d, d+ = d. Process noise enters through the accelerations.
    no = n + 1
    a_o = np.zeros((no, no))
    a_o[:n, :n] = a
    a_o[:n, n] = b[:, 0]
    a_o[n, n] = 1.0
    cm = np.zeros((len(_MEASURED), no))
    cm[np.arange(len(_MEASURED)), _MEASURED] = 1.0
    w = np.eye(no) * 1e-12
    w[8:14, 8:14] += np.eye(6) * (p.process_noise * p.period) ** 2
    w[14:16, 14:16] += np.eye(2) * (p.swing_process_noise * p.period) ** 2
    w[n, n] += (p.thrust_offset_noise * p.period) ** 2
    v = np.eye(len(_MEASURED)) * p.measurement_noise ** 2
    sigma = solve_discrete_are(a_o.T, cm.T, w, v)
    # Current-estimate (filter) form: L = P C^T (C P C^T + V)^-1.
    l = sigma @ cm.T @ np.linalg.inv(cm @ sigma @ cm.T + v)
    b_o = np.vstack([b, np.zeros((1, b.shape[1]))])
    return SwingFree3dDesign(a_o, b_o, u0, k, l)


class SwingFree3dController(LeafSystem):
    """LQR on the 3D model with an observer of the unmeasured swing, 100 Hz.

    Discrete state: the 16-state estimate plus the thrust offset, and the
    held command (4).

    .. pydrake_system::
        name: SwingFree3dController
        input_ports:
        - state
        - reference
        output_ports:
        - thrust_torque
    """

    def __init__(self, params: SwingFree3dParams = SwingFree3dParams(),
                 plant: CablePayloadParams = CablePayloadParams()):
        super().__init__()
        self.params = params
        d = design_swing_free_3d(params, plant)
        self._a, self._b, self._k, self._l = d.a, d.b, d.k, d.l
        self._u0 = d.u0
        self._max_thrust = params.max_thrust_to_weight * d.u0[0]
        self._state = self.DeclareVectorInputPort("state", 12)
        self._reference = self.DeclareVectorInputPort("reference", 9)
        self._estimate_index = self.DeclareDiscreteState(NUM_MBP_STATES + 1)
        self._command_index = self.DeclareDiscreteState(BasicVector(d.u0))
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("thrust_torque", self._command_index)
        self.DeclareVectorOutputPort(
            "estimated_swing", 2, self._calc_swing,
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        s = self._state.Eval(context)
        r = self._reference.Eval(context)
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(r))):
            return
        y = s[_TEAM_TO_MBP]
        xhat = context.get_discrete_state(self._estimate_index).get_value()
        u_prev = context.get_discrete_state(self._command_index).get_value()
        if context.get_time() <= 0.0:  # first sample: start from the drone
            xhat = np.zeros(NUM_MBP_STATES + 1)
            xhat[_MEASURED] = y
            pred = xhat
        else:
            pred = self._a @ xhat + self._b @ (u_prev - self._u0)
        xhat = pred + self._l @ (y - pred[_MEASURED])
        err = xhat[:NUM_MBP_STATES].copy()
        err[0:3] -= r[0:3]
        err[3] = math.remainder(err[3], 2 * math.pi)
        du = -self._k @ err
        phi, theta = s[3], s[4]
        tilt = max(math.cos(phi) * math.cos(theta), 0.5)
        thrust = (self._u0[0] + du[0] - xhat[NUM_MBP_STATES]) / tilt
        thrust = min(max(thrust, 0.0), self._max_thrust)
        discrete_state.get_mutable_vector(self._estimate_index).SetFromVector(
            xhat)
        discrete_state.get_mutable_vector(self._command_index).SetFromVector(
            np.array([thrust, du[1], du[2], du[3]]))

    def _calc_swing(self, context, output):
        xhat = context.get_discrete_state(self._estimate_index).get_value()
        output.SetFromVector(swing_rows() @ xhat[:NUM_MBP_STATES])
