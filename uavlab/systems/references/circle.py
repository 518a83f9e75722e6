"""Circle in the XY plane at constant altitude (the `tracking` scenario)."""

from __future__ import annotations

import math

from uavlab.systems.references.base import PlanarShape, smooth_start


class Circle(PlanarShape):
    """p = c + r (cos w s(t), sin w s(t)), counter-clockwise, w = 2 pi/period.

    Starts at c + (r, 0) (before rotation); ``ramp_time`` eases the angular
    speed in from rest (:func:`smooth_start`).
    """

    def __init__(
        self,
        center=(0.0, 0.0),
        radius: float = 1.0,
        period: float = 10.0,
        altitude: float = 1.0,
        rotation: float = 0.0,
        ramp_time: float = 0.0,
    ):
        super().__init__(center, altitude, rotation)
        if not radius > 0 or not period > 0 or ramp_time < 0:
            raise ValueError(
                "Circle needs radius > 0, period > 0, ramp_time >= 0"
            )
        self.radius = float(radius)
        self.period = float(period)
        self.ramp_time = float(ramp_time)
        self._w = 2.0 * math.pi / self.period

    def _local(self, t: float):
        s, sd, sdd = smooth_start(t, self.ramp_time)
        w, r = self._w, self.radius
        th, thd, thdd = w * s, w * sd, w * sdd
        c, sn = math.cos(th), math.sin(th)
        return (
            r * c,
            r * sn,
            -r * sn * thd,
            r * c * thd,
            -r * c * thd * thd - r * sn * thdd,
            -r * sn * thd * thd + r * c * thdd,
        )
