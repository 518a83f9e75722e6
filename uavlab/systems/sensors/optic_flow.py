"""Optic-flow horizontal velocity (sections 2.2.1, 3.2.2, Fig. 3-2).

The AR.Drone's downward camera gives the body-frame horizontal velocity; the
thesis modelled it as the true velocity plus white noise (Fig. 3-2). Here
``velocity_body`` = first two components of R^T v_W, (1.5), plus white noise
whose std may grow with the height above ground (the flow is scaled by the
altimeter's range): std = ``noise_std`` + ``noise_std_per_m`` * max(z, 0).
That is the default, thesis-faithful model, drawn bit for bit as before.

Errors as in flight (each off by default; ``uavlab.systems.sensors.profiles``
turns them on together):

- **Scale error.** The camera measures an angular rate; the AR.Drone turns
  it into a speed with the ultrasonic altitude (Bristeau, Callou, Vissiere,
  Petit, "The navigation and control technology inside the AR.Drone micro
  UAV", IFAC World Congress 2011, sec. 4: vertical-camera velocity from
  optical flow / corner tracking, scaled by the sonar's depth). A relative
  error of the focal length or of the altitude becomes the same relative
  error of the speed. Two constant per-run draws give it:
  ``scale_error_std`` (relative, e.g. focal-length calibration) and
  ``height_offset_std`` [m] (a constant offset dh of the range the flow is
  scaled by), so that
  ``v_meas = (1 + s + dh / max(z, min_scale_height)) v_true``: the
  altimeter part grows as the drone descends, as the flow's own altitude
  dependence does.
- **Bias.** A first-order Gauss-Markov velocity bias per axis
  (``bias_std``, ``bias_tau_s``): uncompensated gyro rate in the
  derotation and slowly changing ground texture make a slowly varying
  offset, not white noise.
- **Dropout.** No measurement (``velocity_body`` NaN, ``valid`` 0; never a
  made-up value) above ``max_height`` -- the flow's scale comes from the
  sonar, whose echo the AR.Drone loses beyond about 6 m (Parrot AR.Drone
  2.0 specification: ultrasound altimeter, 6 m range; the LV-EZ4 of the
  outdoor platform reads to 6.45 m), and the 320x240 downward camera
  (thesis 2.2.1) resolves ground texture ever worse with height -- and over
  low-texture ground: the ground is cut in square cells of
  ``texture_cell_m`` and a fraction ``low_texture_fraction`` of them
  (seeded, fixed for the run) are featureless (grass, water, a uniform
  floor: Bristeau et al. 2011 switch between corner tracking and a
  multi-resolution flow because textureless scenes starve the tracker).
  Hovering over a featureless cell is a long outage; crossing the field,
  the lost fraction of ticks is ``low_texture_fraction``.
- **Low-light dropout.** The downward camera needs light for contrast
  (Parrot's AR.Drone 2.0 user guide: the vertical camera's stabilisation
  degrades in low light and over uniform ground; Bristeau et al. 2011,
  sec. 4, on the corner tracker's need for contrast): time is cut in
  spells of ``low_light_spell_s`` and a fraction ``low_light_fraction``
  of them (seeded, fixed for the run) are too dark for the flow -- a
  shadow, a cloud, a dim corridor. No source gives a rate: the profile's
  2 % of 2 s spells is an assumption, stated as such.

The ``valid`` output is 1 whenever a measurement was produced (always, with
the defaults).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems.sensors.kinematics import rotation_columns, rotation_matrix
from uavlab.systems.sensors.noise import (
    CounterNoise,
    gauss_markov_coefficients,
    hash_uniform,
    nonnegative,
    positive,
)
from uavlab.systems.state import PITCH, ROLL, VELOCITY, X, Y, YAW, Z
from uavlab.systems.validation import require

TEXTURE_STREAM = 404
LIGHT_STREAM = 405


@dataclass(frozen=True)
class OpticFlowParams:
    """Downward-camera velocity sensor; noise 1-sigma per axis [m/s].

    The fields after ``noise_std_per_m`` are the realistic error models of
    the module docstring; their defaults switch them off.
    """

    # inf allowed here (flow at any height); uavlab.config rejects it elsewhere
    _ALLOW_INF = ("max_height",)

    rate_hz: float = 60.0  # AR.Drone downward camera (ch. 2.2.1)
    noise_std: float = 0.1  # white noise of Fig. 3-2
    noise_std_per_m: float = 0.0  # extra std per metre of height
    seed: int = 4
    # constant per-run relative scale error (focal length, flow algorithm)
    scale_error_std: float = 0.0
    # constant per-run offset of the range the flow is scaled by [m]
    height_offset_std: float = 0.0
    min_scale_height: float = 0.2  # floor of z in dh / z [m]
    # first-order Gauss-Markov velocity bias per axis [m/s], its time [s]
    bias_std: float = 0.0
    bias_tau_s: float = 10.0
    # no flow above this height [m] (inf: always)
    max_height: float = math.inf
    # fraction of featureless ground cells, and the cells' size [m]
    low_texture_fraction: float = 0.0
    texture_cell_m: float = 2.0
    # fraction of low-light spells, and the spells' length [s]
    low_light_fraction: float = 0.0
    low_light_spell_s: float = 2.0

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        nonnegative("noise_std", self.noise_std)
        nonnegative("noise_std_per_m", self.noise_std_per_m)
        for name in ("scale_error_std", "height_offset_std", "bias_std"):
            nonnegative(name, getattr(self, name))
        positive("min_scale_height", self.min_scale_height)
        positive("bias_tau_s", self.bias_tau_s)
        positive("texture_cell_m", self.texture_cell_m)
        require(self.max_height > 0, "max_height", "must be > 0 (inf: none)")
        require(0.0 <= self.low_texture_fraction <= 1.0,
                "low_texture_fraction", "must be in [0, 1]")
        require(0.0 <= self.low_light_fraction <= 1.0,
                "low_light_fraction", "must be in [0, 1]")
        positive("low_light_spell_s", self.low_light_spell_s)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def std_at(self, height: float) -> float:
        """The declared white-noise std at ``height`` [m] above the ground."""
        return self.noise_std + self.noise_std_per_m * max(height, 0.0)

    @property
    def realistic(self) -> bool:
        """Whether any error model beyond the thesis's white noise is on."""
        return (self.scale_error_std > 0 or self.height_offset_std > 0
                or self.bias_std > 0 or math.isfinite(self.max_height)
                or self.low_texture_fraction > 0
                or self.low_light_fraction > 0)

    def scale_std_at(self, height: float) -> float:
        """Std of the relative scale error at ``height`` (both draws)."""
        h = max(height, self.min_scale_height)
        return math.hypot(self.scale_error_std, self.height_offset_std / h)

    def total_std_at(self, height: float, speed: float = 0.0) -> float:
        """Per-axis std of the whole error at ``height`` and ``speed``
        [m/s] (white + bias + scale times speed), for a white-noise
        filter."""
        return math.sqrt(self.std_at(height) ** 2 + self.bias_std ** 2
                         + (self.scale_std_at(height) * speed) ** 2)


def optic_flow_measurement(x, noise2, params: OpticFlowParams):
    """Body-frame (vx, vy) of the 12-state ``x`` plus ``std * noise2``.

    v_B = R^T v_W on plain floats: entry i is column i of R (1.5) dotted
    with v_W, summed left to right (the bits numpy's ``R.T @ v`` gives
    here, tests/systems/sensors/test_optic_flow.py; without an array made
    per sample)."""
    x = x.tolist() if isinstance(x, np.ndarray) else list(x)
    c0, c1, _ = rotation_columns(x[ROLL], x[PITCH], x[YAW])
    vx, vy, vz = x[VELOCITY]
    std = params.std_at(x[Z])
    return (c0[0] * vx + c0[1] * vy + c0[2] * vz + std * float(noise2[0]),
            c1[0] * vx + c1[1] * vy + c1[2] * vz + std * float(noise2[1]))


def low_texture(x: float, y: float, params: OpticFlowParams) -> bool:
    """Whether the ground cell under (x, y) is featureless (no flow)."""
    f = params.low_texture_fraction
    if f <= 0.0:
        return False
    c = params.texture_cell_m
    return hash_uniform(params.seed, TEXTURE_STREAM, math.floor(x / c),
                        math.floor(y / c)) < f


def low_light(t: float, params: OpticFlowParams) -> bool:
    """Whether time ``t`` [s] falls in a spell too dark for the flow."""
    f = params.low_light_fraction
    if f <= 0.0:
        return False
    return hash_uniform(params.seed, LIGHT_STREAM,
                        math.floor(t / params.low_light_spell_s), 0) < f


class OpticFlowModel:
    """Numerical core of the realistic model (the thesis's one is
    :func:`optic_flow_measurement`).

    ``step(x, bias, k)`` -> ``(vx, vy, valid, new_bias)``; ``bias`` is the
    2-vector Gauss-Markov state. The constant per-run draws are
    ``scale_error`` and ``height_offset``.
    """

    def __init__(self, params: OpticFlowParams):
        self.params = params
        self.white = CounterNoise(params.seed, 401, 2)  # the thesis's stream
        self.bias_noise = CounterNoise(params.seed, 403, 2)
        self.bias_a, self.bias_s = gauss_markov_coefficients(
            params.period, params.bias_tau_s, params.bias_std)
        draws = np.random.default_rng([params.seed, 402]).standard_normal(4)
        self.scale_error = float(params.scale_error_std * draws[0])
        self.height_offset = float(params.height_offset_std * draws[1])
        self._initial_bias = params.bias_std * draws[2:4]

    def initial_bias(self) -> np.ndarray:
        """The bias at t = 0, from its stationary law."""
        return np.array(self._initial_bias)

    def scale(self, height: float) -> float:
        """1 + the relative scale error at ``height``."""
        h = max(height, self.params.min_scale_height)
        return 1.0 + self.scale_error + self.height_offset / h

    def valid(self, x, k: int = 0) -> bool:
        """Whether the flow gives a measurement at state ``x``, tick ``k``."""
        p = self.params
        z = float(x[Z])
        if z > p.max_height:
            return False
        if low_light(k * p.period, p):
            return False
        return not low_texture(float(x[X]), float(x[Y]), p)

    def step(self, x, bias, k):
        p = self.params
        nb = self.bias_noise.row(k)
        new_bias = (self.bias_a * bias[0] + self.bias_s * nb[0],
                    self.bias_a * bias[1] + self.bias_s * nb[1])
        if not self.valid(x, k):
            return math.nan, math.nan, False, new_bias
        n = self.white.row(k)
        R = rotation_matrix(float(x[ROLL]), float(x[PITCH]), float(x[YAW]))
        v_B = R.T @ x[VELOCITY]
        z = float(x[Z])
        g = self.scale(z)
        std = p.std_at(z)
        return (g * v_B[0] + new_bias[0] + std * n[0],
                g * v_B[1] + new_bias[1] + std * n[1], True, new_bias)


class OpticFlow(LeafSystem):
    """Optic-flow velocity sensor at 60 Hz.

    .. pydrake_system::
        name: OpticFlow
        input_ports:
        - state
        output_ports:
        - velocity_body
        - valid

    ``velocity_body`` (2) [m/s], NaN while ``valid`` (1) is 0 (dropouts of
    the realistic model; never with the defaults).
    """

    def __init__(self, params: OpticFlowParams = OpticFlowParams()):
        super().__init__()
        self.params = params
        self.noise = CounterNoise(params.seed, 401, 2)
        self.model = OpticFlowModel(params) if params.realistic else None
        self._state = self.DeclareVectorInputPort("state", 12)
        self._out = self.DeclareDiscreteState(2)
        self._tick = self.DeclareDiscreteState(1)
        self._valid = self.DeclareDiscreteState(np.ones(1))
        self._bias = self.DeclareDiscreteState(
            self.model.initial_bias() if self.model else np.zeros(2))
        self.DeclareStateOutputPort("velocity_body", self._out)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )

    def _update(self, context, discrete_state):
        k = int(context.get_discrete_state(self._tick).GetAtIndex(0))
        x = self._state.Eval(context)
        if self.model is None:
            # an array: set_value converts a tuple element by element
            discrete_state.set_value(self._out, np.array(
                optic_flow_measurement(x, self.noise.row(k), self.params)))
        else:
            bias = context.get_discrete_state(self._bias).value()
            vx, vy, ok, new_bias = self.model.step(x, bias, k)
            discrete_state.set_value(self._out, np.array((vx, vy)))
            discrete_state.get_mutable_value(self._valid)[0] = (
                1.0 if ok else 0.0)
            discrete_state.set_value(self._bias, new_bias)
        # one entry: written in place (cheaper than set_value of a list)
        discrete_state.get_mutable_value(self._tick)[0] = k + 1
