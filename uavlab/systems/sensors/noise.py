"""Counter-based seeded noise shared by the sensor, wind and filter systems.

A Drake Context should carry everything that changes between steps. Keeping
a ``numpy.random.Generator`` in abstract state works but costs ~60 us per
update (the value is deep-copied each event). Instead each system keeps an
integer tick counter in its discrete state and draws the noise of tick ``k``
as a pure function of ``(seed, stream, k)``: standard normals are generated in
blocks from ``default_rng([seed, stream, k // block])``. The small memo of the
current block is a cache of that pure function, not state: any context (or a
clone) at tick ``k`` gets the same numbers, so the same seed gives the same
log bit for bit, however the simulation is chunked.
"""

from __future__ import annotations

import math

import numpy as np

from uavlab.systems.validation import require


class CounterNoise:
    """Standard-normal (or uniform) rows ``row(k)`` of width ``dim``."""

    def __init__(
        self,
        seed: int,
        stream: int,
        dim: int,
        *,
        kind: str = "normal",
        block: int | None = None,
    ):
        if kind not in ("normal", "uniform"):
            raise ValueError("kind must be 'normal' or 'uniform'")
        self.seed = int(seed)
        self.stream = int(stream)
        self.dim = int(dim)
        self.kind = kind
        # About 1e6 numbers per block at most, at least 1 tick.
        self.block = block or max(1, min(4096, 1_000_000 // max(1, dim)))
        self._block_index = -1
        self._rows = None

    def _generate(self, b: int) -> np.ndarray:
        rng = np.random.default_rng([self.seed, self.stream, b])
        if self.kind == "normal":
            return rng.standard_normal((self.block, self.dim))
        return rng.random((self.block, self.dim))

    def row(self, k: int) -> np.ndarray:
        """The ``dim`` numbers of tick ``k`` (a read-only view)."""
        b, i = divmod(int(k), self.block)
        if b != self._block_index:
            self._rows = self._generate(b)
            self._rows.flags.writeable = False
            self._block_index = b
        return self._rows[i]


def gauss_markov_coefficients(dt: float, tau: float, std: float):
    """First-order Gauss-Markov b+ = a b + s n, stationary std ``std``.

    Returns ``(a, s)`` with ``a = exp(-dt/tau)``, ``s = std sqrt(1 - a^2)``.
    ``tau = inf`` gives a constant bias (a = 1, s = 0).
    """
    if not np.isfinite(tau):
        return 1.0, 0.0
    a = float(np.exp(-dt / tau))
    return a, float(std * np.sqrt(max(0.0, 1.0 - a * a)))


def positive(name: str, value: float) -> None:
    """ConfigError unless ``value`` is a finite number > 0."""
    require(value > 0 and math.isfinite(value), name, "must be finite and > 0")


def nonnegative(name: str, value: float) -> None:
    """ConfigError unless ``value`` is a finite number >= 0."""
    require(value >= 0 and math.isfinite(value), name,
            "must be finite and >= 0")


# --- helpers of the realistic error models (additive; nothing above uses
# them, so the thesis-faithful sensors draw exactly what they drew before) --


def random_walk_step_std(density: float, dt: float) -> float:
    """Per-tick std of a random walk b+ = b + s n with var b(t) = density^2 t.

    ``density`` is in units/sqrt(s) (e.g. rad/s/sqrt(s) for a gyro bias
    random walk, the "rate random walk" K of an Allan plot).
    """
    return float(density * math.sqrt(dt))


def markov_dropout_probabilities(fraction: float, mean_length: float):
    """Two-state (Gilbert) chain losing ``fraction`` of the ticks in bursts.

    Returns ``(p_enter, p_exit)``: P(lost | kept before) and P(kept | lost
    before), with mean burst length 1 / p_exit = ``mean_length`` ticks and
    stationary lost fraction p_enter / (p_enter + p_exit) = ``fraction``.
    ``mean_length = 1 / (1 - fraction)`` gives independent losses.
    """
    if fraction <= 0.0:
        return 0.0, 1.0
    if fraction >= 1.0:
        return 1.0, 0.0
    p_exit = 1.0 / mean_length
    p_enter = fraction / (1.0 - fraction) * p_exit
    return float(min(p_enter, 1.0)), float(p_exit)


_MASK64 = (1 << 64) - 1


def _splitmix64(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def hash_uniform(seed: int, stream: int, i: int, j: int) -> float:
    """A uniform number in [0, 1) as a pure function of four integers.

    For quenched randomness indexed by place rather than by tick (e.g. which
    ground cells are featureless): cheap, no state, the same at every call.
    """
    z = _splitmix64(int(seed) & _MASK64)
    z = _splitmix64(z ^ (int(stream) & _MASK64))
    z = _splitmix64(z ^ (int(i) & _MASK64))
    z = _splitmix64(z ^ (int(j) & _MASK64))
    return (z >> 11) * (1.0 / (1 << 53))
