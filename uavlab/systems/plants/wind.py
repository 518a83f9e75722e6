"""Gusty wind force on the airframe, the external perturbation w of Fig. 3-3.

w(t) = mean + turbulence + gusts, in world coordinates [N]:

- ``mean``: a constant force (steady wind times drag);
- turbulence: first-order Gauss-Markov per axis (``turbulence_std``,
  ``turbulence_tau_s``; vertical scaled by ``vertical_scale``);
- gusts: Poisson arrivals (``gust_rate_hz``), each a "1 - cos" pulse of
  random horizontal direction, amplitude uniform in [0.5, 1] x
  ``gust_amplitude`` and duration uniform in ``gust_duration_s``.

The sum is clipped to ``max_force`` in norm, so ||w|| <= m a holds with a
known a, as the sliding-mode analysis (4.13)-(4.17) assumes. Output
``force`` (3) feeds the plant's ``external_force`` port.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.sensors.noise import (
    CounterNoise,
    gauss_markov_coefficients,
    nonnegative,
    positive,
)
from uavlab.systems.validation import require

# one tick of GustyWindModel.step, its operations in the same order
KERNEL = Path(__file__).with_name("wind_kernel.c")


@dataclass(frozen=True)
class WindParams:
    """Seeded, bounded gusty force (Fig. 3-3)."""

    rate_hz: float = 100.0
    mean: tuple[float, float, float] = (0.4, -0.2, 0.0)  # N
    turbulence_std: float = 0.3  # N
    turbulence_tau_s: float = 2.0
    vertical_scale: float = 0.3
    gust_rate_hz: float = 1.0 / 20.0
    gust_amplitude: float = 1.2  # N
    gust_duration_s: tuple[float, float] = (2.0, 6.0)
    max_force: float = 2.0  # N, the bound m a of (4.13)
    seed: int = 7

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        require(len(self.mean) == 3, "mean", "must have 3 components [N]")
        for name in ("turbulence_std", "vertical_scale", "gust_rate_hz",
                     "gust_amplitude"):
            nonnegative(name, getattr(self, name))
        positive("turbulence_tau_s", self.turbulence_tau_s)
        positive("max_force", self.max_force)
        require(
            len(self.gust_duration_s) == 2
            and 0 < self.gust_duration_s[0] <= self.gust_duration_s[1],
            "gust_duration_s",
            "must be [shortest, longest] with 0 < shortest <= longest",
        )

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


class GustyWindModel:
    """Numerical core; ``step(state, k)`` -> (force, next state).

    ``state`` (7): turbulence (3), the current gust's start time, duration
    and peak force (x, y) packed as [t0, T, fx, fy].
    """

    STATE_SIZE = 7

    def __init__(self, params: WindParams):
        self.params = params
        dt = params.period
        self.dt = dt
        self.a, self.s = gauss_markov_coefficients(
            dt, params.turbulence_tau_s, params.turbulence_std
        )
        self.mean = tuple(float(v) for v in params.mean)
        self.p_gust = 1.0 - math.exp(-params.gust_rate_hz * dt)
        self.normals = CounterNoise(params.seed, 701, 3)
        self.uniforms = CounterNoise(params.seed, 702, 4, kind="uniform")

    def initial_state(self) -> np.ndarray:
        s = np.zeros(self.STATE_SIZE)
        s[3] = -1.0  # no gust running
        return s

    def step(self, state, k):
        """Plain-float tick: returns (force (3 floats), next state)."""
        p = self.params
        t = k * self.dt
        st = state.tolist() if hasattr(state, "tolist") else list(state)
        tx, ty, tz, t0, dur, gx, gy = st
        u = self.uniforms.row(k).tolist()  # plain floats: cheaper math
        if not (t0 >= 0 and t < t0 + dur) and u[0] < self.p_gust:
            t0 = t
            lo, hi = p.gust_duration_s
            dur = lo + (hi - lo) * float(u[1])
            amp = p.gust_amplitude * (0.5 + 0.5 * float(u[2]))
            ang = 2.0 * math.pi * float(u[3])
            gx, gy = amp * math.cos(ang), amp * math.sin(ang)
        m = self.mean
        fx, fy = m[0] + tx, m[1] + ty
        fz = m[2] + tz * p.vertical_scale
        if t0 >= 0 and t < t0 + dur:
            shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / dur))
            fx += gx * shape
            fy += gy * shape
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if norm > p.max_force:
            c = p.max_force / norm
            fx, fy, fz = fx * c, fy * c, fz * c
        n = self.normals.row(k).tolist()
        a, s = self.a, self.s
        new = [a * tx + s * n[0], a * ty + s * n[1], a * tz + s * n[2],
               t0, dur, gx, gy]
        return (fx, fy, fz), new


def kernel_coefficients(model: GustyWindModel) -> np.ndarray:
    """The native kernel's ``c`` (wind_kernel.c)."""
    p = model.params
    return np.array([model.dt, model.p_gust, *p.gust_duration_s,
                     p.gust_amplitude, *model.mean, p.vertical_scale,
                     p.max_force, model.a, model.s], dtype=float)


class GustyWind(LeafSystem):
    """Wind force source at 100 Hz (zero-order hold between ticks).

    .. pydrake_system::
        name: GustyWind
        output_ports:
        - force
    """

    def __init__(self, params: WindParams = WindParams()):
        super().__init__()
        self.params = params
        self.model = GustyWindModel(params)
        self._force = self.DeclareDiscreteState(3)
        # the model's state and the tick count (last entry)
        self._model_state = self.DeclareDiscreteState(
            np.append(self.model.initial_state(), 0.0)
        )
        self.DeclareStateOutputPort("force", self._force)
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )
        # the force of tick 0 from the start, not a placeholder 0 (the
        # model state is left alone: the update at t = 0 draws the same)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        # the native tick (`KERNEL`): state and tick, uniforms, normals,
        # the coefficients, force and the next state
        self._s, self._u, self._n = np.zeros(8), np.zeros(4), np.zeros(3)
        self._out = np.zeros(11)
        lib = native.load(KERNEL)
        self._native = None if lib is None else native.bind(
            lib, "wind_step",
            [self._s, self._u, self._n, kernel_coefficients(self.model),
             self._out])
        # force and the next state from the kernel's output, in one call
        self._writer = native.GroupWriter(self, (self._out[0:3],
                                                 self._out[3:11]))

    def _initialize(self, context, discrete_state):
        s = context.get_discrete_state(self._model_state).value()
        force, _ = self.model.step(s[:-1], int(s[-1]))
        discrete_state.set_value(self._force, force)

    def _update(self, context, discrete_state):
        if self._native is not None:
            # (the update's buffer holds the context's state: one call)
            self._s[:] = discrete_state.value(self._model_state)
            k = int(self._s[7])
            self._u[:] = self.model.uniforms.row(k)
            self._n[:] = self.model.normals.row(k)
            self._native()
            self._writer.write(discrete_state)
            return
        s = context.get_discrete_state(self._model_state).value()
        k = int(s[-1])
        force, s_new = self.model.step(s[:-1], k)
        # arrays: set_value converts a tuple element by element
        discrete_state.set_value(self._force, np.array(force))
        discrete_state.set_value(self._model_state, np.array(s_new + [k + 1]))
