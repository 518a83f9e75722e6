"""Self-contained Meshcat HTML replays of a run, built from its log.

The replay is made after the simulation from the logged signals, so that
recording costs nothing while the diagram runs: `Replay` opens a
`pydrake.geometry.Meshcat`, records transforms at the logged times
(`SetTransform(path, X, time_in_recording)`), publishes the animation and
writes `Meshcat.StaticHtml()`, which plays in any browser without a server.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

GREY = Rgba(0.25, 0.25, 0.28, 1.0)
RED = Rgba(0.85, 0.15, 0.1, 1.0)
BLUE = Rgba(0.1, 0.35, 0.85, 1.0)
GREEN = Rgba(0.1, 0.65, 0.2, 1.0)
ORANGE = Rgba(0.95, 0.55, 0.1, 1.0)


def _rgba(color) -> Rgba:
    return color if isinstance(color, Rgba) else Rgba(*color)


class Replay:
    """A Meshcat scene recorded from logged trajectories."""

    def __init__(self, frames_per_second: float = 30.0):
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.WARNING)  # no "Meshcat listening" line
        try:
            self.meshcat = Meshcat()
        finally:
            drake_log.setLevel(level)
        self.frames_per_second = frames_per_second
        self.meshcat.Delete()
        self.meshcat.SetProperty("/Background", "visible", True)
        self.meshcat.StartRecording(
            frames_per_second=frames_per_second,
            set_visualizations_while_recording=False)

    def _resample(self, t, *arrays):
        """Samples the log at the replay's frame rate (fewer frames)."""
        t = np.asarray(t, float)
        if t.size == 0:
            return t, arrays
        frames = np.arange(t[0], t[-1] + 1e-9, 1.0 / self.frames_per_second)
        idx = np.clip(np.searchsorted(t, frames), 0, t.size - 1)
        return frames, tuple(np.asarray(a)[idx] for a in arrays)

    def add_drone(self, path: str, t, position, rpy, *, arm_length=0.25,
                  body_color=GREY) -> None:
        """A quadrotor of primitives (body, arms, rotors, red nose) flying
        the logged `position` (N×3) and `rpy` (N×3) at times `t`."""
        mc = self.meshcat
        L = float(arm_length)
        mc.SetObject(f"{path}/body", Box(0.4 * L, 0.4 * L, 0.12 * L),
                     _rgba(body_color))
        for i, angle in enumerate((45.0, 135.0, 225.0, 315.0)):
            a = math.radians(angle)
            p = np.array([L * math.cos(a), L * math.sin(a), 0.0])
            arm_rot = RotationMatrix.MakeZRotation(a)
            mc.SetObject(f"{path}/arm{i}", Box(L, 0.06 * L, 0.04 * L),
                         _rgba(body_color))
            mc.SetTransform(f"{path}/arm{i}",
                            RigidTransform(arm_rot, p / 2))
            color = RED if i in (0, 3) else BLUE
            mc.SetObject(f"{path}/rotor{i}", Cylinder(0.45 * L, 0.02 * L),
                         Rgba(color.r(), color.g(), color.b(), 0.6))
            mc.SetTransform(f"{path}/rotor{i}",
                            RigidTransform(p + [0, 0, 0.06 * L]))
        mc.SetObject(f"{path}/nose", Sphere(0.07 * L), RED)
        mc.SetTransform(f"{path}/nose", RigidTransform([0.25 * L, 0, 0]))
        self.add_moving(path, None, t, position, rpy)

    def add_moving(self, path: str, shape, t, position, rpy=None,
                   rgba=ORANGE) -> None:
        """Any `shape` (or an existing path if None) moving along a log."""
        if shape is not None:
            self.meshcat.SetObject(path, shape, _rgba(rgba))
        position = np.asarray(position, float)
        if rpy is None:
            rpy = np.zeros_like(position)
        frames, (pos, ang) = self._resample(t, position, np.asarray(rpy))
        for time, p, a in zip(frames, pos, ang):
            X = RigidTransform(RollPitchYaw(a), p)
            self.meshcat.SetTransform(path, X, float(time))

    def add_trajectory_line(self, path: str, points, rgba=BLUE,
                            width: float = 2.0) -> None:
        """A polyline through `points` (N×3), e.g. the reference or the
        flown path."""
        pts = np.asarray(points, float)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) > 5000:
            pts = pts[:: int(math.ceil(len(pts) / 5000))]
        if len(pts) >= 2:
            self.meshcat.SetLine(path, pts.T.copy(), width, _rgba(rgba))

    def add_box(self, path: str, size, X_W=None, rgba=GREY) -> None:
        """A static box of `size` (3,) at pose `X_W` (a wall, an obstacle)."""
        self.meshcat.SetObject(path, Box(*size), _rgba(rgba))
        if X_W is not None:
            if not isinstance(X_W, RigidTransform):
                X_W = RigidTransform(np.asarray(X_W, float))
            self.meshcat.SetTransform(path, X_W)

    def add_points(self, path: str, points, rgba=GREEN,
                   point_size: float = 0.03) -> None:
        """A static point cloud (N×3), e.g. the sparse SLAM map."""
        pts = np.asarray(points, float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        cloud = PointCloud(len(pts), Fields(BaseField.kXYZs))
        cloud.mutable_xyzs()[:] = pts.T
        self.meshcat.SetObject(path, cloud, point_size, _rgba(rgba))

    def set_camera(self, eye, target) -> None:
        self.meshcat.SetCameraPose(np.asarray(eye, float),
                                   np.asarray(target, float))

    def save(self, html_path) -> Path:
        """Publishes the recording and writes the self-contained HTML."""
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        html_path = Path(html_path)
        html_path.write_text(self.meshcat.StaticHtml())
        return html_path
