"""Free space carved from the monocular SLAM's lines of sight.

A sparse map holds only the points the SLAM could triangulate: an obstacle
seen head-on, at the focus of expansion, or with too little texture, has
none, and a filter that brakes only for map points flies into it (future
work 7.3, measured in the cluttered world: the obstacles struck held no map
point). What the map does tell is where the camera has seen through: every
map point found in a frame was seen along the segment from the camera
centre c to the point X, so that segment is free space (a static room).
An obstacle without points still hides the points behind it, so no line of
sight crosses it.

The flight volume (a geofence: the room's bounding box) is cut into
voxels of edge ``voxel``, all unknown at first. At ``rate`` the last
frame's lines of sight carve the voxels their samples fall in, from c to
``end_margin`` short of X (the point's own surface stays unknown) and no
farther than ``max_length``:

    free(v) = 1 if some sample c + s (X - c) / |X - c|, 0 <= s <=
              min(|X - c| - end_margin, max_length), lies in v,

and the ball of ``start_radius`` around the drone's estimated position at
the first update is free (it takes off there). The drone's later
positions are not marked free: a drone held at the edge of the known space
would otherwise carve its own way into the unknown as it creeps. The
output, computed at each update, is the centres of the unknown voxels
within ``range`` of the estimate (all of them within
``dense_radius``, farther only the frontier: those with a free face
neighbour; the ones behind are farther in the same direction and never
bind first): the braking-distance filter
(`uavlab.systems.controllers.approach_limit.ApproachLimit`, ``unknown_points``)
then lets the drone into unknown space only as fast as it could still stop
short of it, so it flies where it has seen. Nothing is reported before the
first carve (nothing seen yet: flying blind, as without this map).

With the camera's model (intrinsics, image size, mount), a voxel also
counts as observed once it lay in a carved view's frustum, within the
view's farthest point: an unknown voxel that was observed was looked at
and not seen through (occluded: likely an obstacle), one never observed
was never looked at (beside, above, below and behind the drone: a forward
camera sees a cone). The two are output apart (``unknown_points``,
``unobserved_points``) so that the braking filter may treat them apart.

Lines of sight come in the estimate's frame (the visual EKF's
``view_points_world``), so a view is carved where the estimate puts it;
voxels already carved stay where they were when the map's registration
changes later (a reset or re-anchored map keeps the earlier carving); a
view with fewer than ``min_rays`` points (a weak
track) is not carved, nor one while ``map_valid`` is 0.

`VoxelGrid`, `carve_lines_of_sight`, `mark_observed`, `mark_ball`,
`unknown_indices` (`near_offsets`) and `unknown_within` are the kernels;
`FreeSpaceMap` is the Drake system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw
from pydrake.systems.framework import LeafSystem

from uavlab.systems.validation import require
from uavlab.systems.vectors import row_norm


@dataclass(frozen=True)
class FreeSpaceParams:
    """The carved free-space map (module doc).

    voxel: edge of a voxel [m].
    end_margin: a line of sight is carved to this short of its point [m].
    max_length: nor farther than this from the camera [m] (a far point's
        depth is the least certain).
    start_radius: the ball around the estimated position at the first
        update (the take-off place) marked free [m].
    range: unknown voxels within this of the estimate are output [m]
        (the braking filter's 2 m and the way flown between updates).
    dense_radius: within this every unknown voxel is output, farther only
        the frontier [m].
    min_rays: a view with fewer points is not carved.
    rate: carving rate [Hz].
    enabled: False: nothing carved, nothing output.
    """

    voxel: float = 0.15
    _BOUNDS = {"voxel": (0.05, 5.0)}  # uavlab.config: bounds [m]
    end_margin: float = 0.3
    max_length: float = 5.0
    start_radius: float = 0.6
    range: float = 2.3
    dense_radius: float = 0.8
    min_rays: int = 20
    rate: float = 10.0
    enabled: bool = True

    def __post_init__(self):
        for name in ("voxel", "max_length", "range", "rate"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, "must be > 0")
        for name in ("end_margin", "start_radius", "dense_radius"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name,
                    "must be >= 0 m")
        require(self.min_rays >= 1, "min_rays", "must be >= 1")


@dataclass(frozen=True)
class VoxelGrid:
    """An axis-aligned grid: voxel (i, j, k) spans lower + voxel [i, i+1)
    x [j, j+1) x [k, k+1)."""

    lower: tuple[float, float, float]
    voxel: float
    shape: tuple[int, int, int]

    @classmethod
    def from_bounds(cls, lower, upper, voxel: float) -> "VoxelGrid":
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        require(lo.shape == (3,) and hi.shape == (3,) and np.all(hi > lo),
                "bounds", "must be lower (3) < upper (3) [m]")
        shape = np.maximum(np.ceil((hi - lo) / voxel).astype(int), 1)
        return cls(tuple(lo), float(voxel), tuple(int(n) for n in shape))

    def index(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(idx (N, 3) int, inside (N,) bool) of world points (N, 3)."""
        p = np.asarray(points, float).reshape(-1, 3)
        idx = np.floor((p - np.asarray(self.lower)) / self.voxel)
        inside = np.all(np.isfinite(idx), axis=1) & np.all(
            (idx >= 0) & (idx < np.asarray(self.shape)), axis=1)
        return np.where(inside[:, None], idx, 0).astype(int), inside

    def centres(self, idx) -> np.ndarray:
        """World centres (N, 3) of voxels idx (N, 3)."""
        return np.asarray(self.lower) + (np.asarray(idx) + 0.5) * self.voxel

    def around(self, position, offsets: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """(indices (M, 3), kept (len(offsets),) bool): the voxels at
        ``offsets`` around the voxel of ``position`` that lie in the grid,
        and which offsets they are; none when the position is outside the
        grid or not finite."""
        idx, inside = self.index(np.asarray(position, float).reshape(1, 3))
        if not inside[0]:
            return np.zeros((0, 3), int), np.zeros(len(offsets), bool)
        around = idx[0] + offsets
        kept = np.all((around >= 0) & (around < np.asarray(self.shape)),
                      axis=1)
        return around[kept], kept

    def ball_offsets(self, radius: float) -> np.ndarray:
        """Index offsets (M, 3) of the voxels whose centres lie within
        ``radius`` of a voxel's centre."""
        n = int(math.ceil(radius / self.voxel))
        r = np.arange(-n, n + 1)
        off = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
        return off[np.linalg.norm(off * self.voxel, axis=1) <= radius]


def carve_lines_of_sight(free: np.ndarray, grid: VoxelGrid, centre,
                         points, end_margin: float, max_length: float
                         ) -> int:
    """Marks free (in place) the voxels of every segment centre -> point,
    stopped ``end_margin`` short of the point and at ``max_length``,
    sampled every half voxel (module doc). Returns how many were newly
    freed."""
    c = np.asarray(centre, float).reshape(3)
    X = np.asarray(points, float).reshape(-1, 3)
    X = X[np.all(np.isfinite(X), axis=1)]
    if not np.all(np.isfinite(c)) or len(X) == 0:
        return 0
    r = X - c
    dist = row_norm(r)
    length = np.minimum(dist - end_margin, max_length)
    keep = length > 0
    if not keep.any():
        return 0
    u = r[keep] / dist[keep, None]
    length = length[keep]
    step = 0.5 * grid.voxel
    counts = np.floor(length / step).astype(int) + 1
    ray = np.repeat(np.arange(len(u)), counts)
    # the sample number along its own ray: 0 .. counts-1
    s = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts,
                                             counts)) * step
    samples = c + u[ray] * s[:, None]
    idx, inside = grid.index(samples)
    idx = idx[inside]
    before = int(free.sum())
    free[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return int(free.sum()) - before


def mark_ball(free: np.ndarray, grid: VoxelGrid, centre,
              offsets: np.ndarray) -> None:
    """Marks free (in place) the voxels at ``offsets`` (`ball_offsets`)
    around the voxel of ``centre``."""
    around, _ = grid.around(centre, offsets)
    free[around[:, 0], around[:, 1], around[:, 2]] = True


def unknown_indices(free: np.ndarray, grid: VoxelGrid, position,
                    offsets: np.ndarray, all_within: float = math.inf,
                    near: np.ndarray | None = None) -> np.ndarray:
    """Indices (M, 3) of the unknown voxels of the flight volume at
    ``offsets`` (`ball_offsets` of the range) around ``position``: those
    within ``all_within`` [m] of it, and farther only the frontier (an
    unknown voxel with a free face neighbour: one behind it, seen from a
    drone in free space, is farther in the same direction and never binds
    first); none when the position is outside the volume or not
    finite. ``near``: `near_offsets` (offsets, all_within), when the
    caller keeps it."""
    around, kept = grid.around(position, offsets)
    unknown = ~free[around[:, 0], around[:, 1], around[:, 2]]
    if not math.isinf(all_within):
        if near is None:
            near = near_offsets(grid, offsets, all_within)
        far = unknown & ~near[kept]
        # a face neighbour of a far unknown voxel, in a grid padded with
        # unknown voxels (outside the volume: never free)
        padded = np.pad(free, 1).ravel()
        nx, ny, nz = (n + 2 for n in grid.shape)
        flat = np.ravel_multi_index((around[far] + 1).T, (nx, ny, nz))
        frontier = np.zeros(len(flat), bool)
        for step in (ny * nz, nz, 1):
            frontier |= padded[flat - step] | padded[flat + step]
        unknown[np.flatnonzero(far)[~frontier]] = False
    return around[unknown]


def near_offsets(grid: VoxelGrid, offsets: np.ndarray, within: float
                 ) -> np.ndarray:
    """Mask of the ``offsets`` (M, 3) whose voxel centres lie within
    ``within`` [m] of the central one's."""
    return np.linalg.norm(offsets, axis=1) * grid.voxel <= within


def unknown_within(free: np.ndarray, grid: VoxelGrid, position,
                   offsets: np.ndarray, all_within: float = math.inf,
                   include: np.ndarray | None = None) -> np.ndarray:
    """Centres (M, 3) of `unknown_indices`' voxels, only those where
    ``include`` (a grid of bool) is True when given; (0, 3) when the
    position is outside the volume or not finite."""
    idx = unknown_indices(free, grid, position, offsets, all_within)
    if include is not None:
        idx = idx[include[idx[:, 0], idx[:, 1], idx[:, 2]]]
    return grid.centres(idx)


def mark_observed(observed: np.ndarray, grid: VoxelGrid, camera_centre,
                  R_WC, K, size, depth: float) -> None:
    """Marks observed (in place) the voxels whose centres lie in the
    camera's view: in front of it within ``depth`` [m] and projecting
    into the ``size`` (width, height) image of intrinsics ``K``; camera
    centre and orientation R_WC in the world (camera z forward). Only the
    voxels in the bounding box of the view's frustum (the camera centre
    and the image corners at ``depth``) are projected."""
    c = np.asarray(camera_centre, float).reshape(3)
    R = np.asarray(R_WC, float)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(R))
            and math.isfinite(depth) and depth > 1e-3):
        return
    fx, fy, cx, cy = K[0][0], K[1][1], K[0][2], K[1][2]
    w, h = size
    corners = np.array([[(u - cx) / fx, (v - cy) / fy, 1.0]
                        for u in (0, w) for v in (0, h)]) * depth
    box = np.vstack((c, c + corners @ R.T))
    lower = np.asarray(grid.lower)
    # voxel i's centre lower + (i + 1/2) voxel within the box, one spare
    lo = np.floor((box.min(0) - lower) / grid.voxel - 0.5).astype(int)
    hi = np.ceil((box.max(0) - lower) / grid.voxel - 0.5).astype(int) + 1
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, grid.shape)
    if np.any(hi <= lo):
        return
    # x_C = R^T (x - c), one axis of the block at a time (broadcast)
    d = [lower[a] + (np.arange(lo[a], hi[a]) + 0.5) * grid.voxel - c[a]
         for a in range(3)]
    x_C = [d[0][:, None, None] * R[0, j] + d[1][None, :, None] * R[1, j]
           + d[2][None, None, :] * R[2, j] for j in range(3)]
    z = x_C[2]
    ahead = (z > 1e-3) & (z <= depth)
    zs = np.where(ahead, z, 1.0)
    u = fx * x_C[0] / zs + cx
    v = fy * x_C[1] / zs + cy
    seen = ahead & (u >= 0) & (u <= w) & (v >= 0) & (v <= h)
    observed[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] |= seen


@dataclass
class FreeSpaceState:
    """The carved grid (True: free), the observed grid (True: in a carved
    view's frustum; all True without a camera model), whether anything
    was carved, whether the take-off ball was marked, and the unknown
    voxels' centres near the estimate at the last update: observed
    (``unknown``) and never observed (``unobserved``)."""

    free: np.ndarray
    observed: np.ndarray
    carved: bool = False
    started: bool = False
    unknown: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    unobserved: np.ndarray = field(
        default_factory=lambda: np.zeros((0, 3)))

    def __deepcopy__(self, memo):
        return FreeSpaceState(self.free.copy(), self.observed.copy(),
                              self.carved, self.started, self.unknown,
                              self.unobserved)


class FreeSpaceMap(LeafSystem):
    """Free space carved from the SLAM's lines of sight (module doc).

    .. pydrake_system::
        name: FreeSpaceMap
        input_ports:
        - view_points
        - estimated_state
        - map_valid (optional)
        output_ports:
        - unknown_points
        - unobserved_points
        - free_space
        - free_voxels

    ``view_points``: abstract (1 + N, 3) world, the camera centre then the
    points seen in the last frame (the visual EKF's ``view_points_world``);
    ``estimated_state`` (12): the position; ``map_valid`` (1; unconnected:
    valid). ``unknown_points``: abstract (M, 3), the centres of the unknown
    voxels within ``range`` of the estimate at the last update (empty
    before the first carve). With ``camera`` (a
    `uavlab.systems.sensors.cameras.CameraParams`: intrinsics, image size and
    mount), a voxel counts as observed once it lay in a carved view's
    frustum (the estimate's attitude and the mount give the camera's
    orientation; within the view's farthest point and ``max_length``):
    ``unknown_points`` then holds the observed unknown voxels (seen and
    not crossed: occluded, likely an obstacle) and ``unobserved_points``
    the never observed ones (never looked at: beside, above, below and
    behind the drone); without it every unknown voxel is in
    ``unknown_points``. ``free_space`` (2): the free share of the flight
    volume and the number of unknown voxels output (both kinds).
    ``free_voxels``: abstract bool array of the grid's shape, True where
    carved free (the planner's map, `uavlab.systems.planning.local_planner`;
    read only). All are held between updates (the state's).
    """

    def __init__(self, params: FreeSpaceParams, lower, upper, camera=None):
        super().__init__()
        self._params = params
        self._camera = camera
        self.grid = VoxelGrid.from_bounds(lower, upper, params.voxel)
        if camera is not None:
            self._K = camera.intrinsic_matrix()
            self._size = (camera.width, camera.height)
            self._R_BC = RollPitchYaw(*camera.rpy_BC).ToRotationMatrix() \
                .matrix()
        self._start = self.grid.ball_offsets(params.start_radius)
        self._near = self.grid.ball_offsets(params.range)
        self._dense = near_offsets(self.grid, self._near, params.dense_radius)
        self._view = self.DeclareAbstractInputPort(
            "view_points", AbstractValue.Make(np.zeros((0, 3))))
        self._state_in = self.DeclareVectorInputPort("estimated_state", 12)
        self._map_valid = self.DeclareVectorInputPort("map_valid", 1)
        self._grid_state = self.DeclareAbstractState(AbstractValue.Make(
            FreeSpaceState(np.zeros(self.grid.shape, bool),
                           np.full(self.grid.shape, camera is None))))
        if params.enabled:
            self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / params.rate,
                                                        0.0, self._update)
            self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        deps = {self.abstract_state_ticket(self._grid_state)}
        self.DeclareAbstractOutputPort(
            "unknown_points", lambda: AbstractValue.Make(np.zeros((0, 3))),
            lambda c, o: o.set_value(self.space(c).unknown),
            prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "unobserved_points", lambda: AbstractValue.Make(np.zeros((0, 3))),
            lambda c, o: o.set_value(self.space(c).unobserved),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("free_space", 2, self._calc_summary,
                                     prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "free_voxels", lambda: AbstractValue.Make(
                np.zeros(self.grid.shape, bool)),
            lambda c, o: o.set_value(self.space(c).free),
            prerequisites_of_calc=deps)

    @property
    def params(self) -> FreeSpaceParams:
        return self._params

    def space(self, context) -> FreeSpaceState:
        return context.get_abstract_state(self._grid_state).get_value()

    def _update(self, context, state):
        s = state.get_mutable_abstract_state(self._grid_state).get_value()
        p = self._params
        valid = (not self._map_valid.HasValue(context)
                 or self._map_valid.Eval(context)[0] > 0.5)
        view = np.asarray(self._view.Eval(context), float).reshape(-1, 3)
        x = self._state_in.Eval(context)
        if valid and len(view) - 1 >= p.min_rays:
            carve_lines_of_sight(s.free, self.grid, view[0], view[1:],
                                 p.end_margin, p.max_length)
            s.carved = True
            if self._camera is not None and np.all(np.isfinite(x[3:6])):
                R_WC = RollPitchYaw(x[3:6]).ToRotationMatrix().matrix() \
                    @ self._R_BC
                depth = min(p.max_length, float(np.max(row_norm(
                    view[1:] - view[0]))))
                mark_observed(s.observed, self.grid, view[0], R_WC, self._K,
                              self._size, depth)
        position = x[0:3]
        if not s.started and np.all(np.isfinite(position)):
            mark_ball(s.free, self.grid, position, self._start)
            s.started = True
        if s.carved:
            idx = unknown_indices(s.free, self.grid, position, self._near,
                                  p.dense_radius, self._dense)
            seen = s.observed[idx[:, 0], idx[:, 1], idx[:, 2]]
            s.unknown = self.grid.centres(idx[seen])
            s.unobserved = self.grid.centres(idx[~seen])
        state.get_mutable_abstract_state(self._grid_state).set_value(s)

    def _calc_summary(self, context, output):
        s = self.space(context)
        output.SetFromVector([float(s.free.mean()), float(
            len(s.unknown) + len(s.unobserved))])
