"""Shortest paths through the known free space of a voxel grid.

The free-space map (`uavlab.systems.vision.free_space.FreeSpaceMap`) knows three
kinds of voxels: carved free, unknown, and (unknown and looked at)
likely occupied. A path is planned only through known free space, "safe
in known free space" (Tordesillas et al., FASTER, IEEE T-RO 2021): a
voxel is *passable* when it is free and the centres of all non-free
voxels (and the outside of the grid) are at least ``clearance`` from its
centre (the hull and the braking filter's stop distance):

    passable(v) = free(v) and EDT_free(v) * voxel >= clearance,

with EDT the Euclidean distance transform (scipy.ndimage); the hull is
flat, so the clearance may be an ellipsoid (``vertical`` up and down).
The passable
voxels are the nodes of a graph, each joined to its 26 neighbours by an
edge of length voxel * |offset| (1, sqrt 2, sqrt 3 voxels), and Dijkstra's
algorithm (scipy.sparse.csgraph: A* without its heuristic, every goal at
once) gives the shortest path from the start to each reachable voxel.
The voxel path is shortened by line-of-sight pruning (string pulling: from
each kept vertex, the farthest later vertex joined to it by a straight
segment whose samples, every half voxel, are all passable), so the path
stays in passable voxels between its vertices.

A drone near unknown space is often within ``clearance`` of it itself,
in no passable voxel: the start is then the nearest passable voxel within
``start_radius`` joined to it by a segment of free voxels (it flies
there first; the braking filter keeps it safe on the way).

`passable`, `voxel_graph`, `search`, `segment_passable`, `prune` and
`plan_path` are the kernels (pure functions of numpy arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# the 13 offsets of one half of the 26-neighbourhood (the other half is
# their negatives: the graph is undirected)
_HALF = np.array([o for o in np.ndindex(3, 3, 3)
                  if (np.array(o) - 1).tolist() > [0, 0, 0]]) - 1


def passable(free: np.ndarray, voxel: float, clearance: float,
             vertical: float | None = None) -> np.ndarray:
    """The passable voxels (bool, the grid's shape): free and at least
    ``clearance`` [m] from every non-free voxel's centre and from the
    grid's outside (module doc); with ``vertical`` (0 < vertical <=
    clearance), the clearance is an ellipsoid, ``vertical`` [m] up and
    down (the hull is flat): the distance along z counts
    clearance / vertical times (the EDT's sampling per axis)."""
    from scipy.ndimage import distance_transform_edt

    free = np.asarray(free, bool)
    if clearance <= 0.0:
        return free.copy()
    scale = 1.0 if vertical is None else clearance / vertical
    padded = np.pad(free, 1, constant_values=False)
    dist = distance_transform_edt(padded, sampling=(
        voxel, voxel, voxel * scale))[1:-1, 1:-1, 1:-1]
    return free & (dist >= clearance - 1e-9)


def voxel_graph(mask: np.ndarray, voxel: float):
    """The sparse (csr) graph of the ``mask`` voxels (flat C-order
    indices of the grid): an edge of length voxel |offset| between every
    two 26-neighbours both in the mask."""
    from scipy.sparse import coo_matrix

    shape = mask.shape
    n = mask.size
    rows, cols, w = [], [], []
    for off in _HALF:
        src = tuple(slice(max(0, -o), s - max(0, o))
                    for o, s in zip(off, shape))
        dst = tuple(slice(max(0, o), s - max(0, -o) if o < 0 else s)
                    for o, s in zip(off, shape))
        both = mask[src] & mask[dst]
        if not both.any():
            continue
        a = np.argwhere(both)
        i = np.ravel_multi_index((a + [s.start for s in src]).T, shape)
        j = np.ravel_multi_index((a + [s.start for s in dst]).T, shape)
        rows.append(i)
        cols.append(j)
        w.append(np.full(len(i), voxel * float(np.linalg.norm(off))))
    if not rows:
        return coo_matrix((n, n)).tocsr()
    i, j, d = (np.concatenate(x) for x in (rows, cols, w))
    return coo_matrix((np.concatenate((d, d)), (np.concatenate((i, j)),
                                                np.concatenate((j, i)))),
                      shape=(n, n)).tocsr()


def search(mask: np.ndarray, voxel: float, start: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """(distance [m] (flat, inf: unreachable), predecessor (flat, -9999:
    none)) of Dijkstra's search over `voxel_graph` from the flat voxel
    index ``start``."""
    from scipy.sparse.csgraph import dijkstra

    graph = voxel_graph(mask, voxel)
    dist, pred = dijkstra(graph, directed=False, indices=int(start),
                          return_predecessors=True)
    return dist, pred


def _path_to(pred: np.ndarray, goal: int) -> list[int]:
    out = [int(goal)]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def segment_passable(mask: np.ndarray, grid, a, b) -> bool:
    """Whether every sample (every half voxel) of the segment a -> b
    (world) lies in a ``mask`` voxel of ``grid``."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / (0.5 * grid.voxel)))
            + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    idx, inside = grid.index(a + s * (b - a))
    return bool(inside.all() and mask[idx[:, 0], idx[:, 1], idx[:, 2]]
                .all())


def prune(points: np.ndarray, mask: np.ndarray, grid) -> np.ndarray:
    """The path ``points`` (K, 3) with the vertices that a straight
    passable segment skips left out (module doc: string pulling); the
    first and last kept."""
    points = np.asarray(points, float)
    if len(points) <= 2:
        return points
    kept = [0]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not segment_passable(mask, grid, points[i],
                                                 points[j]):
            j -= 1
        kept.append(j)
        i = j
    return points[kept]


@dataclass(frozen=True)
class PlannedPath:
    """A path found: its vertices (K, 3) world (the start first), the
    index of the goal reached in the goals given (-1: the reachable voxel
    nearest the first goal) and its length [m]."""

    points: np.ndarray
    goal: int
    length: float


def plan_path(free: np.ndarray, grid, start, goals, clearance: float,
              start_radius: float = 0.6, fallback: bool = False,
              mask: np.ndarray | None = None, toward=None,
              vertical: float | None = None) -> PlannedPath | None:
    """The shortest path through passable voxels (module doc) from the
    world point ``start`` to the first of ``goals`` (M, 3, world, in
    order of preference) whose voxel is passable and reachable; with
    ``fallback``, when none is, to the reachable voxel nearest ``toward``
    (default: the first goal; ``goal`` -1). ``mask``: `passable`'s, when
    the caller has it; ``vertical``: `passable`'s. None when the start has no passable voxel within
    ``start_radius`` joined to it through free voxels, or nothing is
    reachable. The path begins at ``start`` itself and ends at the goal
    (or the fallback voxel's centre)."""
    free = np.asarray(free, bool)
    if mask is None:
        mask = passable(free, grid.voxel, clearance, vertical)
    start = np.asarray(start, float).reshape(3)
    idx, inside = grid.index(start.reshape(1, 3))
    if not inside[0] or not mask.any():
        return None
    s = tuple(idx[0])
    if not mask[s]:
        offsets = grid.ball_offsets(start_radius)
        around, _ = grid.around(start, offsets)
        if len(around) == 0:
            return None
        ok = mask[around[:, 0], around[:, 1], around[:, 2]]
        around = around[ok]
        if len(around) == 0:
            return None
        centres = grid.centres(around)
        order = np.argsort(np.linalg.norm(centres - start, axis=1),
                           kind="stable")
        for k in order:
            if segment_passable(free, grid, start, centres[k]):
                s = tuple(around[k])
                break
        else:
            return None
    flat_start = int(np.ravel_multi_index(s, free.shape))
    dist, pred = search(mask, grid.voxel, flat_start)
    goals = np.asarray(goals, float).reshape(-1, 3)
    gidx, ginside = grid.index(goals)
    target, which = None, -1
    for m in range(len(goals)):
        if not ginside[m]:
            continue
        g = tuple(gidx[m])
        flat = int(np.ravel_multi_index(g, free.shape))
        if mask[g] and math.isfinite(dist[flat]):
            target, which = flat, m
            break
    end = None
    if target is None:
        if toward is None and len(goals):
            toward = goals[0]
        if not fallback or toward is None:
            return None
        reach = np.flatnonzero(np.isfinite(dist))
        if len(reach) == 0:
            return None
        centres = grid.centres(np.stack(np.unravel_index(reach, free.shape),
                                        axis=1))
        gap = np.linalg.norm(centres - np.asarray(toward, float), axis=1)
        target = int(reach[int(np.argmin(gap))])
    else:
        end = goals[which]
    chain = _path_to(pred, target)
    centres = grid.centres(np.stack(np.unravel_index(chain, free.shape),
                                    axis=1))
    pts = np.vstack((start, centres if end is None else
                     np.vstack((centres, end))))
    pts = prune(pts, mask, grid)
    # the first leg (start -> its passable voxel) may cross free voxels
    # that are not passable: keep it as found
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    return PlannedPath(pts, which, length)
