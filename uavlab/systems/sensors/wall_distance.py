"""A frontal wall and the true distance to it: the ground-truth twin of the
vision's obstacle distance (4.22).

The wall is a box whose face is the plane x = ``face_x`` facing -x (the
drone flies toward +x to reach it), ``width`` wide along y around
``center_y`` and ``height`` tall from the floor. `WallDistance` samples the
drone's state at the forward camera's rate and outputs the same ports as
``uavlab/systems/vision/obstacle_distance.py``: ``distance`` (1, m), the depth from
the drone's centre to the face along x (as d of (4.22) is the depth of the
wall points with respect to the drone), and ``valid`` (1, 0/1), 1 when the
drone is in front of the wall within ``max_range`` and within its lateral
extent, as the camera would see it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import ConfigError, require_positive


@dataclass(frozen=True)
class FrontalWall:
    """A wall in front of the drone's start (x forward)."""

    face_x: float = 2.5  # the face's plane [m]
    center_y: float = 0.0  # lateral centre [m]
    width: float = 4.0  # lateral extent [m]
    height: float = 2.5  # from the floor [m]
    thickness: float = 0.2  # behind the face, for drawing [m]

    def __post_init__(self):
        require_positive(self, ("width", "height", "thickness"), finite=True)
        for name in ("face_x", "center_y"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(name, "must be a finite number")

    @property
    def size(self) -> tuple[float, float, float]:
        """Box size (x, y, z) [m], e.g. for `Replay.add_box`."""
        return (self.thickness, self.width, self.height)

    @property
    def center(self) -> tuple[float, float, float]:
        """Box centre [m]."""
        return (self.face_x + 0.5 * self.thickness, self.center_y,
                0.5 * self.height)


def wall_distance(x: float, wall: FrontalWall) -> float:
    """Depth from a point at `x` to the wall's face along +x [m] (< 0 past
    it)."""
    return wall.face_x - x


def wall_in_view(x: float, y: float, z: float, wall: FrontalWall,
                 max_range: float) -> bool:
    """True when the wall is ahead, within range and laterally in front."""
    d = wall.face_x - x
    return (d > -wall.thickness and d <= max_range
            and abs(y - wall.center_y) <= 0.5 * wall.width
            and z <= wall.height)


@dataclass(frozen=True)
class WallDistanceParams:
    """The true-distance source's sampling."""

    rate: float = 30.0  # forward camera rate [Hz] (ch. 4)
    max_range: float = 10.0  # farthest distance reported valid [m]

    def __post_init__(self):
        require_positive(self, ("rate", "max_range"), finite=True)


class WallDistance(LeafSystem):
    """True frontal distance to a `FrontalWall`, sampled like the camera.

    .. pydrake_system::
        name: WallDistance
        input_ports:
        - state
        output_ports:
        - distance
        - valid
    """

    def __init__(self, wall: FrontalWall = FrontalWall(),
                 params: WallDistanceParams = WallDistanceParams()):
        super().__init__()
        self._wall = wall
        self._params = params
        self._state_in = self.DeclareVectorInputPort("state", 12)
        # [distance, valid]; before the first sample: no measurement (NaN).
        self._sample = self.DeclareDiscreteState(np.array([np.nan, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / params.rate, 0.0, self._update)
        deps = {self.xd_ticket()}
        self.DeclareVectorOutputPort("distance", 1, self._calc_distance,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("valid", 1, self._calc_valid,
                                     prerequisites_of_calc=deps)

    @property
    def wall(self) -> FrontalWall:
        return self._wall

    def _update(self, context, discrete_state):
        s = self._state_in.Eval(context)
        x, y, z = float(s[0]), float(s[1]), float(s[2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            # Keep the previous distance, flag it invalid.
            old = context.get_discrete_state(self._sample).get_value()
            discrete_state.get_mutable_vector(self._sample).SetFromVector(
                [old[0], 0.0])
            return
        seen = wall_in_view(x, y, z, self._wall, self._params.max_range)
        discrete_state.get_mutable_vector(self._sample).SetFromVector(
            [wall_distance(x, self._wall), 1.0 if seen else 0.0])

    def _calc_distance(self, context, output: BasicVector):
        output.SetAtIndex(
            0, context.get_discrete_state(self._sample).get_value()[0])

    def _calc_valid(self, context, output: BasicVector):
        output.SetAtIndex(
            0, context.get_discrete_state(self._sample).get_value()[1])
