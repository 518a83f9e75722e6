"""`frame_live_view`, `fit_camera`: a live 3-D view framed on the flown
area as a replay is, the drone enlarged when it would be a speck."""

from __future__ import annotations

import math

import numpy as np


# Meshcat's camera: a 75 deg vertical field of view; the page's 3-D view
# is about 1.2 times as wide as it is high above a map, 0.7 without one
# (it then fills the left column; a 1600 x 1000 window).
VIEW_FOV_DEG, VIEW_ASPECT, VIEW_ASPECT_NO_MAP = 75.0, 1.2, 0.7


def fit_camera(lower, upper, direction, *, margin: float = 1.1,
               fov_deg: float = VIEW_FOV_DEG, aspect: float = VIEW_ASPECT):
    """(eye, target): looking at the centre of the box [lower, upper]
    from `direction` (target toward eye), at the least distance from
    which every corner of the box is inside the view (times `margin`)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    target = 0.5 * (lower + upper)
    back = np.asarray(direction, float)
    back = back / np.linalg.norm(back)
    forward = -back
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = math.tan(math.radians(fov_deg) / 2)
    tan_h = tan_v * aspect
    need = 0.5
    for corner in np.array(np.meshgrid(*zip(lower, upper))).T.reshape(-1, 3):
        c = corner - target
        depth = float(c @ forward)  # beyond the target: positive
        need = max(need, abs(float(c @ right)) / tan_h - depth,
                   abs(float(c @ up)) / tan_v - depth)
    return target + margin * need * back, target


def frame_live_view(meshcat, lower, upper, *, arm_length: float,
                    direction=None, aspect: float = VIEW_ASPECT) -> float:
    """Points `meshcat`'s camera at the box [lower, upper] as a replay is
    framed (its centre, from the south-west above as
    `uavlab.replay.framing_camera`, or from `direction`, a vector from the
    target toward the eye), as close as the whole box allows
    (`fit_camera`), and returns the scale that makes a drone of
    `arm_length` visible in it (`uavlab.replay.visible_scale`)."""
    from uavlab.replay import framing_camera, visible_scale

    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    if direction is None:
        eye, target = framing_camera(lower, upper)
        direction = eye - target
    eye, target = fit_camera(lower, upper, direction, aspect=aspect)
    meshcat.SetCameraPose(eye, target)
    # the view's width at the target, as a scene's span: the drone's
    # two arms at least 1/15 of it (the page's view is ~500 px wide)
    width = (2.0 * float(np.linalg.norm(eye - target)) * aspect
             * math.tan(math.radians(VIEW_FOV_DEG) / 2))
    return visible_scale(width, arm_length, fraction=1 / 15)
