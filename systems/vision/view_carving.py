"""Free space carved between the lines of sight of one view (a mesh of
the image's features).

`systems.vision.free_space` carves the segment from the camera centre c
to every map point X seen: a tube one voxel wide per point. Between the
tubes the space stays unknown, and a view of a textured room leaves a
sieve of unknown voxels ahead of the drone (measured in the cluttered
world: at the flight level the carved voxels are isolated dots, and the
braking filter holds the drone before the gaps). The features of one
frame are meshed instead, as FLaME does for a MAV's obstacle avoidance
(Greene and Roy, "FLaME: Fast Lightweight Mesh Estimation using Variational
Smoothing on Delaunay Graphs", ICCV 2017): the points' projections
(u_i, v_i) are triangulated (Delaunay) in the image, and the surface seen
through a triangle is taken as the plane of its three points. A point x
(camera frame depth z(x) along the optical axis, projection q(x)) lies in
front of that surface, so in free space, when

    q(x) in triangle T = (i, j, k),   z(x) <= min(z_i, z_j, z_k) - margin,

(depth is linear over a plane, so no point of the flat triangle is nearer
than its nearest vertex), and |x - c| <= max_length. An obstacle seen
through a triangle has features of its own, which split the triangle and
bound the depth; one without features but wider in the image than a
triangle's edge hides the features behind it, so no triangle spans it.
Triangles with an image edge longer than ``max_edge`` pixels are not
carved (a feature-less obstacle narrower than that could hide in one:
a 10 cm pole spans 36 px at 1 m for the forward camera's fx 356).

`carve_view_triangles` is the kernel (vectorised: the voxels of the
view's frustum box are projected at once and looked up in the
triangulation).
"""

from __future__ import annotations

import numpy as np


def view_triangles(uv: np.ndarray, max_edge: float):
    """(triangulation, its triangles (T, 3) point indices, mask of those
    with every image edge <= ``max_edge`` [px]) of the image points ``uv``
    (N, 2): Delaunay (matplotlib.tri, whose trapezoid-map point location
    answers a query in O(log T) without the linear algebra of scipy's
    ``find_simplex``: measured 2.5 s for its first call on a loaded
    machine), or None with fewer than 3 points or all on a line."""
    import matplotlib.tri as mtri

    if len(uv) < 3:
        return None
    try:
        tri = mtri.Triangulation(uv[:, 0], uv[:, 1])
    except (RuntimeError, ValueError):
        return None
    s = tri.triangles
    if len(s) == 0:
        return None
    edge = np.stack([np.linalg.norm(uv[s[:, a]] - uv[s[:, b]], axis=1)
                     for a, b in ((0, 1), (1, 2), (2, 0))], axis=1)
    return tri, s, edge.max(axis=1) <= max_edge


def carve_view_triangles(free: np.ndarray, grid, camera_centre, R_WC, K,
                         size, points, end_margin: float,
                         max_length: float, max_edge: float) -> int:
    """Marks free (in place) the voxels of ``grid`` whose centres lie in
    front of the view's feature mesh (module doc): camera centre and
    orientation R_WC (camera z forward) in the world, intrinsics ``K``,
    image ``size`` (width, height), the view's world ``points`` (N, 3).
    Returns how many voxels were newly freed."""
    c = np.asarray(camera_centre, float).reshape(3)
    R = np.asarray(R_WC, float).reshape(3, 3)
    X = np.asarray(points, float).reshape(-1, 3)
    X = X[np.all(np.isfinite(X), axis=1)]
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(R))) or len(X) < 3:
        return 0
    fx, fy, cx, cy = K[0][0], K[1][1], K[0][2], K[1][2]
    P = (X - c) @ R  # camera frame: x_C = R^T (X - c)
    ahead = P[:, 2] > 1e-3
    P = P[ahead]
    if len(P) < 3:
        return 0
    uv = np.column_stack((fx * P[:, 0] / P[:, 2] + cx,
                          fy * P[:, 1] / P[:, 2] + cy))
    found = view_triangles(uv, max_edge)
    if found is None:
        return 0
    tri, simplices, ok = found
    zmin = P[simplices, 2].min(axis=1) - end_margin
    ok = ok & (zmin > 0.0)
    if not ok.any():
        return 0
    depth = min(max_length, float(zmin[ok].max()))
    # the frustum's box: the centre and the image corners at that depth
    w, h = size
    corners = np.array([[(u - cx) / fx, (v - cy) / fy, 1.0]
                        for u in (0, w) for v in (0, h)]) * depth
    box = np.vstack((c, c + corners @ R.T))
    lower = np.asarray(grid.lower)
    lo = np.maximum(np.floor((box.min(0) - lower) / grid.voxel - 0.5)
                    .astype(int), 0)
    hi = np.minimum(np.ceil((box.max(0) - lower) / grid.voxel - 0.5)
                    .astype(int) + 1, grid.shape)
    if np.any(hi <= lo):
        return 0
    axes = [lower[a] + (np.arange(lo[a], hi[a]) + 0.5) * grid.voxel - c[a]
            for a in range(3)]
    d = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    x_C = d @ R
    z = x_C[:, 2]
    near = (z > 1e-3) & (z <= depth) & (np.einsum("ij,ij->i", d, d)
                                         <= max_length * max_length)
    if not near.any():
        return 0
    sel = np.flatnonzero(near)
    q = np.column_stack((fx * x_C[sel, 0] / z[sel] + cx,
                         fy * x_C[sel, 1] / z[sel] + cy))
    simplex = np.asarray(tri.get_trifinder()(q[:, 0], q[:, 1]))
    inside = simplex >= 0
    sel, simplex = sel[inside], simplex[inside]
    keep = ok[simplex] & (z[sel] <= zmin[simplex])
    sel = sel[keep]
    if len(sel) == 0:
        return 0
    n = hi - lo
    idx = np.stack(np.unravel_index(sel, tuple(n)), axis=1) + lo
    before = int(np.count_nonzero(free[idx[:, 0], idx[:, 1], idx[:, 2]]))
    free[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return len(idx) - before
