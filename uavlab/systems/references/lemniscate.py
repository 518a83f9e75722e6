"""Figure-eight (lemniscate of Gerono), 3 m long as in ch. 4.5.1.

Ch. 4.5.1 flies "a lemniscate trajectory with a length of 3 m"; its text
(Figs 4-5, 4-6) says the x axis is the more aggressive one, which is the
double-frequency axis of a figure-eight. So the default long axis (``size``,
3 m) lies along y and the lobes' width (size/2) along x:

    y = (L/2) sin(w s),   x = (L/4) sin(2 w s),   w = 2 pi / period,

a lemniscate of Gerono (x = a sin t cos t, y = a sin t; exact derivatives are
plain trigonometry). ``rotation`` turns it about its centre (pi/2 puts the
long axis along x). It starts at the crossing point, the centre.
"""

from __future__ import annotations

import math

from uavlab.systems.references.base import PlanarShape, smooth_start


class Lemniscate(PlanarShape):
    def __init__(
        self,
        center=(0.0, 0.0),
        size: float = 3.0,
        period: float = 20.0,
        altitude: float = 1.0,
        rotation: float = 0.0,
        ramp_time: float = 0.0,
    ):
        super().__init__(center, altitude, rotation)
        if not size > 0 or not period > 0 or ramp_time < 0:
            raise ValueError(
                "Lemniscate needs size > 0, period > 0, ramp_time >= 0"
            )
        self.size = float(size)
        self.period = float(period)
        self.ramp_time = float(ramp_time)
        self._w = 2.0 * math.pi / self.period

    def _local(self, t: float):
        s, sd, sdd = smooth_start(t, self.ramp_time)
        w = self._w
        th, thd, thdd = w * s, w * sd, w * sdd
        ay, ax = 0.5 * self.size, 0.25 * self.size
        s1, c1 = math.sin(th), math.cos(th)
        s2, c2 = math.sin(2.0 * th), math.cos(2.0 * th)
        y = ay * s1
        yd = ay * c1 * thd
        ydd = ay * (-s1 * thd * thd + c1 * thdd)
        x = ax * s2
        xd = 2.0 * ax * c2 * thd
        xdd = ax * (-4.0 * s2 * thd * thd + 2.0 * c2 * thdd)
        return x, y, xd, yd, xdd, ydd
