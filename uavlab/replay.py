"""Self-contained Meshcat HTML replays of a run, built from its log.

The replay is made after the simulation from the logged signals, so that
recording costs nothing while the diagram runs: `Replay` opens a
`pydrake.geometry.Meshcat`, records transforms at the logged times
(`SetTransform(path, X, time_in_recording)`), publishes the animation and
writes `Meshcat.StaticHtml()`, which plays in any browser without a server.

A replay opens readable: unless the scenario sets a camera, `save` frames
the camera on the bounding box of everything drawn (paths, moving bodies,
points); a drone much smaller than the scene is drawn enlarged (the scale
is said in the replay's controls panel, ``drone drawn x<k>``) so it stays
visible; and the controls panel opens with its Animations folder, so the
timeline (play, pause, time slider) is in view.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatParams,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

from uavlab.station_http import LOOPBACK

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
            self.meshcat = Meshcat(MeshcatParams(host=LOOPBACK))
        finally:
            drake_log.setLevel(level)
        self.frames_per_second = frames_per_second
        self.meshcat.Delete()
        self.meshcat.SetProperty("/Background", "visible", True)
        self._points = []  # (N, 3) arrays: what the camera frames
        self._drones = []  # (path, arm length)
        self._camera_set = False
        self.drone_scale = 1.0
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
        self._drones.append((path, L))
        path_moving, path = path, f"{path}/model"  # model: scalable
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
        self.add_moving(path_moving, None, t, position, rpy)

    def add_moving(self, path: str, shape, t, position, rpy=None,
                   rgba=ORANGE) -> None:
        """Any `shape` (or an existing path if None) moving along a log."""
        if shape is not None:
            self.meshcat.SetObject(path, shape, _rgba(rgba))
        position = np.asarray(position, float)
        self._remember(position)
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
        self._remember(pts)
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
        """An explicit camera (`save` then does not frame one)."""
        self._camera_set = True
        self.meshcat.SetCameraPose(np.asarray(eye, float),
                                   np.asarray(target, float))

    def _remember(self, points) -> None:
        pts = np.asarray(points, float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts):
            self._points.append(np.vstack([pts.min(axis=0),
                                           pts.max(axis=0)]))

    def bounding_box(self):
        """(lower, upper) corners of everything drawn, or None."""
        if not self._points:
            return None
        pts = np.vstack(self._points)
        return pts.min(axis=0), pts.max(axis=0)

    def frame_camera(self, margin: float = 1.1) -> None:
        """Points the camera at the bounding box's centre from the
        south-west, above, far enough to see all of it."""
        box = self.bounding_box()
        if box is None:
            return
        eye, target = framing_camera(*box, margin=margin)
        self.meshcat.SetCameraPose(eye, target)

    def _scale_drones(self) -> None:
        box = self.bounding_box()
        if box is None or not self._drones:
            return
        span = float(np.max(box[1] - box[0]))
        for path, L in self._drones:
            scale = visible_scale(span, L)
            if scale > 1.0:
                self.drone_scale = max(self.drone_scale, scale)
                self.meshcat.SetProperty(f"{path}/model", "scale",
                                         [scale] * 3)

    def save(self, html_path) -> Path:
        """Publishes the recording and writes the self-contained HTML
        (framed, the drone visible, the timeline open)."""
        self._scale_drones()
        if not self._camera_set:
            self.frame_camera()
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        html_path = Path(html_path)
        html = self.meshcat.StaticHtml()
        note = (f"drone drawn x{self.drone_scale:.3g}"
                if self.drone_scale > 1.0 else "")
        html_path.write_text(open_timeline(html, note))
        return html_path


def framing_camera(lower, upper, *, margin: float = 1.1):
    """(eye, target) seeing the box [lower, upper] from the south-west,
    above (Meshcat's camera: a 75 deg vertical field of view)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    target = 0.5 * (lower + upper)
    radius = max(0.5 * float(np.linalg.norm(upper - lower)), 0.5)
    distance = margin * radius / math.tan(math.radians(37.5)) + 0.3
    direction = np.array([-0.55, -0.75, 0.45])
    direction /= np.linalg.norm(direction)
    return target + distance * direction, target


def visible_scale(span: float, arm_length: float,
                  fraction: float = 1 / 40) -> float:
    """How much to enlarge a drone of `arm_length` so that its span (two
    arms) is at least `fraction` of the scene's `span` (1: no change)."""
    size = 2.0 * float(arm_length)
    if not size > 0 or not span > 0:
        return 1.0
    return max(1.0, fraction * span / size)


_OPEN_TIMELINE = """<script>
// uavlab: open the controls with the Animations folder (the timeline)
window.addEventListener("load", function () {
  try {
    viewer.gui.open();
    var folders = viewer.gui.__folders;
    for (var name in folders) {
      if (/animation/i.test(name)) { folders[name].open(); }
    }
    var note = %s;
    if (note) {
      var div = document.createElement("div");
      div.textContent = note;
      div.style.cssText = "position:fixed;left:8px;bottom:8px;" +
        "font:12px sans-serif;color:#333;background:#fffc;padding:2px 6px";
      document.body.appendChild(div);
    }
  } catch (e) { console.warn("uavlab replay:", e); }
});
</script>
"""


def open_timeline(html: str, note: str = "") -> str:
    """Meshcat's static HTML with the controls and timeline opened."""
    import json

    script = _OPEN_TIMELINE % json.dumps(note)
    i = html.rfind("</body>")
    return html[:i] + script + html[i:] if i >= 0 else html + script
