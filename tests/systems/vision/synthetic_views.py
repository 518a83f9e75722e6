"""Synthetic camera views of textured planes, for testing vision without Drake.

Renders a pinhole view (OpenCV camera: x right, y down, z forward) of a few
textured rectangles in the world (z up) by warping each texture with its
plane-to-image homography, far planes first (painter's algorithm). Exact
ground-truth poses make the monocular SLAM testable against a known
trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Camera-in-body rotation of the forward camera: optical axis along body +x,
# image-up along body +z (FORWARD_CAMERA.rpy_BC = (-pi/2, 0, -pi/2),
# uavlab/systems/sensors/cameras.py).
R_BC_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def make_texture(rng: np.random.Generator, size: int = 512) -> np.ndarray:
    """A feature-rich gray texture: random rectangles and disks on noise."""
    import cv2

    tex = (rng.random((size // 8, size // 8)) * 255).astype(np.uint8)
    tex = cv2.resize(tex, (size, size), interpolation=cv2.INTER_CUBIC)
    for _ in range(size // 4):
        x, y = rng.integers(0, size, 2)
        w, h = rng.integers(4, size // 10, 2)
        color = int(rng.integers(0, 256))
        if rng.random() < 0.5:
            cv2.rectangle(tex, (int(x), int(y)), (int(x + w), int(y + h)),
                          color, -1)
        else:
            cv2.circle(tex, (int(x), int(y)), int(w // 2), color, -1)
    return cv2.GaussianBlur(tex, (3, 3), 0)


@dataclass(frozen=True)
class TexturedPlane:
    """Rectangle origin + s*u_extent + r*v_extent, s, r in [0, 1], textured."""

    origin: tuple  # world corner [m]
    u_extent: tuple  # world vector along the texture's columns [m]
    v_extent: tuple  # world vector along the texture's rows [m]
    texture: np.ndarray  # gray uint8

    def corners(self) -> np.ndarray:
        o, u, v = (np.asarray(a, float) for a in
                   (self.origin, self.u_extent, self.v_extent))
        return np.array([o, o + u, o + u + v, o + v])


def room_scene(seed: int = 0) -> list[TexturedPlane]:
    """A wall 3.5 m ahead (+x), a side wall at y = 2, a box face and a floor."""
    rng = np.random.default_rng(seed)
    return [
        TexturedPlane((3.5, 3.0, 0.0), (0, -6.0, 0), (0, 0, 2.5),
                      make_texture(rng, 1024)),
        TexturedPlane((-1.0, 2.0, 0.0), (4.5, 0, 0), (0, 0, 2.5),
                      make_texture(rng, 1024)),
        TexturedPlane((2.3, -0.7, 0.0), (0, -0.8, 0), (0, 0, 1.2),
                      make_texture(rng, 256)),
        TexturedPlane((-1.0, 3.0, 0.0), (4.5, 0, 0), (0, -6.0, 0),
                      make_texture(rng, 1024)),
    ]


def render_view(
    planes: list[TexturedPlane],
    K: np.ndarray,
    R_WC: np.ndarray,
    p_WC: np.ndarray,
    size: tuple[int, int],
    background: int = 0,
) -> np.ndarray:
    """Gray image (H, W) of the planes seen by camera C at pose (R_WC, p_WC).

    size is (width, height). Planes with a corner behind the camera are
    skipped (keep test scenes in front of the camera).
    """
    import cv2

    width, height = size
    image = np.full((height, width), background, dtype=np.uint8)
    R_CW = R_WC.T
    t_CW = -R_CW @ p_WC
    order = sorted(
        planes,
        key=lambda pl: -np.linalg.norm(pl.corners().mean(0) - p_WC),
    )
    for plane in order:
        zc = (plane.corners() @ R_CW.T + t_CW)[:, 2]
        if np.any(zc < 0.05):
            continue
        th, tw = plane.texture.shape
        A = np.column_stack([
            R_CW @ np.asarray(plane.u_extent, float) / tw,
            R_CW @ np.asarray(plane.v_extent, float) / th,
            R_CW @ np.asarray(plane.origin, float) + t_CW,
        ])
        H = K @ A
        cv2.warpPerspective(plane.texture, H / H[2, 2], (width, height),
                            dst=image, flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_TRANSPARENT)
    return image


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), (1.5)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True):
    """Similarity (s, R, t) minimising |dst - (s R src + t)|^2 (Umeyama)."""
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, S, Vt = np.linalg.svd(cov)
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    var_s = (xs ** 2).sum() / len(src)
    s = float(np.trace(np.diag(S) @ D) / var_s) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    return s, R, t
