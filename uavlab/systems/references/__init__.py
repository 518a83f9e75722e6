"""Trajectory references: position, velocity and acceleration sources.

Each kind is a module with a plain-float ``evaluate(t) -> (p, v, a)`` object
(hold, circle, lemniscate, spiral, waypoints/square); :class:`ReferenceSource`
(``base.py``) wraps any of them as a Drake system with output ``"reference"``
(9). :func:`make_reference` builds one from a :class:`ReferenceConfig`, the
``reference.*`` keys of a scenario's configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from uavlab.systems.references.base import ReferenceSource, smooth_start
from uavlab.systems.references.circle import Circle
from uavlab.systems.references.hold import Hold
from uavlab.systems.references.lemniscate import Lemniscate
from uavlab.systems.references.spiral import Spiral
from uavlab.systems.references.waypoints import Waypoints, square_corners
from uavlab.systems.validation import (
    ConfigError,
    require,
    require_nonnegative,
    require_positive,
)

__all__ = [
    "Circle",
    "Hold",
    "Lemniscate",
    "ReferenceConfig",
    "ReferenceSource",
    "Spiral",
    "TimeShifted",
    "Waypoints",
    "long_axis_yaw",
    "make_reference",
    "smooth_start",
    "square_corners",
]

Shape = Literal["hold", "circle", "lemniscate", "spiral", "square", "waypoints"]


@dataclass(frozen=True)
class ReferenceConfig:
    """Which reference to fly and its geometry (``reference.*`` keys).

    shape: hold | circle | lemniscate | spiral | square | waypoints.
    center: XY centre of the shape [m] (hold: the held XY position).
    altitude: flight height [m] (ch. 3 spiral: 3 m; ch. 6 square: 0.8 m).
    radius: circle radius; the spiral's starting radius [m].
    size: lemniscate long axis (3 m, ch. 4.5.1) or square side (ch. 6.4:
        2 m) [m].
    period: one lap of the circle or lemniscate, one turn of the spiral [s].
    spiral_growth: radius added per spiral turn [m].
    rotation: turns the shape about its centre in XY [rad].
    ramp_time: the circle/lemniscate/spiral ease in from rest over it [s].
    start_time: the reference rests at its start point until then [s].
    segment_time, dwell_time: square/waypoints minimum-jerk transition and
        rest at each corner [s] (ch. 6.4's 21 s spacing: 3 + 18).
    waypoints: (x, y, z) points for shape=waypoints [m].
    loop: square/waypoints close the path and repeat.
    """

    shape: Shape = "circle"
    center: tuple[float, float] = (0.0, 0.0)
    altitude: float = 1.0
    radius: float = 1.0
    size: float = 3.0
    period: float = 20.0
    spiral_growth: float = 0.5
    rotation: float = 0.0
    ramp_time: float = 0.0
    start_time: float = 0.0
    segment_time: float = 3.0
    dwell_time: float = 4.0
    waypoints: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 1.0),)
    loop: bool = True

    def __post_init__(self):
        require_positive(self, ("radius", "size", "period", "segment_time"))
        require_nonnegative(self, (
            "spiral_growth",
            "ramp_time",
            "start_time",
            "dwell_time",
            "altitude",
        ))
        require(
            self.shape != "waypoints" or len(self.waypoints) >= 1,
            "waypoints",
            "needs at least one (x, y, z)",
        )


def long_axis_yaw(config: ReferenceConfig) -> float:
    """Heading [rad] of the lemniscate's long axis, +y turned by
    ``rotation`` (`Lemniscate`): where the collision-free scenario puts its
    front wall (4.5.1) and the drone's yaw that points the forward camera at
    it."""
    return math.pi / 2 + float(config.rotation)


class TimeShifted:
    """``reference`` delayed by ``start_time`` (it rests at its start)."""

    def __init__(self, reference, start_time: float):
        self.reference = reference
        self.start_time = float(start_time)

    def evaluate(self, t: float):
        return self.reference.evaluate(t - self.start_time)


def make_reference(config: ReferenceConfig):
    """The reference object (``evaluate(t) -> (p, v, a)``) for ``config``.

    Wrap it with :class:`ReferenceSource` for a Drake ``"reference"`` port.
    """
    c = config
    if c.shape == "hold":
        ref = Hold((c.center[0], c.center[1], c.altitude))
    elif c.shape == "circle":
        ref = Circle(
            c.center, c.radius, c.period, c.altitude, c.rotation, c.ramp_time
        )
    elif c.shape == "lemniscate":
        ref = Lemniscate(
            c.center, c.size, c.period, c.altitude, c.rotation, c.ramp_time
        )
    elif c.shape == "spiral":
        ref = Spiral(
            c.center,
            c.radius,
            c.spiral_growth,
            c.period,
            c.altitude,
            c.rotation,
            c.ramp_time,
        )
    elif c.shape == "square":
        ref = Waypoints(
            square_corners(c.center, c.size, c.altitude, c.rotation),
            c.segment_time,
            c.dwell_time,
            c.loop,
        )
    elif c.shape == "waypoints":
        ref = Waypoints(c.waypoints, c.segment_time, c.dwell_time, c.loop)
    else:  # unreachable through load_config (Literal check)
        raise ConfigError("shape", f"got {c.shape!r}")
    return TimeShifted(ref, c.start_time) if c.start_time > 0 else ref
