"""An obstacle memory across SLAM map resets (future work 7.3).

After ``reinit_after_lost_s`` lost, `MonocularSlam` drops its map and
starts a new one: the obstacles it had mapped are forgotten, and the 3-D
distance (`uavlab.systems.vision.obstacle_distance.ObstacleDistance3d`) no longer
sees them. `SparseMapMemory` keeps, in the world frame, the last world-frame
map each SLAM map had while it was metric (``map_valid``: the visual EKF's
``visual_valid``), and passes on those points of earlier maps together with
the current map's points. Frozen points are thinned to one per ``voxel``
(:func:`voxel_thin`) and at most ``max_points`` are kept (the newest maps
first). Their world positions carry the visual EKF's anchoring error at
the time they were frozen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from uavlab.systems.validation import require, require_positive


@dataclass(frozen=True)
class MapMemoryParams:
    """voxel: frozen points kept one per cube of this side [m];
    max_points: frozen points kept at most; rate: update rate [Hz]."""

    voxel: float = 0.05
    max_points: int = 20000
    rate: float = 5.0

    def __post_init__(self):
        require_positive(self, ("voxel", "rate"), finite=True)
        require(self.max_points >= 1, "max_points", "must be >= 1")


def voxel_thin(points: np.ndarray, voxel: float) -> np.ndarray:
    """The first point of every occupied cube of side ``voxel`` (N, 3),
    in their original order; non-finite rows dropped."""
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return p
    keys = np.floor(p / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return p[np.sort(first)]


class SparseMapMemory(LeafSystem):
    """The current sparse map plus the frozen maps before it (module doc).

    .. pydrake_system::
        name: SparseMapMemory
        input_ports:
        - sparse_map
        - map_valid
        - map_info
        output_ports:
        - sparse_map

    ``sparse_map`` in: abstract (N, 3), world, metric (the visual EKF's
    ``map_points_world``); ``map_valid`` (1): 1 while it is metric;
    ``map_info`` (>= 1): the SLAM's, its first entry the map id.
    ``sparse_map`` out: the frozen points of earlier maps, then the
    current map's points.
    """

    def __init__(self, params: MapMemoryParams = MapMemoryParams()):
        super().__init__()
        self._params = params
        self._map = self.DeclareAbstractInputPort(
            "sparse_map", AbstractValue.Make(np.zeros((0, 3))))
        self._valid = self.DeclareVectorInputPort("map_valid", 1)
        self._info = self.DeclareVectorInputPort("map_info", 4)
        # (frozen points, the current map's last metric points, its id)
        self._memory = self.DeclareAbstractState(AbstractValue.Make(
            (np.zeros((0, 3)), np.zeros((0, 3)), -1.0)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / params.rate, 0.0,
                                                    self._update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        self.DeclareAbstractOutputPort(
            "sparse_map", lambda: AbstractValue.Make(np.zeros((0, 3))),
            self._calc)

    @property
    def params(self) -> MapMemoryParams:
        return self._params

    def frozen(self, context) -> np.ndarray:
        return context.get_abstract_state(0).get_value()[0]

    def _update(self, context, state):
        frozen, last, map_id = context.get_abstract_state(0).get_value()
        current_id = float(self._info.Eval(context)[0])
        if current_id != map_id:
            if len(last):
                p = self._params
                frozen = voxel_thin(np.vstack((last, frozen)), p.voxel)[
                    : p.max_points]
            last = np.zeros((0, 3))
        if self._valid.Eval(context)[0] > 0.5:
            points = np.asarray(self._map.Eval(context), float).reshape(-1, 3)
            last = points.copy()
        state.get_mutable_abstract_state(0).set_value(
            (frozen, last, current_id))

    def _calc(self, context, output):
        current = np.asarray(self._map.Eval(context), float).reshape(-1, 3)
        frozen = self.frozen(context)
        output.set_value(np.vstack((frozen, current)) if len(frozen)
                         else current)
