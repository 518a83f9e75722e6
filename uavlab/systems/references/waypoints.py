"""Waypoint paths with smooth transitions: the square of ch. 6.4.

Ch. 6.4 carries the load "through the corners of a square of 2 m, at a
constant height of 0.8 m", with reference changes 21 s apart (at 7 s and
28 s). The thesis steps the set-point; here each transition is a
minimum-jerk quintic (zero velocity and acceleration at both ends,
s(u) = 10u^3 - 15u^4 + 6u^5) lasting ``segment_time``, with a rest of
``dwell_time`` at every waypoint (``dwell_time = 18, segment_time = 3``
reproduces the 21 s spacing). The first rest starts at t = 0 at the first
waypoint; with ``loop`` the path closes back to it and repeats, otherwise it
stops at the last waypoint.
"""

from __future__ import annotations

import math


def min_jerk(u: float):
    """s, ds/du, d2s/du2 of the minimum-jerk profile on u in [0, 1]."""
    u2 = u * u
    return (
        u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
        30.0 * u2 * (1.0 - 2.0 * u + u2),
        60.0 * u * (1.0 - 3.0 * u + 2.0 * u2),
    )


class Waypoints:
    """Rest-to-rest minimum-jerk segments between 3D waypoints."""

    def __init__(
        self,
        points,
        segment_time: float = 3.0,
        dwell_time: float = 4.0,
        loop: bool = True,
    ):
        pts = [tuple(float(v) for v in p) for p in points]
        if len(pts) < 1 or any(len(p) != 3 for p in pts):
            raise ValueError("Waypoints.points must be one or more (x, y, z)")
        if not segment_time > 0 or dwell_time < 0:
            raise ValueError(
                "Waypoints needs segment_time > 0, dwell_time >= 0"
            )
        self.points = pts
        self.segment_time = float(segment_time)
        self.dwell_time = float(dwell_time)
        self.loop = bool(loop) and len(pts) > 1
        self._leg = self.dwell_time + self.segment_time
        n_moves = len(pts) if self.loop else len(pts) - 1
        self._n_moves = n_moves
        self.cycle_time = n_moves * self._leg

    def evaluate(self, t: float):
        zero = (0.0, 0.0, 0.0)
        if t <= 0.0 or self._n_moves == 0:
            return self.points[0], zero, zero
        if self.loop:
            t = math.fmod(t, self.cycle_time)
        elif t >= self.cycle_time:
            return self.points[-1], zero, zero
        k = int(t // self._leg)
        if k >= self._n_moves:  # floating-point edge at the cycle end
            k = self._n_moves - 1
        tau = t - k * self._leg - self.dwell_time
        p0 = self.points[k]
        if tau <= 0.0:
            return p0, zero, zero
        p1 = self.points[(k + 1) % len(self.points)]
        T = self.segment_time
        s, sd, sdd = min_jerk(tau / T)
        sd /= T
        sdd /= T * T
        d = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
        return (
            (p0[0] + s * d[0], p0[1] + s * d[1], p0[2] + s * d[2]),
            (sd * d[0], sd * d[1], sd * d[2]),
            (sdd * d[0], sdd * d[1], sdd * d[2]),
        )


def square_corners(
    center=(0.0, 0.0),
    size: float = 2.0,
    altitude: float = 0.8,
    rotation: float = 0.0,
):
    """The four corners of a ``size`` square (ch. 6.4: 2 m at 0.8 m),
    counter-clockwise from the (-, -) corner, rotated about its centre."""
    h = 0.5 * size
    c, s = math.cos(rotation), math.sin(rotation)
    return [
        (center[0] + c * x - s * y, center[1] + s * x + c * y, altitude)
        for x, y in ((-h, -h), (h, -h), (h, h), (-h, h))
    ]
