"""Shared pieces of the trajectory references: the Drake source and helpers.

Every reference is a small object with ``evaluate(t) -> (p, v, a)``, three
3-tuples of floats (position [m], velocity [m/s], acceleration [m/s^2] in the
world frame, z up), exact analytic derivatives, plain ``math``.
:class:`ReferenceSource` turns any of them into a Drake system whose output
``"reference"`` (9) is ``[p, v, a]`` at the context time.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem


def smooth_start(t: float, ramp_time: float):
    """Phase time s(t) and its derivatives, easing in over ``ramp_time``.

    For t < T: s = t^3/T^2 - t^4/(2 T^3), so s'(0) = s''(0) = 0 and, at T,
    s' = 1, s'' = 0 (C2). For t >= T: s = t - T/2. ``T == 0``: s = t.
    Returns ``(s, s_dot, s_ddot)``; t < 0 is held at the start.
    """
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    T = ramp_time
    if t >= T:
        return t - 0.5 * T, 1.0, 0.0
    u = t / T
    return (
        T * (u**3 - 0.5 * u**4),
        3.0 * u * u - 2.0 * u**3,
        (6.0 * u - 6.0 * u * u) / T,
    )


class PlanarShape:
    """A closed XY curve at constant altitude, rotated about its centre.

    Subclasses implement ``_local(t) -> (x, y, xd, yd, xdd, ydd)``: the
    offset from ``center`` in the shape's own axes; this class rotates the
    offsets by ``rotation`` [rad] about z and adds the centre and altitude.
    """

    def __init__(
        self, center=(0.0, 0.0), altitude: float = 1.0, rotation: float = 0.0
    ):
        self.center = (float(center[0]), float(center[1]))
        self.altitude = float(altitude)
        self.rotation = float(rotation)
        self._c = math.cos(self.rotation)
        self._s = math.sin(self.rotation)

    def _local(self, t: float):
        raise NotImplementedError

    def evaluate(self, t: float):
        x, y, xd, yd, xdd, ydd = self._local(t)
        c, s = self._c, self._s
        return (
            (
                self.center[0] + c * x - s * y,
                self.center[1] + s * x + c * y,
                self.altitude,
            ),
            (c * xd - s * yd, s * xd + c * yd, 0.0),
            (c * xdd - s * ydd, s * xdd + c * ydd, 0.0),
        )


class ReferenceSource(LeafSystem):
    """Any reference as a Drake source.

    .. pydrake_system::
        name: ReferenceSource
        output_ports:
        - reference (9: position, velocity, acceleration, world frame)
    """

    def __init__(self, reference):
        super().__init__()
        self.reference = reference
        self.DeclareVectorOutputPort(
            "reference",
            9,
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _calc(self, context, output):
        p, v, a = self.reference.evaluate(context.get_time())
        # an array: SetFromVector converts a list element by element
        output.SetFromVector(np.array((*p, *v, *a)))
