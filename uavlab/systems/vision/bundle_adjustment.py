"""Sparse bundle adjustment of keyframe poses and map points (PTAM's mapper).

Levenberg-Marquardt on the reprojection error with a Huber kernel, the
points eliminated by the Schur complement (block-diagonal 3x3 inverses and a
dense reduced camera system), pose updates R <- exp([dw]x) R, t <- t + dt for
x_C = R x_M + t. Monocular gauge: fixed keyframes, plus (when fewer than two
are fixed) a distance anchor between two keyframe centres that the solution
is rescaled to after each step (PTAM keeps its map scale the same way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavlab.systems.vectors import row_norm


@dataclass
class BundleResult:
    R: np.ndarray  # (C, 3, 3)
    t: np.ndarray  # (C, 3)
    points: np.ndarray  # (P, 3)
    residual_px: np.ndarray  # (n_obs,) final reprojection errors
    initial_cost: float
    final_cost: float
    iterations: int


def _skew(v):
    """[v]x (n, 3, 3) of vectors v (n, 3)."""
    S = np.zeros((len(v), 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -v[:, 2], v[:, 1]
    S[:, 1, 0], S[:, 1, 2] = v[:, 2], -v[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -v[:, 1], v[:, 0]
    return S


def _exp_so3(w):
    """Rodrigues' formula for a batch of rotation vectors (n, 3)."""
    theta = row_norm(w)
    small = theta < 1e-12
    th = np.where(small, 1.0, theta)
    k = w / th[:, None]
    Kx = _skew(k)
    s = np.where(small, 0.0, np.sin(theta))[:, None, None]
    c = np.where(small, 0.0, 1 - np.cos(theta))[:, None, None]
    return np.eye(3)[None] + s * Kx + c * (Kx @ Kx)


def _residuals(K, R, t, X, cam, pt, uv):
    Xc = (R[cam] @ X[pt][:, :, None])[:, :, 0] + t[cam]
    z = Xc[:, 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    u = K[0, 0] * Xc[:, 0] / zs + K[0, 2]
    v = K[1, 1] * Xc[:, 1] / zs + K[1, 2]
    r = np.column_stack((u - uv[:, 0], v - uv[:, 1]))
    r[z <= 0] = 1e3  # behind the camera: a large, bounded residual
    return r, Xc


def _huber_cost(r, delta):
    e = row_norm(r)
    return float(np.where(e <= delta, 0.5 * e ** 2,
                          delta * (e - 0.5 * delta)).sum())


def bundle_adjust(
    K,
    R,
    t,
    points,
    cam,
    pt,
    uv,
    fixed,
    *,
    iterations: int = 6,
    huber_px: float = 2.0,
    scale_anchor: tuple | None = None,
) -> BundleResult:
    """Refine poses (R, t) of the free cameras and the points.

    Args:
        K: 3x3 intrinsics. R (C,3,3), t (C,3): camera poses x_C = R x + t.
        points (P,3); observations cam (n,), pt (n,) and pixels uv (n,2).
        fixed (C,) bool: cameras held constant (at least one).
        scale_anchor: (i, j, distance): after every step the solution is
            rescaled about camera i's centre (i fixed) so |c_i - c_j| equals
            distance; use it when fewer than two cameras are fixed.
    """
    K = np.asarray(K, float)
    R = np.array(R, float)
    t = np.array(t, float)
    X = np.array(points, float)
    cam = np.asarray(cam, np.int64)
    pt = np.asarray(pt, np.int64)
    uv = np.asarray(uv, float)
    fixed = np.asarray(fixed, bool)
    if not fixed.any():
        raise ValueError("bundle_adjust needs at least one fixed camera")
    C, P, n = len(R), len(X), len(cam)
    free = np.flatnonzero(~fixed)
    slot = -np.ones(C, np.int64)
    slot[free] = np.arange(len(free))
    F = len(free)
    fx, fy = K[0, 0], K[1, 1]

    r, Xc = _residuals(K, R, t, X, cam, pt, uv)
    cost0 = cost = _huber_cost(r, huber_px)
    obs_free = slot[cam] >= 0
    fc = slot[cam[obs_free]]
    pf = pt[obs_free]
    lam = 1e-3
    it = 0
    eye3 = np.eye(3)[None]
    eye6 = np.eye(6)[None]
    for it in range(1, iterations + 1):
        e = row_norm(r)
        w = np.sqrt(np.where(e <= huber_px, 1.0,
                             huber_px / np.maximum(e, 1e-12)))
        z = np.where(np.abs(Xc[:, 2]) < 1e-9, 1e-9, Xc[:, 2])
        dproj = np.zeros((n, 2, 3))
        dproj[:, 0, 0] = fx / z
        dproj[:, 0, 2] = -fx * Xc[:, 0] / z ** 2
        dproj[:, 1, 1] = fy / z
        dproj[:, 1, 2] = -fy * Xc[:, 1] / z ** 2
        dproj *= w[:, None, None]
        rw = (r * w[:, None])[:, :, None]
        RX = Xc - t[cam]
        Jp = dproj @ R[cam]  # (n,2,3)
        Jc = np.concatenate((-dproj @ _skew(RX), dproj), axis=2)  # (n,2,6)
        JpT = Jp.transpose(0, 2, 1)
        V = _accumulate(pt, JpT @ Jp, P)
        gp = _accumulate(pt, (JpT @ rw)[:, :, 0], P)
        Jc_free = Jc[obs_free]
        JcT = Jc_free.transpose(0, 2, 1)
        U = _accumulate(fc, JcT @ Jc_free, F)
        gc = _accumulate(fc, (JcT @ rw[obs_free])[:, :, 0], F)
        Wn = JcT @ Jp[obs_free]  # (m,6,3)
        if F:
            # W = J_c^T J_p as a dense (6F, 3P) table (a camera sees a
            # point at most once); it does not depend on lambda
            Wt = np.zeros((F, 6, P, 3))
            Wt[fc, :, pf, :] = Wn
            Wt = Wt.reshape(6 * F, 3 * P)
        while True:
            Vd = V + lam * (eye3 * V) + 1e-9 * eye3
            Vinv = np.linalg.inv(Vd)
            Ud = U + lam * (eye6 * U) + 1e-9 * eye6
            if F:
                # Schur complement S = U - W V^-1 W^T with dense (6F, 3P)
                # tables, Y = W V^-1 like W
                Yn = Wn @ Vinv[pf]
                Yt = np.zeros((F, 6, P, 3))
                Yt[fc, :, pf, :] = Yn
                Yt = Yt.reshape(6 * F, 3 * P)
                # einsum, not BLAS: a threaded dgemm of this shape costs
                # several times more CPU on a loaded 2-core machine
                S = -np.einsum("ik,jk->ij", Yt, Wt)
                for k in range(F):
                    S[6 * k:6 * k + 6, 6 * k:6 * k + 6] += Ud[k]
                rhs = -(gc.ravel() - Yt @ gp.ravel())
                try:
                    dc = np.linalg.solve(S, rhs).reshape(F, 6)
                except np.linalg.LinAlgError:
                    lam *= 10
                    if lam > 1e6:
                        break
                    continue
                Wt_dc = (dc.ravel() @ Wt).reshape(P, 3)
            else:
                dc = np.zeros((0, 6))
                Wt_dc = np.zeros((P, 3))
            dp = (Vinv @ (-gp - Wt_dc)[:, :, None])[:, :, 0]
            R_new, t_new = R.copy(), t.copy()
            if F:
                R_new[free] = _exp_so3(dc[:, :3]) @ R[free]
                t_new[free] = t[free] + dc[:, 3:]
            X_new = X + dp
            if scale_anchor is not None:
                R_new, t_new, X_new = _rescale(R_new, t_new, X_new,
                                               scale_anchor)
            r_new, Xc_new = _residuals(K, R_new, t_new, X_new, cam, pt, uv)
            cost_new = _huber_cost(r_new, huber_px)
            if cost_new < cost:
                R, t, X, r, Xc, cost = (R_new, t_new, X_new, r_new, Xc_new,
                                        cost_new)
                lam = max(lam / 3, 1e-7)
                break
            lam *= 5
            if lam > 1e6:
                break
        if lam > 1e6:
            break
    return BundleResult(R, t, X, row_norm(r), cost0, cost, it)


def _accumulate(index, values, size):
    """sum of values (n, ...) per index (n,) into (size, ...) (bincount)."""
    shape = values.shape[1:]
    flat = values.reshape(len(values), -1)
    out = np.empty((size, flat.shape[1]))
    for k in range(flat.shape[1]):
        out[:, k] = np.bincount(index, weights=flat[:, k], minlength=size)
    return out.reshape((size,) + shape)


def _rescale(R, t, X, anchor):
    i, j, distance = anchor
    c = -np.einsum("nji,nj->ni", R, t)  # centres -R^T t
    d = np.linalg.norm(c[j] - c[i])
    if d < 1e-12:
        return R, t, X
    k = distance / d
    c_new = c[i] + k * (c - c[i])
    t_new = -np.einsum("nij,nj->ni", R, c_new)
    return R, t_new, c[i] + k * (X - c[i])
