"""The human operator of the haptic teleoperation (4.5.2).

The pilot holds the handle through the arm's impedance and flies the drone
toward goals of a scripted intent, as in the experiment of 4.5.2 (slow
approaches to the wall first, then a fast one meant to crash it).

Two layers, as in the usual models of a manual controller:

- Intent (voluntary, at ``rate`` Hz). The pilot sees the drone's position
  and velocity ``reaction_delay`` seconds late. The active `IntentSegment`
  gives a goal and a speed: the wanted velocity is
  ``v_d = sat_speed(position_gain (goal - p_seen))`` and the point where the
  pilot means to put the hand is ``feedforward v_d + velocity_gain (v_d -
  v_seen) + integral_gain * integral(v_d - v_seen)`` (the integral, clipped
  to ``reach``, is the pilot pushing harder and harder while the drone does
  not go where he wants), clipped to ``reach``, reached through a
  first-order neuromuscular lag.
- Arm impedance (physical, evaluated whenever the device steps): the hand
  pushes the handle toward that point through a spring and a damper,
  ``F_hand = K (p_hand_point - p) - B v``. The device's force moves the
  handle and so the hand: against a stiff enough feedback force the hand
  gives way, which is how the haptic feedback overrules the pilot. The
  pilot's largest deliberate push is K x reach (4 N by default), below
  the device's 8.9 N.

A human does not fly the same path twice (4.4-4.5.2: an operator in the
loop, seeing the drone late). Seeded from ``seed`` (a noise stream id,
`uavlab.blocks.seeding`), as pure functions of it (`pilot_variability`):

- the reaction delay, drawn once per run around ``reaction_delay`` with
  ``reaction_delay_std`` (clipped to +-50 %; visual reaction times of
  ~0.2 +- 0.03 s);
- the intent timing: each segment after the first starts
  ``intent_timing_std`` seconds early or late (the pilot decides when to
  go; the order is kept);
- physiological tremor on the hand point: one sinusoid per axis of
  amplitude ``tremor_amplitude``, frequency drawn in ``tremor_band_hz``
  (8-12 Hz) and a random phase.

``reaction_delay_std = intent_timing_std = tremor_amplitude = 0`` gives
the deterministic pilot of the thesis's script.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import ConfigError, require_nonnegative


@dataclass(frozen=True)
class IntentSegment:
    """From `start` on, fly the drone to `target` at up to `speed`."""

    start: float  # [s]
    target: tuple[float, float, float]  # goal for the drone, world [m]
    speed: float  # the pilot's wanted speed [m/s]

    def __post_init__(self):
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ConfigError("start", f"must be >= 0 s, got {self.start}")
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ConfigError("speed", f"must be > 0 m/s, got {self.speed}")
        if len(self.target) != 3 or not all(
                math.isfinite(v) for v in self.target):
            raise ConfigError("target", "must be 3 finite numbers [m]")


def _seg(start, x, speed, y=0.0, z=1.0) -> IntentSegment:
    return IntentSegment(start, (x, y, z), speed)


# 4.5.2: several attempts to crash into the wall (face at x = 2.5 m), slow
# ones first, the last fast; between them the pilot backs off to x = 0.5 m.
DEFAULT_INTENT = (
    _seg(0.0, 0.0, 0.5),  # hover at the start
    _seg(1.0, 3.5, 0.3),  # slow attempt, aiming 1 m past the wall
    _seg(7.0, 0.5, 0.6),
    _seg(9.0, 3.5, 0.4),  # slow attempt
    _seg(14.0, 0.5, 0.6),
    _seg(16.0, 3.5, 0.5),  # slow attempt
    _seg(20.0, 0.5, 0.6),
    _seg(22.0, 4.5, 1.2),  # the fast one, meant to crash
    _seg(26.0, 0.5, 0.6),
)


@dataclass(frozen=True)
class PilotParams:
    """The operator's arm and piloting; human-factors figures, assumed."""

    intent: tuple[IntentSegment, ...] = DEFAULT_INTENT
    arm_stiffness: float = 50.0  # grip + arm, per axis [N/m]
    arm_damping: float = 3.0  # [N s/m]
    reaction_delay: float = 0.2  # seeing the drone [s]
    neuromuscular_lag: float = 0.1  # hand point's time constant [s]
    rate: float = 100.0  # voluntary updates [Hz]
    position_gain: float = 1.0  # wanted velocity per metre of error [1/s]
    feedforward: tuple[float, float, float] = (0.005, 0.005, 0.14)  # [s]
    velocity_gain: tuple[float, float, float] = (0.02, 0.02, 0.03)  # [s]
    integral_gain: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [1]
    reach: float = 0.08  # farthest intended hand point, per axis [m]
    # seeded variability (module docstring); seed: its noise stream id
    reaction_delay_std: float = 0.03  # per-run spread of the delay [s]
    intent_timing_std: float = 0.3  # per-segment spread of its start [s]
    tremor_amplitude: float = 0.0005  # hand point tremor, per axis [m]
    tremor_band_hz: tuple[float, float] = (8.0, 12.0)  # its frequency
    seed: int = 10

    def __post_init__(self):
        if len(self.intent) == 0:
            raise ConfigError("intent", "needs at least one segment")
        starts = [s.start for s in self.intent]
        if any(b <= a for a, b in zip(starts, starts[1:])):
            raise ConfigError("intent",
                              "segment starts must increase strictly")
        require_nonnegative(self, ("arm_stiffness", "arm_damping",
                                   "reaction_delay", "neuromuscular_lag",
                                   "position_gain", "reach"), finite=True)
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ConfigError("rate", f"must be > 0 Hz, got {self.rate}")
        require_nonnegative(self, ("feedforward", "velocity_gain",
                                   "integral_gain"), finite=True, entries=True)
        require_nonnegative(self, ("reaction_delay_std", "intent_timing_std",
                                   "tremor_amplitude", "seed"), finite=True)
        lo, hi = (tuple(self.tremor_band_hz) + (0.0, 0.0))[:2]
        if not (len(self.tremor_band_hz) == 2 and math.isfinite(hi)
                and 0 < lo <= hi):
            raise ConfigError("tremor_band_hz",
                              "must be [low, high] Hz with 0 < low <= high")


@dataclass(frozen=True)
class PilotVariability:
    """One run's draws (`pilot_variability`)."""

    reaction_delay: float  # [s]
    starts: tuple[float, ...]  # each intent segment's start [s]
    tremor_frequency: tuple[float, float, float]  # [Hz]
    tremor_phase: tuple[float, float, float]  # [rad]


def pilot_variability(params: PilotParams) -> PilotVariability:
    """The run's reaction delay, segment starts and tremor, a pure function
    of ``params.seed`` (module docstring)."""
    rng = np.random.default_rng([int(params.seed), 1001])
    d0 = params.reaction_delay
    delay = float(np.clip(d0 + params.reaction_delay_std
                          * rng.standard_normal(), 0.5 * d0, 1.5 * d0))
    jitter = rng.standard_normal(len(params.intent))
    starts = []
    min_gap = 1.0 / params.rate
    for i, seg in enumerate(params.intent):
        t = seg.start if i == 0 else max(
            0.0, seg.start + params.intent_timing_std * float(jitter[i]))
        if starts:
            t = max(t, starts[-1] + min_gap)
        starts.append(t)
    lo, hi = params.tremor_band_hz
    freq = rng.uniform(lo, hi, 3)
    phase = rng.uniform(0.0, 2.0 * math.pi, 3)
    return PilotVariability(delay, tuple(starts),
                            tuple(float(f) for f in freq),
                            tuple(float(p) for p in phase))


def tremor(variability: PilotVariability, amplitude: float,
           t: float) -> list[float]:
    """The hand point's tremor at time `t` [m]."""
    if amplitude == 0.0:
        return [0.0, 0.0, 0.0]
    return [amplitude * math.sin(2.0 * math.pi * f * t + p)
            for f, p in zip(variability.tremor_frequency,
                            variability.tremor_phase)]


def active_segment(intent, t: float, starts=None) -> int:
    """Index of the segment in force at time `t` (the first before it
    starts); `starts` replaces the segments' own start times."""
    starts = [seg.start for seg in intent] if starts is None else starts
    k = 0
    for i, start in enumerate(starts):
        if start <= t + 1e-9:
            k = i
    return k


def _clip(u: float, limit: float) -> float:
    return -limit if u < -limit else (limit if u > limit else u)


def intended_hand_point(seen, segment: IntentSegment, integral,
                        params: PilotParams, dt: float):
    """The voluntary layer: drone seen [p (3), v (3)] and the pilot's
    integral of the velocity error (3) -> (hand point (3) [m], wanted
    velocity (3) [m/s], the integral after `dt`)."""
    kp, speed, reach = params.position_gain, segment.speed, params.reach
    ex = [segment.target[i] - seen[i] for i in range(3)]
    norm = math.sqrt(ex[0] ** 2 + ex[1] ** 2 + ex[2] ** 2)
    scale = kp if kp * norm <= speed else speed / norm
    v_d = [scale * e for e in ex]
    point, new_integral = [], []
    for i in range(3):
        error = v_d[i] - seen[3 + i]
        ki = params.integral_gain[i]
        push = _clip(integral[i] + ki * error * dt, reach)
        u = (params.feedforward[i] * v_d[i]
             + params.velocity_gain[i] * error + push)
        point.append(_clip(u, reach))
        new_integral.append(push)
    return point, v_d, new_integral


def arm_force(hand_point, handle_position, handle_velocity, stiffness: float,
              damping: float) -> list[float]:
    """The arm impedance: the hand's force on the handle [N]."""
    return [stiffness * (hand_point[i] - handle_position[i])
            - damping * handle_velocity[i] for i in range(3)]


class HumanOperator(LeafSystem):
    """A pilot flying the drone through the haptic handle.

    .. pydrake_system::
        name: HumanOperator
        input_ports:
        - drone_state
        - handle_state
        output_ports:
        - hand_force
        - intent

    ``drone_state`` (12): what the pilot watches (the drone's true state,
    seen with the reaction delay); ``handle_state`` (6): the handle's
    position and velocity (device frame). ``hand_force`` (3, N): the arm
    impedance's force on the handle (the tremor included); ``intent``
    (10): [segment index, goal (3), wanted velocity (3), intended hand
    point (3)], NaN before the pilot's first look at the drone.
    """

    def __init__(self, params: PilotParams = PilotParams()):
        super().__init__()
        self._params = params
        self._dt = 1.0 / params.rate
        self._var = pilot_variability(params)
        self._n = max(1, int(round(self._var.reaction_delay * params.rate)))
        self._alpha = (1.0 - math.exp(-self._dt / params.neuromuscular_lag)
                       if params.neuromuscular_lag > 0 else 1.0)
        self._K = params.arm_stiffness
        self._B = params.arm_damping
        self._drone = self.DeclareVectorInputPort("drone_state", 12)
        self._handle = self.DeclareVectorInputPort("handle_state", 6)
        # [ring buffer of n x (p, v) (6n), write index, started,
        #  segment, goal (3), wanted velocity (3), hand point (3),
        #  integral push (3)]
        self._buf_end = 6 * self._n
        self._state = self.DeclareDiscreteState(
            np.zeros(self._buf_end + 15))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "hand_force", 3, self._calc_hand_force,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket(),
                                   self._handle.ticket()})
        self.DeclareVectorOutputPort(
            "intent", 10, self._calc_intent,
            prerequisites_of_calc={self.xd_ticket()})

    @property
    def params(self) -> PilotParams:
        return self._params

    @property
    def variability(self) -> PilotVariability:
        return self._var

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value().copy()
        s = self._drone.Eval(context)
        now = [float(s[i]) for i in (0, 1, 2, 6, 7, 8)]
        if not all(math.isfinite(v) for v in now):
            raise ValueError(f"HumanOperator: non-finite drone_state {now}")
        e, n = self._buf_end, self._n
        if x[e + 1] < 0.5:  # first look: the past is the present
            x[0:e] = np.tile(now, n)
            x[e + 1] = 1.0
        k = int(x[e])
        seen = list(x[6 * k:6 * k + 6])  # the oldest sample: delay late
        x[6 * k:6 * k + 6] = now
        x[e] = (k + 1) % n
        seg_index = active_segment(self._params.intent, context.get_time(),
                                   self._var.starts)
        segment = self._params.intent[seg_index]
        if int(x[e + 2]) != seg_index:  # a new goal: start afresh
            x[e + 12:e + 15] = 0.0
        point, v_d, integral = intended_hand_point(
            seen, segment, x[e + 12:e + 15], self._params, self._dt)
        x[e + 12:e + 15] = integral
        old = x[e + 9:e + 12]
        a = self._alpha
        x[e + 2] = seg_index
        x[e + 3:e + 6] = segment.target
        x[e + 6:e + 9] = v_d
        x[e + 9:e + 12] = [old[i] + a * (point[i] - old[i]) for i in range(3)]
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_hand_force(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        h = self._handle.Eval(context)
        e = self._buf_end
        shake = tremor(self._var, self._params.tremor_amplitude,
                       context.get_time())
        point = [x[e + 9 + i] + shake[i] for i in range(3)]
        output.SetFromVector(arm_force(point, h[0:3], h[3:6], self._K,
                                       self._B))

    def _calc_intent(self, context, output: BasicVector):
        x = context.get_discrete_state(self._state).get_value()
        if x[self._buf_end + 1] < 0.5:  # not looked at the drone yet
            output.SetFromVector(np.full(10, np.nan))
            return
        output.SetFromVector(x[self._buf_end + 2:self._buf_end + 12])
