"""The AR.Drone's two cameras as Drake RgbdSensors rendered by VTK (EGL).

Lenses (Parrot AR.Drone 2.0 specifications):

* forward camera: HD sensor with a 92 deg *diagonal* wide-angle lens, streamed
  at 640x360 (16:9) and 30 Hz;
* downward (vertical) camera: QVGA 320x240 at 60 Hz with a 64 deg diagonal
  lens.

Drake's ``CameraInfo(width, height, fov_y)`` takes the *vertical* field of
view. For a pinhole with square pixels the focal length in pixels is
``f = (diag_px / 2) / tan(fov_diag / 2)`` with ``diag_px = hypot(w, h)``, and
``fov_y = 2 atan(h / (2 f))``. This gives

* forward: f = 354.6 px, fov_y = 53.8 deg (fov_x = 84.1 deg);
* downward: f = 320.1 px, fov_y = 41.1 deg (fov_x = 53.1 deg).

The wide-angle lens's radial distortion is not modelled (the renderer is an
ideal pinhole), as PTAM and tum_ardrone rectify the image first.

Camera frame C (Drake's convention): +z along the optical axis, +x to the
image right, +y to the image bottom. Pixel (u, v) of a point ``p_C`` is
``u = fx x/z + cx``, ``v = fy y/z + cy`` with ``cx = w/2 - 0.5`` ... see
:func:`project`. Mounts on the body frame B (x forward, y left, z up):

* forward camera looks along body +x, image up = body +z:
  ``X_BC = RigidTransform(RollPitchYaw(-pi/2, 0, -pi/2), p_BC)``;
* downward camera looks along body -z, image up = body +x:
  ``X_BC = RigidTransform(RollPitchYaw(pi, 0, -pi/2), p_BC)``.

Typical use::

    add_renderer(scene_graph)
    drone = add_drone_geometry(builder, scene_graph,
                               plant.GetOutputPort("state"))
    camera = add_camera(builder, scene_graph, drone.frame_id, FORWARD_CAMERA)
    camera.color_image_output_port()   # ImageRgba8U at 30 Hz
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold
from pydrake.systems.sensors import (
    CameraInfo,
    ImageRgba8U,
    RgbdSensor,
    RgbdSensorDiscrete,
)

DEFAULT_RENDERER = "vtk"

# Camera orientations in the body frame (see module docstring).
R_BC_FORWARD = RollPitchYaw(-math.pi / 2, 0.0, -math.pi / 2)
R_BC_DOWNWARD = RollPitchYaw(math.pi, 0.0, -math.pi / 2)


def vertical_fov_from_diagonal(fov_diagonal: float, width: int,
                               height: int) -> float:
    """fov_y [rad] of a square-pixel pinhole from its diagonal fov [rad]."""
    f = 0.5 * math.hypot(width, height) / math.tan(0.5 * fov_diagonal)
    return 2.0 * math.atan(0.5 * height / f)


@dataclass(frozen=True)
class CameraParams:
    """An ideal pinhole camera and its mount on the drone body.

    ``fov_y`` is the vertical field of view [rad]; ``p_BC`` the optical
    centre in the body frame [m]; ``rpy_BC`` the orientation of the camera
    frame C in B (Drake camera frame: +z optical axis, +y image down).
    """

    name: str
    width: int
    height: int
    fov_y: float  # [rad]
    rate: float  # frames per second [Hz]
    p_BC: tuple[float, float, float]
    rpy_BC: tuple[float, float, float]
    near: float = 0.05  # clipping range [m]
    far: float = 30.0
    depth_min: float = 0.1  # depth image range [m]
    depth_max: float = 20.0

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"CameraParams({self.name}): width and height "
                             "must be > 0")
        if not 0.0 < self.fov_y < math.pi:
            raise ValueError(f"CameraParams({self.name}).fov_y must be in "
                             "(0, pi) rad")
        if not self.rate > 0:
            raise ValueError(f"CameraParams({self.name}).rate must be > 0")
        if not 0 < self.near < self.far:
            raise ValueError(f"CameraParams({self.name}): need 0 < near < far")

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    @property
    def focal_length(self) -> float:
        """f = fx = fy [px]."""
        return 0.5 * self.height / math.tan(0.5 * self.fov_y)

    @property
    def fov_x(self) -> float:
        return 2.0 * math.atan(0.5 * self.width / self.focal_length)

    @property
    def X_BC(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(*self.rpy_BC), list(self.p_BC))

    def camera_info(self) -> CameraInfo:
        return CameraInfo(self.width, self.height, self.fov_y)

    def intrinsic_matrix(self) -> np.ndarray:
        """K (3x3), the same as ``camera_info().intrinsic_matrix()``."""
        return np.array(self.camera_info().intrinsic_matrix(), dtype=float)


FORWARD_CAMERA = CameraParams(
    name="forward",
    width=640,
    height=360,
    fov_y=vertical_fov_from_diagonal(math.radians(92.0), 640, 360),
    rate=30.0,
    p_BC=(0.20, 0.0, 0.0),  # lens in the nose of the hull, ahead of rotors
    rpy_BC=(-math.pi / 2, 0.0, -math.pi / 2),
)

DOWNWARD_CAMERA = CameraParams(
    name="downward",
    width=320,
    height=240,
    fov_y=vertical_fov_from_diagonal(math.radians(64.0), 320, 240),
    rate=60.0,
    p_BC=(0.0, 0.0, -0.04),  # under the hull
    rpy_BC=(math.pi, 0.0, -math.pi / 2),
)


def add_renderer(scene_graph: SceneGraph, name: str = DEFAULT_RENDERER, *,
                 clear_rgb: tuple[float, float, float] = (0.8, 0.9, 1.0),
                 ) -> str:
    """Adds a headless RenderEngineVtk (EGL backend) named ``name`` unless one
    of that name exists. Returns the name."""
    if not scene_graph.HasRenderer(name):
        params = RenderEngineVtkParams(backend="EGL")
        params.default_clear_color = list(clear_rgb)
        scene_graph.AddRenderer(name, MakeRenderEngineVtk(params))
    return name


def render_cameras(params: CameraParams, renderer: str = DEFAULT_RENDERER):
    """(ColorRenderCamera, DepthRenderCamera) for ``params``."""
    core = RenderCameraCore(renderer, params.camera_info(),
                            ClippingRange(params.near, params.far),
                            RigidTransform())
    color = ColorRenderCamera(core, show_window=False)
    depth = DepthRenderCamera(core, DepthRange(params.depth_min,
                                               params.depth_max))
    return color, depth


def add_camera(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    frame_id,
    params: CameraParams,
    name: str | None = None,
    *,
    renderer: str = DEFAULT_RENDERER,
    render_label_image: bool = False,
) -> RgbdSensorDiscrete:
    """Adds an RgbdSensorDiscrete at ``params.rate`` mounted at
    ``params.X_BC`` on SceneGraph frame ``frame_id`` and connects its query
    port. Adds the VTK renderer if missing.

    Output ports (Drake names): ``color_image`` (ImageRgba8U),
    ``depth_image_32f``, ``depth_image_16u``, ``label_image`` (only if
    ``render_label_image``), ``body_pose_in_world``, ``image_time``.
    """
    add_renderer(scene_graph, renderer)
    color, depth = render_cameras(params, renderer)
    sensor = RgbdSensor(frame_id, params.X_BC, color, depth)
    discrete = builder.AddNamedSystem(
        name or f"{params.name}_camera",
        RgbdSensorDiscrete(sensor, params.period, render_label_image))
    builder.Connect(scene_graph.get_query_output_port(),
                    discrete.query_object_input_port())
    return discrete


def read_period(params: CameraParams, read_every: int) -> float:
    """The period [s] of the frames a consumer reads when it reads every
    ``read_every``-th frame of ``params``' stream (frames k n / rate, the
    same tick times as the stream's: n fl(1/rate) rounds like the stream's
    k fl(1/rate) for n a power of two, and to within an ulp otherwise)."""
    if not (isinstance(read_every, int) and read_every >= 1):
        raise ValueError(f"camera {params.name}: read_every must be an "
                         f"integer >= 1, got {read_every!r}")
    return params.period * read_every


class ColorCamera(Diagram):
    """A colour-only camera: an RgbdSensor whose colour image is sampled by a
    ZeroOrderHold at ``params.rate``, so that only the colour image is
    rendered each tick (RgbdSensorDiscrete also renders depth: ~8 ms more
    per 640x360 frame).

    ``read_every`` = n > 1: its consumer reads only every n-th frame of the
    stream (a detector at rate / n), so only those frames are rendered:
    the hold samples at frames 0, n, 2n, ... of the ``params.rate`` stream
    (`read_period`); the frames between, which nobody reads, cost nothing.

    With ``on_demand=True`` there is no hold: the image is rendered only
    when a consumer evaluates ``color_image`` (e.g. a SLAM that processes
    every other frame of the 30 Hz stream), at the consumer's event time;
    frames nobody reads cost nothing.

    .. pydrake_system::
        name: ColorCamera
        input_ports:
        - query_object
        output_ports:
        - color_image
        - body_pose_in_world

    ``color_image`` (ImageRgba8U) holds the frame taken at the last tick
    ``k n / rate`` (or the frame at the evaluation time, on demand);
    ``body_pose_in_world`` is the live pose of the camera.
    """

    def __init__(self, frame_id, params: CameraParams, *,
                 renderer: str = DEFAULT_RENDERER, on_demand: bool = False,
                 read_every: int = 1):
        super().__init__()
        period = read_period(params, read_every)
        builder = DiagramBuilder()
        color, depth = render_cameras(params, renderer)
        sensor = builder.AddNamedSystem(
            "sensor", RgbdSensor(frame_id, params.X_BC, color, depth))
        if on_demand:
            builder.ExportOutput(sensor.color_image_output_port(),
                                 "color_image")
        else:
            hold = builder.AddNamedSystem("hold", ZeroOrderHold(
                period,
                AbstractValue.Make(ImageRgba8U(params.width, params.height))))
            builder.Connect(sensor.color_image_output_port(),
                            hold.get_input_port())
            builder.ExportOutput(hold.get_output_port(), "color_image")
        builder.ExportInput(sensor.query_object_input_port(), "query_object")
        builder.ExportOutput(sensor.body_pose_in_world_output_port(),
                             "body_pose_in_world")
        builder.BuildInto(self)
        self.params = params


def add_color_camera(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    frame_id,
    params: CameraParams,
    name: str | None = None,
    *,
    renderer: str = DEFAULT_RENDERER,
    on_demand: bool = False,
    read_every: int = 1,
) -> ColorCamera:
    """Like :func:`add_camera` but renders only the colour image (faster);
    output port ``"color_image"``; see :class:`ColorCamera` for
    ``on_demand`` and ``read_every``."""
    add_renderer(scene_graph, renderer)
    camera = builder.AddNamedSystem(name or f"{params.name}_camera",
                                    ColorCamera(frame_id, params,
                                                renderer=renderer,
                                                on_demand=on_demand,
                                                read_every=read_every))
    builder.Connect(scene_graph.get_query_output_port(),
                    camera.GetInputPort("query_object"))
    return camera


def render_window(params: CameraParams, window) -> tuple[int, int, int, int]:
    """The integer window (x0, y0, x1, y1) [px, full-frame, x1/y1
    exclusive] that `WindowedColorCamera` renders for a requested
    ``window`` (x0, y0, x1, y1): clipped to the image and widened, if
    needed, to contain the principal point (Drake's `CameraInfo` requires
    c_x in (0, w), c_y in (0, h)). None or a window of < 8 px: the full
    frame."""
    w, h = params.width, params.height
    if window is None:
        return 0, 0, w, h
    x0, y0, x1, y1 = (float(v) for v in window)
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        return 0, 0, w, h
    x0, y0 = max(int(math.floor(x0)), 0), max(int(math.floor(y0)), 0)
    x1, y1 = min(int(math.ceil(x1)), w), min(int(math.ceil(y1)), h)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return 0, 0, w, h
    K = params.intrinsic_matrix()
    cx, cy = float(K[0, 2]), float(K[1, 2])
    x0 = min(x0, int(math.ceil(cx)) - 1)
    y0 = min(y0, int(math.ceil(cy)) - 1)
    x1 = max(x1, int(math.floor(cx)) + 1)
    y1 = max(y1, int(math.floor(cy)) + 1)
    return x0, y0, x1, y1


def window_camera_info(params: CameraParams, window) -> CameraInfo:
    """The `CameraInfo` of the pixels ``window`` = (x0, y0, x1, y1) of
    ``params``' image: the same focal lengths, the principal point moved by
    (-x0, -y0). Its pixel (u, v) is the full frame's (x0 + u, y0 + v)."""
    x0, y0, x1, y1 = window
    K = params.intrinsic_matrix()
    return CameraInfo(int(x1 - x0), int(y1 - y0), float(K[0, 0]),
                      float(K[1, 1]), float(K[0, 2]) - x0,
                      float(K[1, 2]) - y0)


class WindowedColorCamera(LeafSystem):
    """A colour camera that renders, at ``params.rate``, only the window of
    its image that its consumer asks for: the full frame, or the pixels
    (x0, y0, x1, y1) of the ``window`` input (e.g. a face detector's
    region of interest around its tracker's prediction). The window is
    rendered as its own pinhole (`window_camera_info`: same focal length,
    shifted principal point), so its pixels are nearly those of the same
    window of the full frame, at a cost that scales with its area
    (``bench/formation.py``): the projection rounds differently, and on
    20 frames of the face-follower's room 0.03-0.3 % of the ROI's pixels
    differ (a silhouette edge's pixel flips, up to ~60 grey levels;
    0.3 % unpadded, FXAA reading the window's border), enough to change
    a Haar pass now and then. `render_window` says
    which window is rendered (the principal point must lie inside it).
    ``read_every`` = n: only every n-th frame of the stream is rendered, as
    in `ColorCamera`.

    .. pydrake_system::
        name: WindowedColorCamera
        input_ports:
        - query_object
        - window (optional)
        output_ports:
        - color_image
        - image_window
        - body_pose_in_world

    ``window`` (5): ``[x0, y0, x1, y1, valid]`` full-frame pixels; valid 0
    or unconnected: the full frame. ``color_image`` (ImageRgba8U, the
    window's size) and ``image_window`` (4): ``[x0, y0, x1, y1]`` of the
    frame rendered at the last tick ``k / rate`` (abstract state: one
    render per tick); ``body_pose_in_world``: the camera's live pose.
    """

    def __init__(self, frame_id, params: CameraParams, *,
                 renderer: str = DEFAULT_RENDERER, offset: float = 0.0,
                 read_every: int = 1):
        super().__init__()
        from pydrake.geometry import QueryObject

        self.params = params
        self._frame_id = frame_id
        self._X_BC = params.X_BC
        self._clipping = ClippingRange(params.near, params.far)
        self._renderer = renderer
        self._cameras = {}  # window -> ColorRenderCamera (reused)
        self._query = self.DeclareAbstractInputPort(
            "query_object", AbstractValue.Make(QueryObject()))
        self._window = self.DeclareVectorInputPort("window", 5)
        self._image_state = self.DeclareAbstractState(AbstractValue.Make(
            ImageRgba8U(params.width, params.height)))
        self._window_state = self.DeclareDiscreteState(
            [0.0, 0.0, float(params.width), float(params.height)])
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            read_period(params, read_every), offset, self._render)
        self.DeclareAbstractOutputPort(
            "color_image",
            lambda: AbstractValue.Make(ImageRgba8U(params.width,
                                                   params.height)),
            lambda c, o: o.set_value(
                c.get_abstract_state(self._image_state).get_value()),
            prerequisites_of_calc={
                self.abstract_state_ticket(self._image_state)})
        self.DeclareStateOutputPort("image_window", self._window_state)
        self.DeclareAbstractOutputPort(
            "body_pose_in_world", lambda: AbstractValue.Make(
                RigidTransform()), self._calc_pose)

    def _camera(self, window) -> ColorRenderCamera:
        camera = self._cameras.get(window)
        if camera is None:
            if len(self._cameras) > 256:
                self._cameras.clear()
            core = RenderCameraCore(
                self._renderer, window_camera_info(self.params, window),
                self._clipping, RigidTransform())
            camera = self._cameras[window] = ColorRenderCamera(core, False)
        return camera

    def requested_window(self, context):
        """The window the next tick renders (`render_window`)."""
        w = (self._window.Eval(context)
             if self._window.HasValue(context) else None)
        if w is None or not w[4] > 0.5:
            return render_window(self.params, None)
        return render_window(self.params, w[:4])

    def _render(self, context, state):
        window = self.requested_window(context)
        query = self._query.Eval(context)
        image = query.RenderColorImage(self._camera(window), self._frame_id,
                                       self._X_BC)
        state.get_mutable_abstract_state(int(self._image_state)).set_value(
            image)
        state.get_mutable_discrete_state(int(self._window_state)) \
            .SetFromVector(np.asarray(window, dtype=float))

    def _calc_pose(self, context, output):
        query = self._query.Eval(context)
        X_WB = query.GetPoseInWorld(self._frame_id)
        output.set_value(X_WB @ self._X_BC)


def add_windowed_color_camera(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    frame_id,
    params: CameraParams,
    name: str | None = None,
    *,
    renderer: str = DEFAULT_RENDERER,
    read_every: int = 1,
) -> WindowedColorCamera:
    """Adds a `WindowedColorCamera` (and the VTK renderer if missing) and
    connects its query port; its ``window`` input is the caller's."""
    add_renderer(scene_graph, renderer)
    camera = builder.AddNamedSystem(
        name or f"{params.name}_camera",
        WindowedColorCamera(frame_id, params, renderer=renderer,
                            read_every=read_every))
    builder.Connect(scene_graph.get_query_output_port(),
                    camera.GetInputPort("query_object"))
    return camera


# --- pinhole helpers used by the vision code --------------------------------

def project(params: CameraParams, p_C) -> np.ndarray:
    """Pixel coordinates (N, 2) [u right, v down] of points p_C (N, 3) in the
    camera frame, u = fx x/z + cx, v = fy y/z + cy (Drake's K)."""
    K = params.intrinsic_matrix()
    p = np.atleast_2d(np.asarray(p_C, dtype=float))
    uv = (K @ p.T).T
    return uv[:, :2] / uv[:, 2:3]


def back_project(params: CameraParams, uv, depth) -> np.ndarray:
    """Points p_C (N, 3) of pixels ``uv`` (N, 2) at optical depths ``depth``."""
    K = params.intrinsic_matrix()
    uv = np.atleast_2d(np.asarray(uv, dtype=float))
    z = np.broadcast_to(np.asarray(depth, dtype=float), (uv.shape[0],))
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    return np.column_stack([x, y, z])


def world_to_camera(X_WB: RigidTransform, params: CameraParams,
                    p_W) -> np.ndarray:
    """Points (N, 3) from world W to camera C of a camera on body pose X_WB."""
    X_CW = (X_WB @ params.X_BC).inverse()
    p = np.atleast_2d(np.asarray(p_W, dtype=float))
    return (X_CW.rotation().matrix() @ p.T).T + X_CW.translation()


def image_to_array(image) -> np.ndarray:
    """An ImageRgba8U as a (h, w, 3) uint8 RGB numpy array (a copy)."""
    return np.array(image.data[:, :, :3], copy=True)


class ImageSnapshots(LeafSystem):
    """Saves a few camera frames as PNG, with optional keypoints drawn.

    .. pydrake_system::
        name: ImageSnapshots
        input_ports:
        - color_image
        - keypoints (optional)
        - keypoint_tracked (optional)

    At each time in ``times`` (a publish event) the ``color_image``
    (ImageRgba8U) is written to ``folder/<prefix>_<t>.png``; if connected,
    ``keypoints`` (abstract ``np.ndarray`` (N, 2) pixels) are drawn as
    circles, green where ``keypoint_tracked`` (abstract bool (N,)) is true
    (a map point was found there) and yellow otherwise. Side effects only
    (files); no state.
    """

    def __init__(self, folder, times, *, prefix: str = "frame"):
        super().__init__()
        from pathlib import Path

        self._folder = Path(folder)
        self._prefix = prefix
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(1, 1)))
        self._keypoints = self.DeclareAbstractInputPort(
            "keypoints", AbstractValue.Make(np.zeros((0, 2))))
        self._tracked = self.DeclareAbstractInputPort(
            "keypoint_tracked", AbstractValue.Make(np.zeros(0, bool)))
        for t in sorted(float(t) for t in times):
            self.DeclarePeriodicPublishEvent(1e9, t, self._save)

    def _save(self, context):
        import cv2

        rgb = np.ascontiguousarray(
            np.asarray(self._image.Eval(context).data)[:, :, :3])
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        if self._keypoints.HasValue(context):
            pts = np.asarray(self._keypoints.Eval(context)).reshape(-1, 2)
            tracked = (np.asarray(self._tracked.Eval(context), bool)
                       if self._tracked.HasValue(context)
                       else np.zeros(len(pts), bool))
            if tracked.shape[0] != pts.shape[0]:
                tracked = np.zeros(len(pts), bool)
            for (u, v), ok in zip(pts, tracked):
                cv2.circle(bgr, (int(round(u)), int(round(v))), 3,
                           (0, 220, 0) if ok else (0, 220, 255), 1,
                           cv2.LINE_AA)
            cv2.putText(bgr, f"t={context.get_time():.1f}s  "
                        f"{int(tracked.sum())}/{len(pts)} tracked", (8, 18),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                        cv2.LINE_AA)
        self._folder.mkdir(parents=True, exist_ok=True)
        path = self._folder / f"{self._prefix}_{context.get_time():06.2f}.png"
        cv2.imwrite(str(path), bgr)
