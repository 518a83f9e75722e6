"""Altitude sensors: ultrasonic range finder and barometer (section 2.1.1).

Ultrasonic (Maxbotix LV-EZ4): range 15.24-645 cm, resolution 2.54 cm, only
meaningful over mostly flat ground. Under the flat-ground assumption it reads
the slant range along the body -z axis to the plane z = 0,
r = z / (cos(phi) cos(theta)), plus noise, quantised to the resolution.
Outside the range (or tilted past ``max_tilt``) it reports ``valid = 0`` and
a NaN altitude. The estimators model this slant range, so ``altitude`` is
the raw range and the tilt compensation is theirs.

Barometer: altitude z plus a slow Gauss-Markov bias (weather, drift) and
white noise; always valid, any height.

Those are the default, thesis-faithful models, drawn bit for bit as before.
Errors as in flight (each off by default; ``uavlab.systems.sensors.profiles``
turns them on together):

- **Ultrasonic spikes** (``spike_prob`` per reading): the reading is a
  wrong echo (a propeller, a nearby object, a multiple echo), uniform over
  [min_range, max_range], quantised, and flagged valid -- the sensor cannot
  tell. The MaxBotix LV-EZ4 datasheet (LV-MaxSonar-EZ series, PN
  MB1040) gives 20 Hz readings, 1 in (2.54 cm) resolution, 6 in (15.24 cm)
  to 254 in (6.45 m), the EZ4 having the narrowest beam of the family
  (least clutter, most sensitive to the ground's orientation); it states
  no outlier rate: the profile's 1 % is an engineering figure for a sonar
  under propeller noise.
- **Ultrasonic multipath** (``multipath_prob`` per reading): the reading
  is the second echo, the ping's return off the ground, the airframe and
  the ground again -- twice the slant range, flagged valid (when within
  ``max_range``; beyond it the reading is lost). MaxBotix's application
  notes on the LV-MaxSonar ("multiple reflections" off the mounting and
  close parallel surfaces) describe it and give no rate: the profile's
  0.5 % is an assumption, stated as such.
- **Ultrasonic dropouts** over soft or slanted ground: a two-state
  (Gilbert) chain loses ``dropout_fraction`` of the readings in bursts of
  ``dropout_mean_length`` readings on average (grass, sand or snow absorb
  the 42 kHz ping); the lost fraction grows with the beam's incidence,
  ``f(tilt) = 1 - (1 - f0) (1 - slant_dropout_gain (tilt / max_tilt)^2)``,
  as a narrow beam's echo leaves the transducer when the ground is seen
  slanted. A lost reading is NaN with ``valid = 0`` (never a fake value).
- **Barometer drift** (``drift_rw_std`` [m/sqrt(s)]): a random walk added to
  the Gauss-Markov bias, var = sigma^2 t (weather: ~1 hPa/h in changing
  weather is ~8 m/h; 0.05 m/sqrt(s) is 3 m after an hour, 0.87 m after
  300 s). For scale: Bosch BMP280 relative accuracy +-0.12 hPa (+-1 m),
  temperature coefficient of offset 1.5 Pa/K (12.6 cm/K); TE MS5607 (the
  AR.Drone 2.0's pressure sensor) resolution 0.024 mbar at OSR 4096 (~20 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.sensors.noise import (
    CounterNoise,
    gauss_markov_coefficients,
    markov_dropout_probabilities,
    nonnegative,
    positive,
    random_walk_step_std,
)
from uavlab.systems.state import PITCH, ROLL, Z
from uavlab.systems.validation import require


@dataclass(frozen=True)
class UltrasonicParams:
    """Maxbotix LV-EZ4 (section 2.1.1)."""

    rate_hz: float = 20.0  # LV-EZ4 reading rate
    min_range: float = 0.1524  # 15.24 cm
    max_range: float = 6.45  # 645 cm
    resolution: float = 0.0254  # 2.54 cm
    noise_std: float = 0.02  # analog/ADC noise before quantisation [m]
    max_tilt: float = math.radians(40.0)  # beam loses the ground beyond
    seed: int = 5
    # realistic errors (module docstring); 0 keeps the thesis's model
    spike_prob: float = 0.0  # per reading: a wrong echo, flagged valid
    dropout_fraction: float = 0.0  # readings lost at level (soft ground)
    dropout_mean_length: float = 1.0  # mean burst of lost readings
    slant_dropout_gain: float = 0.0  # extra loss towards max_tilt, in [0, 1]
    multipath_prob: float = 0.0  # per reading: the second echo (2 r)

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        positive("min_range", self.min_range)
        require(self.max_range > self.min_range, "max_range",
                "must exceed min_range")
        nonnegative("resolution", self.resolution)
        nonnegative("noise_std", self.noise_std)
        require(0 < self.max_tilt < math.pi / 2, "max_tilt",
                "must be in (0, pi/2) rad")
        require(0.0 <= self.spike_prob <= 1.0, "spike_prob",
                "must be in [0, 1]")
        require(0.0 <= self.dropout_fraction < 1.0, "dropout_fraction",
                "must be in [0, 1)")
        require(0.0 <= self.multipath_prob <= 1.0, "multipath_prob",
                "must be in [0, 1]")
        require(0.0 <= self.slant_dropout_gain <= 1.0, "slant_dropout_gain",
                "must be in [0, 1]")
        require(self.dropout_mean_length >= 1.0
                and math.isfinite(self.dropout_mean_length),
                "dropout_mean_length", "must be >= 1 reading")

    @property
    def realistic(self) -> bool:
        """Whether spikes or dropouts are on."""
        return (self.spike_prob > 0 or self.dropout_fraction > 0
                or self.slant_dropout_gain > 0 or self.multipath_prob > 0)

    def dropout_fraction_at(self, tilt: float) -> float:
        """Stationary lost fraction at a beam incidence ``tilt`` [rad]."""
        u = min(abs(tilt) / self.max_tilt, 1.0)
        return 1.0 - (1.0 - self.dropout_fraction) * (
            1.0 - self.slant_dropout_gain * u * u)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def declared_std(self) -> float:
        """Noise plus quantisation (uniform, res^2 / 12)."""
        return math.sqrt(self.noise_std**2 + self.resolution**2 / 12.0)


def ultrasonic_range(z, phi, theta, noise, params: UltrasonicParams):
    """(range, valid) of the flat-ground slant range, quantised."""
    tilt_cos = math.cos(phi) * math.cos(theta)
    if tilt_cos < math.cos(params.max_tilt) or z <= 0.0:
        return math.nan, False
    r = z / tilt_cos + params.noise_std * noise
    if params.resolution > 0:
        r = round(r / params.resolution) * params.resolution
    if r < params.min_range or r > params.max_range:
        return math.nan, False
    return r, True


def ultrasonic_reading(z, phi, theta, noise, u3, lost,
                       params: UltrasonicParams, u_echo: float = 1.0):
    """One realistic reading -> (range, valid, lost).

    ``noise`` the standard normal of the range noise, ``u3`` three uniforms
    [spike?, spike value, burst transition], ``lost`` whether the previous
    reading was in a dropout burst (the chain's state), ``u_echo`` a
    uniform for the second echo (multipath: below ``multipath_prob``).
    """
    tilt = math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta))))
    fraction = params.dropout_fraction_at(tilt)
    p_enter, p_exit = markov_dropout_probabilities(
        fraction, max(params.dropout_mean_length, fraction / (1 - fraction)
                      if fraction < 1 else 1.0))
    lost = (u3[2] >= p_exit) if lost else (u3[2] < p_enter)
    r, ok = ultrasonic_range(z, phi, theta, noise, params)
    if lost:
        return math.nan, False, True
    if ok and u3[0] < params.spike_prob:
        r = params.min_range + u3[1] * (params.max_range - params.min_range)
        if params.resolution > 0:
            r = round(r / params.resolution) * params.resolution
    elif ok and u_echo < params.multipath_prob:
        r = 2.0 * r  # the second echo: twice the (quantised) range
        if r > params.max_range:
            return math.nan, False, False
    return r, ok, False


@dataclass(frozen=True)
class BarometerParams:
    """Pressure altimeter (section 2.1.1, "a pressure sensor")."""

    rate_hz: float = 50.0
    noise_std: float = 0.3  # m
    bias_std: float = 1.0  # m, stationary std of the drift
    bias_tau_s: float = 300.0
    seed: int = 6
    # random-walk drift on top of the bias [m/sqrt(s)]; 0: the thesis's
    drift_rw_std: float = 0.0

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        nonnegative("noise_std", self.noise_std)
        nonnegative("bias_std", self.bias_std)
        positive("bias_tau_s", self.bias_tau_s)
        nonnegative("drift_rw_std", self.drift_rw_std)

    def total_std(self, t: float = 0.0) -> float:
        """Std of the error after ``t`` s (noise + bias + drift)."""
        return math.sqrt(self.noise_std**2 + self.bias_std**2
                         + self.drift_rw_std**2 * max(t, 0.0))

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


class _AltitudeSensor(LeafSystem):
    """Shared ports: ``state`` (12) in, ``altitude`` (1) and ``valid`` out."""

    def __init__(self, period: float, extra_state: np.ndarray):
        super().__init__()
        self._state = self.DeclareVectorInputPort("state", 12)
        self._altitude = self.DeclareDiscreteState(np.array([math.nan]))
        self._valid = self.DeclareDiscreteState(1)
        self._extra = self.DeclareDiscreteState(extra_state)
        self._tick = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("altitude", self._altitude)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        # a tick's four groups, filled here and written in one Drake call
        self._next = (np.zeros(1), np.zeros(1), np.zeros(len(extra_state)),
                      np.zeros(1))
        self._writer = native.GroupWriter(self, self._next)

    def _measure(self, x, extra, k):
        raise NotImplementedError

    def _update(self, context, discrete_state):
        k = int(context.get_discrete_state(self._tick).GetAtIndex(0))
        x = self._state.Eval(context)
        extra = context.get_discrete_state(self._extra).value()
        value, valid, new_extra = self._measure(x, extra, k)
        altitude, ok, extra_next, tick = self._next
        altitude[0] = value
        ok[0] = 1.0 if valid else 0.0
        extra_next[:] = new_extra
        tick[0] = k + 1
        self._writer.write(discrete_state)


class UltrasonicAltimeter(_AltitudeSensor):
    """Ultrasonic slant range at 20 Hz; NaN and ``valid = 0`` out of range.

    .. pydrake_system::
        name: UltrasonicAltimeter
        input_ports:
        - state
        output_ports:
        - altitude
        - valid
    """

    def __init__(self, params: UltrasonicParams = UltrasonicParams()):
        self.params = params
        self.noise = CounterNoise(params.seed, 501, 1)
        # spikes and dropouts: own stream; extra[0] = in a dropout burst
        self.uniforms = CounterNoise(params.seed, 502, 3, kind="uniform")
        # the second echo: own stream (the spikes' draws unchanged)
        self.echoes = CounterNoise(params.seed, 503, 1, kind="uniform")
        super().__init__(params.period, np.zeros(1))

    def _measure(self, x, extra, k):
        if self.params.realistic:
            r, ok, lost = ultrasonic_reading(
                float(x[Z]), float(x[ROLL]), float(x[PITCH]),
                float(self.noise.row(k)[0]), self.uniforms.row(k),
                bool(extra[0] > 0.5), self.params,
                float(self.echoes.row(k)[0]) if self.params.multipath_prob
                else 1.0)
            return r, ok, [1.0 if lost else 0.0]
        r, ok = ultrasonic_range(
            float(x[Z]), float(x[ROLL]), float(x[PITCH]),
            float(self.noise.row(k)[0]), self.params,
        )
        return r, ok, extra


class Barometer(_AltitudeSensor):
    """Barometric altitude at 50 Hz with a slow bias.

    .. pydrake_system::
        name: Barometer
        input_ports:
        - state
        output_ports:
        - altitude
        - valid
    """

    def __init__(self, params: BarometerParams = BarometerParams()):
        self.params = params
        self.noise = CounterNoise(params.seed, 601, 2)
        self.bias_a, self.bias_s = gauss_markov_coefficients(
            params.period, params.bias_tau_s, params.bias_std
        )
        rng = np.random.default_rng([params.seed, 602])
        # drift random walk: own stream, from 0
        self.drift_noise = CounterNoise(params.seed, 603, 1)
        self.drift_s = random_walk_step_std(params.drift_rw_std,
                                            params.period)
        super().__init__(params.period,
                         np.array([params.bias_std * rng.standard_normal(),
                                   0.0]))

    def _measure(self, x, extra, k):
        n = self.noise.row(k)
        bias = self.bias_a * float(extra[0]) + self.bias_s * float(n[1])
        z = float(x[Z]) + bias + self.params.noise_std * float(n[0])
        if self.drift_s > 0.0:
            drift = float(extra[1]) + self.drift_s * float(
                self.drift_noise.row(k)[0])
            return z + drift, True, [bias, drift]
        return z, True, [bias, 0.0]
