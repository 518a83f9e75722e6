"""Arc length along a polyline path (K, 3): the cumulative lengths
s_0 = 0, s_i = s_{i-1} + |P_i - P_{i-1}|, the point and unit tangent at
arc length s (linear between vertices, clamped to [0, s_K]), and the arc
length of the nearest point of the path to a given point (the
projection on each segment, clipped to it)."""

from __future__ import annotations

import numpy as np


def arc_lengths(points) -> np.ndarray:
    """s_i (K,) of the vertices (module doc)."""
    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) == 0:
        return np.zeros(0)
    return np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(
        P, axis=0), axis=1))))


def point_at(points, s: float) -> tuple[np.ndarray, np.ndarray]:
    """(point (3), unit tangent (3); zeros on a path of no length) at arc
    length ``s`` (clamped)."""
    P = np.asarray(points, float).reshape(-1, 3)
    L = arc_lengths(P)
    if len(P) == 1 or L[-1] <= 0.0:
        return P[0].copy(), np.zeros(3)
    s = float(np.clip(s, 0.0, L[-1]))
    i = int(np.clip(np.searchsorted(L, s, side="right") - 1, 0, len(P) - 2))
    while i < len(P) - 2 and L[i + 1] - L[i] <= 0.0:
        i += 1
    seg = L[i + 1] - L[i]
    d = P[i + 1] - P[i]
    if seg <= 0.0:
        return P[i + 1].copy(), np.zeros(3)
    return P[i] + (s - L[i]) / seg * d, d / seg


def project(points, x) -> float:
    """The arc length of the path's point nearest ``x`` (3)."""
    P = np.asarray(points, float).reshape(-1, 3)
    x = np.asarray(x, float).reshape(3)
    L = arc_lengths(P)
    if len(P) == 1:
        return 0.0
    a, d = P[:-1], np.diff(P, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    u = np.where(dd > 0, np.einsum("ij,ij->i", x - a, d)
                 / np.where(dd > 0, dd, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    gap = np.linalg.norm(a + u[:, None] * d - x, axis=1)
    k = int(np.argmin(gap))
    return float(L[k] + u[k] * (L[k + 1] - L[k]))
