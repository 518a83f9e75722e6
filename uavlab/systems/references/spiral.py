"""Spiral in the XY plane at constant altitude (ch. 3.2.2, Figs 3-8..3-13).

Ch. 3 simulates "a quadrotor following autonomously a spiral trajectory in
the XY plane, at a constant altitude of 3 m" for the EKF and PF studies. The
figures' data are not in the text; this is an Archimedean spiral whose radius
grows linearly with the angle:

    theta = w s(t),  r = r0 + growth theta / (2 pi),
    p = c + r (cos theta, sin theta),

``growth`` metres per turn, one turn per ``period``: constant angular speed,
so the ground speed grows with r (r0 = 1 m, 0.5 m/turn, 30 s/turn: 6 m and
1.3 m/s after 300 s). The radius grows without bound: size the area to cover
with ``growth`` and the run's duration.
"""

from __future__ import annotations

import math

from uavlab.systems.references.base import PlanarShape, smooth_start


class Spiral(PlanarShape):
    def __init__(
        self,
        center=(0.0, 0.0),
        radius: float = 1.0,
        growth: float = 0.5,
        period: float = 30.0,
        altitude: float = 3.0,
        rotation: float = 0.0,
        ramp_time: float = 0.0,
    ):
        super().__init__(center, altitude, rotation)
        if radius < 0 or growth < 0 or not period > 0 or ramp_time < 0:
            raise ValueError(
                "Spiral needs radius >= 0, growth >= 0, "
                "period > 0, ramp_time >= 0"
            )
        self.radius = float(radius)
        self.growth = float(growth)
        self.period = float(period)
        self.ramp_time = float(ramp_time)
        self._w = 2.0 * math.pi / self.period
        self._k = self.growth / (2.0 * math.pi)

    def _local(self, t: float):
        s, sd, sdd = smooth_start(t, self.ramp_time)
        w, k = self._w, self._k
        th, thd, thdd = w * s, w * sd, w * sdd
        r, rd, rdd = self.radius + k * th, k * thd, k * thdd
        c, sn = math.cos(th), math.sin(th)
        return (
            r * c,
            r * sn,
            rd * c - r * sn * thd,
            rd * sn + r * c * thd,
            rdd * c - 2.0 * rd * sn * thd - r * c * thd * thd - r * sn * thdd,
            rdd * sn + 2.0 * rd * c * thd - r * sn * thd * thd + r * c * thdd,
        )
