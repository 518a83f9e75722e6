"""The Novint Falcon haptic device (ch. 2.2.3): a 3-DOF handle with end stops.

The thesis gives the device's three translational degrees of freedom (delta
configuration), its touch workspace of about 10 x 10 x 10 cm, its force
limit of 8.9 N and a position resolution better than 400 dpi. The rest
(the end effector's apparent mass and friction, the 1 kHz servo loop) are
the usual figures for this class of device; they are parameters.

Device frame H: origin at the workspace centre, x_h pushed away from the
pilot (forward, toward the drone's nose), y_h to the pilot's left, z_h up:
the same axes as the drone's body frame, so "push forward, fly forward".

The handle is a point mass m with viscous friction b, driven by the motor
force (the commanded force saturated in norm at ``max_force``) and by the
hand's force::

    m dv/dt = sat(F_cmd) + F_hand - b v,     |p_i| <= w   (end stops)

integrated by semi-implicit Euler at the servo rate; an end stop is
inelastic: the handle stops at the wall of the workspace and keeps only the
velocity component pointing back inside. The encoders quantise the position
to ``0.0254 / dpi`` metres.

Encoder noise (``encoder_noise_counts``, off by default; the realistic
sensor profile turns it on): white noise of that many counts (1-sigma) is
added to the handle position before the quantiser, so a handle held near a
count's edge flickers by one count, as an incremental encoder's reading
does (edge jitter, a loose linkage). Novint publishes only the ">400 dpi"
resolution (thesis 2.2.3): the profile's 0.5 count is an assumption,
stated as such (it keeps the reading within about one count of the true
position). The noise of servo tick k is drawn from stream 1301 of ``seed``
(the run's seed by `uavlab.blocks.seeding`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.sensors.noise import CounterNoise
from uavlab.systems.validation import (
    ConfigError,
    require_nonnegative,
    require_positive,
)


@dataclass(frozen=True)
class FalconParams:
    """Novint Falcon figures; thesis values from ch. 2.2.3."""

    workspace: float = 0.10  # edge of the cubic touch workspace [m] (2.2.3)
    max_force: float = 8.9  # force saturation [N] (2.2.3)
    resolution_dpi: float = 400.0  # encoder resolution, ">400 dpi" (2.2.3)
    mass: float = 0.15  # apparent end-effector mass [kg] (assumed)
    damping: float = 0.5  # viscous friction of the linkage [N s/m] (assumed)
    servo_rate: float = 1000.0  # device servo loop [Hz] (Falcon: 1 kHz)
    initial_position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m]
    encoder_noise_counts: float = 0.0  # 1-sigma, before the quantiser
    seed: int = 13  # noise stream id (uavlab.blocks.seeding)

    def __post_init__(self):
        require_positive(self, ("workspace", "max_force", "resolution_dpi",
                                "mass", "servo_rate"), finite=True)
        require_nonnegative(self, ("damping", "encoder_noise_counts"),
                            finite=True)
        half = 0.5 * self.workspace
        for i, p in enumerate(self.initial_position):
            if not (math.isfinite(p) and abs(p) <= half):
                raise ConfigError(
                    f"initial_position[{i}]",
                    f"must lie inside the workspace, |p| <= {half} m")

    @property
    def half_width(self) -> float:
        """Distance from the workspace centre to an end stop [m]."""
        return 0.5 * self.workspace

    @property
    def resolution(self) -> float:
        """One encoder count [m]."""
        return 0.0254 / self.resolution_dpi


def saturate_force(force, max_force: float) -> list[float]:
    """The force the motors can produce: `force` scaled down to `max_force`
    in norm, direction kept."""
    fx, fy, fz = float(force[0]), float(force[1]), float(force[2])
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    if norm > max_force:
        s = max_force / norm
        return [fx * s, fy * s, fz * s]
    return [fx, fy, fz]


def quantize(position, resolution: float) -> list[float]:
    """The encoder reading of `position`: whole counts of `resolution`."""
    return [round(float(p) / resolution) * resolution for p in position]


class FalconDynamics:
    """The handle's mechanics, (p, v) -> next (p, v), plain floats."""

    def __init__(self, params: FalconParams = FalconParams()):
        self.params = params
        self._dt = 1.0 / params.servo_rate
        self._inv_m = 1.0 / params.mass
        self._b = params.damping
        self._w = params.half_width
        self._fmax = params.max_force

    @property
    def dt(self) -> float:
        return self._dt

    def step(self, p, v, force_command, hand_force):
        """One servo period: returns (p, v, applied motor force)."""
        f = saturate_force(force_command, self._fmax)
        dt, inv_m, b, w = self._dt, self._inv_m, self._b, self._w
        p_new, v_new = [0.0] * 3, [0.0] * 3
        for i in range(3):
            vi = v[i] + dt * inv_m * (f[i] + hand_force[i] - b * v[i])
            pi = p[i] + dt * vi
            if pi > w:  # inelastic end stop: keep only inward velocity
                pi, vi = w, min(vi, 0.0)
            elif pi < -w:
                pi, vi = -w, max(vi, 0.0)
            p_new[i], v_new[i] = pi, vi
        return p_new, v_new, f


class NovintFalcon(LeafSystem):
    """The haptic device at its servo rate.

    .. pydrake_system::
        name: NovintFalcon
        input_ports:
        - force_command
        - hand_force
        output_ports:
        - position
        - handle_state
        - force

    ``force_command`` (3, N, device frame): the force the controller asks
    for; ``hand_force`` (3, N): what the operator's hand pushes with.
    ``position`` (3, m): the encoder reading (quantised); ``handle_state``
    (6): the true handle position and velocity, which the hand holding it
    moves with; ``force`` (3, N): the motor force actually applied
    (saturated), i.e. the feedback force on the hand.
    """

    def __init__(self, params: FalconParams = FalconParams()):
        super().__init__()
        self._params = params
        self._dynamics = FalconDynamics(params)
        self._resolution = params.resolution
        self._noise = None
        if params.encoder_noise_counts > 0:
            self._noise = CounterNoise(params.seed, 1301, 3)
            self._noise_std = params.encoder_noise_counts * params.resolution
        self._force_command = self.DeclareVectorInputPort("force_command", 3)
        self._hand_force = self.DeclareVectorInputPort("hand_force", 3)
        x0 = np.zeros(9)
        x0[0:3] = params.initial_position
        # [p (3), v (3), applied force (3)]
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._dynamics.dt, 0.0, self._update)
        # the encoder noise of a servo tick depends on the time too
        self.DeclareVectorOutputPort(
            "position", 3, self._calc_position,
            prerequisites_of_calc={self.xd_ticket()} if self._noise is None
            else {self.xd_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort(
            "handle_state", 6, self._calc_handle_state,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "force", 3, self._calc_force,
            prerequisites_of_calc={self.xd_ticket()})

    @property
    def params(self) -> FalconParams:
        return self._params

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        command = self._force_command.Eval(context)
        hand = self._hand_force.Eval(context)
        if not (np.all(np.isfinite(command)) and np.all(np.isfinite(hand))):
            raise ValueError(
                "NovintFalcon: non-finite force input "
                f"(force_command={list(command)}, hand_force={list(hand)})")
        p, v, f = self._dynamics.step(x[0:3], x[3:6], command, hand)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.array(p + v + f))

    def _calc_position(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        p = x[0:3]
        if self._noise is not None:  # the servo tick's encoder noise
            k = round(context.get_time() * self._params.servo_rate)
            p = p + self._noise_std * self._noise.row(k)
        output.SetFromVector(quantize(p, self._resolution))

    def _calc_handle_state(self, context, output: BasicVector):
        output.SetFromVector(
            context.get_discrete_state(self._state).get_value()[0:6])

    def _calc_force(self, context, output: BasicVector):
        output.SetFromVector(
            context.get_discrete_state(self._state).get_value()[6:9])
