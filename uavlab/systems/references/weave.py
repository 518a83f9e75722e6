"""A reference that weaves side to side across its path: active perception
for a forward-looking monocular camera (future work 7.3).

Flying straight at an obstacle, the obstacle sits at the focus of
expansion: a point at depth z seen at angle beta from the direction of
travel moves by a parallax of about (b / z) sin(beta) between two views a
baseline b apart, so the one thing ahead -- the obstacle on the path --
is the one a monocular SLAM cannot triangulate (measured on the cluttered
world: 0.4 % of the map's points on the obstacles). Flies weave, and so
can the drone: the reference is displaced across its horizontal direction
of travel by

    p_w(t) = p(t) + A sin(2 pi t / T) s(t) n(t),

n = (-v_y, v_x) / |v_xy| the path's horizontal normal and s = min(1,
|v_xy| / full_speed) fading the weave out at rest. The lateral speed
A 2 pi / T swings the focus of expansion off the path and back, so that
what lies ahead is seen from both sides. Velocity and acceleration are the
central differences of p_w (step ``step``), consistent with p_w to
O(step^2) whatever the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavlab.systems.validation import require


@dataclass(frozen=True)
class WeaveParams:
    """The weave (module doc).

    amplitude: A, the largest displacement across the path [m] (0: none).
    period: T, one weave left and right [s].
    full_speed: path speed of the full amplitude [m/s].
    step: the central differences' step [s].
    """

    amplitude: float = 0.0
    period: float = 2.0
    full_speed: float = 0.2
    step: float = 1e-3

    def __post_init__(self):
        require(math.isfinite(self.amplitude) and self.amplitude >= 0,
                "amplitude", "must be >= 0 m")
        for name in ("period", "full_speed", "step"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, "must be > 0")


class Weave:
    """``reference`` (``evaluate(t) -> (p, v, a)``) weaving across its path
    (module doc)."""

    def __init__(self, reference, params: WeaveParams = WeaveParams()):
        self.reference = reference
        self.params = params

    def position(self, t: float) -> np.ndarray:
        """p_w(t) (module doc)."""
        p, v, _ = self.reference.evaluate(t)
        p = np.array(p, float)
        speed = math.hypot(float(v[0]), float(v[1]))
        if speed < 1e-9 or self.params.amplitude == 0.0:
            return p
        k = self.params
        fade = min(1.0, speed / k.full_speed)
        lateral = k.amplitude * math.sin(2.0 * math.pi * t / k.period) * fade
        p[0] += -float(v[1]) / speed * lateral
        p[1] += float(v[0]) / speed * lateral
        return p

    def evaluate(self, t: float):
        h = self.params.step
        before, now, after = (self.position(t - h), self.position(t),
                              self.position(t + h))
        return (now, (after - before) / (2.0 * h),
                (after - 2.0 * now + before) / (h * h))
