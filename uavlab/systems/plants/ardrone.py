"""Parrot AR.Drone: rigid body (1.3)-(1.6) and its internal autopilot (2.2.1).

The AR.Drone's firmware closes roll, pitch, vertical-speed and yaw-rate loops
and takes ``u = [phi_d, theta_d, zdot_d, psidot_d]`` (ch. 2.2.1, 5.4) sent by
the ground station at 100 Hz. Here the commands are physical (rad, rad, m/s,
rad/s); the firmware's normalised [-1, 1] commands are these divided by the
limits below. One discrete Drake system samples the command every
``command_period`` (100 Hz) and, inside that one event, integrates the
autopilot and the rigid body (the shared core of
:mod:`uavlab.systems.plants.quadrotor`, RK4) over ``substeps`` physics steps, so it
costs one Python callback per 10 ms; that callback runs the native kernel
``quadrotor_kernels.c`` (`uavlab.systems.native`: the same arithmetic as
:class:`ArDroneModel`, the plain-float reference kept here and used when no
C compiler is available).

Autopilot model (the firmware is closed; a standard cascaded design tuned to
the drone's observed responses):

* roll/pitch: PD on the Euler angles,
  torque = I (w^2 (a_d - a) - 2 zeta w a_dot)
  with w = ``attitude_frequency``, zeta = ``attitude_damping``: a 2nd-order
  response reaching 90 % of a step in ~0.25 s with < 2 % overshoot;
* yaw rate: torque = Izz (psidot_d - psidot) / ``yaw_rate_time_constant``;
* vertical speed: T = m (g + (zdot_d - zdot) / ``vz_time_constant``) /
  (cos phi cos theta), clipped to [0, ``max_thrust_to_weight`` m g];
* ``altitude_max``: the climb command is limited to 2/s x (altitude_max - z),
  a soft ceiling (firmware ``control:altitude_max``).

On the floor (the quadrotor core's ground model) a zero or negative
``zdot_d`` keeps it landed; a positive one takes it off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.plants.quadrotor import (
    KERNELS,
    QuadrotorParams,
    body_array,
    rk4_step,
)
from uavlab.systems.state import (
    PITCH,
    PITCH_RATE,
    ROLL,
    ROLL_RATE,
    VZ,
    YAW_RATE,
    Z,
)
from uavlab.systems.validation import require, require_positive


@dataclass(frozen=True)
class ArDroneParams:
    """AR.Drone body, firmware limits and autopilot response.

    mass: 0.42 kg (ch. 2.2.1, indoor hull, 53 x 52 cm).
    inertia: estimated for the 0.42 kg, 53 x 52 cm airframe (motors at
        ~0.18 m from the centre, foam hull): Ixx ~ 2.2e-3, Iyy ~ 2.9e-3,
        Izz ~ 4.8e-3 kg m^2 (the hull is longer than wide).
    euler_angle_max: tilt limit for phi_d and theta_d [rad]; firmware
        ``control:euler_angle_max``, settable 0..0.52 rad (30 deg); 0.21 rad
        (12 deg) is the default the ardrone_autonomy ROS driver sends.
    control_vz_max: vertical-speed limit [m/s]; firmware
        ``control:control_vz_max`` (200..2000 mm/s), 0.7 m/s as the ROS
        driver's default.
    control_yaw: yaw-rate limit [rad/s]; firmware ``control:control_yaw``
        (0.7..6.11 rad/s = 40..350 deg/s), 1.75 rad/s (100 deg/s) default.
    altitude_max: ceiling [m]; firmware ``control:altitude_max``, 3 m
        default (up to 100 m on the AR.Drone 2.0).
    command_period: the 100 Hz command rate of ch. 2.2.1 [s].
    substeps: physics RK4 steps per command period (2: 200 Hz).
    attitude_frequency / attitude_damping: roll/pitch loop (see module doc).
    yaw_rate_time_constant, vz_time_constant: first-order loops [s].
    max_thrust_to_weight: motor saturation (thrust / weight).
    ground: the flat floor at z = 0 of the quadrotor core.
    """

    mass: float = 0.42
    inertia: tuple[float, float, float] = (2.2e-3, 2.9e-3, 4.8e-3)
    arm_length: float = 0.18
    gravity: float = 9.81
    euler_angle_max: float = 0.21
    control_vz_max: float = 0.7
    control_yaw: float = 1.75
    altitude_max: float = 3.0
    command_period: float = 0.01
    substeps: int = 2
    _BOUNDS = {"substeps": (1, 1000)}  # uavlab.config: upper bounds
    attitude_frequency: float = 12.0
    attitude_damping: float = 0.9
    yaw_rate_time_constant: float = 0.1
    vz_time_constant: float = 0.25
    max_thrust_to_weight: float = 2.0
    ground: bool = True

    def __post_init__(self):
        require_positive(self, (
            "mass",
            "gravity",
            "euler_angle_max",
            "control_vz_max",
            "control_yaw",
            "altitude_max",
            "command_period",
            "attitude_frequency",
            "attitude_damping",
            "yaw_rate_time_constant",
            "vz_time_constant",
            "arm_length",
        ))
        require(
            self.euler_angle_max <= 0.52,
            "euler_angle_max",
            "must be <= 0.52 rad (the firmware's 30 deg), got "
            f"{self.euler_angle_max}",
        )
        require(self.substeps >= 1, "substeps", "must be >= 1")
        require(
            len(self.inertia) == 3 and all(i > 0 for i in self.inertia),
            "inertia",
            "must be three positive moments (Ixx, Iyy, Izz)",
        )
        require(
            self.max_thrust_to_weight > 1, "max_thrust_to_weight", "must be > 1"
        )

    def body(self) -> QuadrotorParams:
        """The rigid body as quadrotor-core parameters."""
        return QuadrotorParams(
            mass=self.mass,
            inertia=self.inertia,
            arm_length=self.arm_length,
            gravity=self.gravity,
            ground=self.ground,
        )


def clip_command(command, params: ArDroneParams):
    """The firmware limits applied to ``[phi_d, theta_d, zdot_d, psidot_d]``.

    NaN entries are replaced by the safe value 0 (level, no climb, no turn).
    """
    a, vz, r = params.euler_angle_max, params.control_vz_max, params.control_yaw

    def clip(v, lim):
        if math.isnan(v):
            return 0.0
        return -lim if v < -lim else (lim if v > lim else v)

    return (
        clip(command[0], a),
        clip(command[1], a),
        clip(command[2], vz),
        clip(command[3], r),
    )


class ArDroneModel:
    """Plain-float AR.Drone: autopilot + rigid body, one command period.

    ``step(state, command, force_ext)`` returns the 12-state after
    ``params.command_period`` with the command held. Usable without Drake.
    """

    def __init__(self, params: ArDroneParams = ArDroneParams()):
        self.params = params
        self.body = params.body()
        self.h = params.command_period / params.substeps
        w, z = params.attitude_frequency, params.attitude_damping
        ixx, iyy, izz = params.inertia
        self._kp = (ixx * w * w, iyy * w * w)
        self._kd = (ixx * 2.0 * z * w, iyy * 2.0 * z * w)
        self._kr = izz / params.yaw_rate_time_constant
        self._kvz = 1.0 / params.vz_time_constant
        self._tmax = params.max_thrust_to_weight * params.mass * params.gravity

    def autopilot(self, state, command):
        """Thrust and body torques of the inner loops for a clipped command."""
        phi, theta = state[ROLL], state[PITCH]
        phi_d, theta_d, vz_d, r_d = command
        ceiling = 2.0 * (self.params.altitude_max - state[Z])
        if vz_d > ceiling:
            vz_d = ceiling
        tau_phi = self._kp[0] * (phi_d - phi) - self._kd[0] * state[ROLL_RATE]
        tau_theta = (self._kp[1] * (theta_d - theta)
                     - self._kd[1] * state[PITCH_RATE])
        tau_psi = self._kr * (r_d - state[YAW_RATE])
        tilt = math.cos(phi) * math.cos(theta)
        if tilt < 0.2:
            tilt = 0.2
        p = self.params
        thrust = p.mass * (p.gravity + self._kvz * (vz_d - state[VZ])) / tilt
        if thrust < 0.0:
            thrust = 0.0
        elif thrust > self._tmax:
            thrust = self._tmax
        return thrust, (tau_phi, tau_theta, tau_psi)

    def step(self, state, command, force_ext=(0.0, 0.0, 0.0)):
        """Advance ``state`` by one command period; returns a new list."""
        cmd = clip_command(command, self.params)
        body, h = self.body, self.h
        x = state
        for _ in range(self.params.substeps):
            thrust, torque = self.autopilot(x, cmd)
            x = rk4_step(x, thrust, torque, force_ext, (0.0, 0.0, 0.0), body, h)
        return x


def autopilot_array(model: ArDroneModel) -> np.ndarray:
    """The AR.Drone's limits, loop gains and step as the native kernels'
    ``a`` array (quadrotor_kernels.c), from the model's own precomputed
    gains (so the kernel multiplies the same numbers)."""
    p = model.params
    return np.array([
        p.euler_angle_max, p.control_vz_max, p.control_yaw, p.altitude_max,
        model._kp[0], model._kp[1], model._kd[0], model._kd[1], model._kr,
        model._kvz, model._tmax, p.mass, p.gravity, model.h, p.substeps,
    ], dtype=float)


class ArDrone(LeafSystem):
    """The AR.Drone with its internal autopilot, discrete at 100 Hz.

    .. pydrake_system::
        name: ArDrone
        input_ports:
        - command (4: phi_d, theta_d [rad], zdot_d [m/s], psidot_d [rad/s])
        - external_force (3, world [N]; optional, zero when unconnected)
        output_ports:
        - state (12)
        - thrust_torque (4: collective thrust [N], body torques [N m])

    ``thrust_torque`` is what the autopilot applies at the current state for
    the current (clipped) command: the input of a model-based estimator's
    prediction (3.13), as the embedded PD's output is outdoors.
    """

    def __init__(
        self, params: ArDroneParams = ArDroneParams(), initial_state=None
    ):
        super().__init__()
        self.params = params
        self.model = ArDroneModel(params)
        # the kernels' buffers: state, command, force, parameters, result
        self._x, self._u, self._fe = np.zeros(12), np.zeros(4), np.zeros(3)
        self._a = autopilot_array(self.model)
        self._p = body_array(self.model.body)
        self._out = np.zeros(12)
        # thrust_torque's own: an output evaluated inside the update (an
        # external force upstream) must not overwrite the step's inputs
        self._xt, self._ut, self._tt = np.zeros(12), np.zeros(4), np.zeros(4)
        lib = native.load(KERNELS)
        self._native_step = self._native_thrust_torque = None
        if lib is not None:
            self._native_step = native.bind(lib, "ardrone_step", [
                self._x, self._u, self._fe, self._a, self._p, self._out])
            self._native_thrust_torque = native.bind(
                lib, "ardrone_thrust_torque",
                [self._xt, self._ut, self._a, self._tt])
        x0 = (
            np.zeros(12)
            if initial_state is None
            else np.asarray(initial_state, dtype=float)
        )
        if x0.shape != (12,):
            raise ValueError("ArDrone.initial_state must have 12 values")
        self._command = self.DeclareVectorInputPort("command", 4)
        self._force = self.DeclareVectorInputPort("external_force", 3)
        index = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.command_period, 0.0, self._update
        )
        self.DeclareStateOutputPort("state", index)  # C++, no callback
        self.DeclareVectorOutputPort(
            "thrust_torque",
            4,
            self._calc_thrust_torque,
            prerequisites_of_calc={self.xd_ticket(), self._command.ticket()},
        )

    def set_initial_state(self, context, x0):
        context.SetDiscreteState(np.asarray(x0, dtype=float))

    def _read(self, context, x, u):
        """State and command into a kernel's buffers."""
        x[:] = context.get_discrete_state_vector().value()
        u[:] = self._command.Eval(context)

    def _update(self, context, discrete_state):
        # the state from the update's buffer (Drake fills it with the
        # context's state before the handler): one call, not two
        self._x[:] = discrete_state.value(0)
        self._u[:] = self._command.Eval(context)
        if self._force.HasValue(context):
            self._fe[:] = self._force.Eval(context)
        else:
            self._fe[:] = 0.0
        if self._native_step is not None:
            self._native_step()
        else:
            self._out[:] = self.model.step(
                self._x.tolist(), self._u.tolist(), self._fe.tolist())
        discrete_state.set_value(self._out)

    def _calc_thrust_torque(self, context, output):
        self._read(context, self._xt, self._ut)
        if self._native_thrust_torque is not None:
            self._native_thrust_torque()
        else:
            thrust, torque = self.model.autopilot(
                self._xt.tolist(), clip_command(self._ut.tolist(),
                                                self.params))
            self._tt[:] = (thrust, *torque)
        output.SetFromVector(self._tt)
