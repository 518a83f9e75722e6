"""The followed human, bystanders and face-like posters, for chapter 5.

A person walks a configurable closed path (by default the rectangle of
Fig. 5-7), facing the drone, then tests the altitude following by lowering
and raising the head a few times (ch. 5.5: "the third coordinate for the
altitude is tested by descending and rising"). The person is a primitive
body (torso, legs, a head sphere) whose front carries a real face: a crop of
``skimage.data.astronaut()`` (a public-domain NASA portrait shipped with
scikit-image) applied as a ``diffuse_map`` texture to a thin box. The PNG is
written at run time to a cache folder (``UAVLAB_CACHE`` or
``~/.cache/uavlab``); nothing is downloaded.

The room also holds other people (the same portrait mirrored, a different
face to the detector) and face-like posters on the back wall, which give the
Haar cascade other faces and false positives (Fig. 5-4).

Frames: world x, y horizontal, z up. The walker faces world -x (yaw pi, the
thesis's "the tracked human is looking straight to the drone"); the path's
``rectangle = (width, depth)`` spans ``width`` along world +y (lateral) and
``depth`` along world +x (away from the drone). The face texture's scale is
set so that the box the Haar cascade draws around the rendered face is
``face_diameter`` wide (d_f of (5.5)); ``FACE_BOX_FRACTION`` is that box's
width as a fraction of the texture's, measured on renders at 1-3 m.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    FramePoseVector,
    GeometryFrame,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from uavlab.systems.plants.visuals import visual_instance, write_png
from uavlab.systems.validation import ConfigError

# Crop of skimage.data.astronaut() (512x512 RGB) around the face: rows, cols.
# haarcascade_frontalface_alt2 finds the face at x 177-274, y 66-163 of the
# full portrait (97 px); the crop centres it.
FACE_CROP = (slice(34, 196), slice(145, 307))  # 162 x 162 px
# Width of the Haar box around the rendered face / width of the texture. With
# the default detector (ROI scaled so the face is 48 px) the box is 0.987 +-
# 0.025 x face_diameter over 80 poses 1.2-3 m away (bench/face.py), so (5.5)
# with d_f = face_diameter is unbiased to ~1 %.
FACE_BOX_FRACTION = 0.62


def cache_dir() -> Path:
    path = Path(os.environ.get("UAVLAB_CACHE",
                               Path.home() / ".cache" / "uavlab"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def face_texture(kind: str = "target") -> str:
    """Path of a face texture PNG, written once to the cache.

    kind: "target" (the astronaut's face), "bystander" (the same face
    mirrored), "poster" (a grey, contrast-stretched copy, as printed on a
    poster) or "smiley" (a drawn cartoon face: a face-like false positive).
    """
    import cv2
    from skimage import data

    face = data.astronaut()[FACE_CROP]
    if kind == "target":
        rgb = face
    elif kind == "bystander":
        rgb = face[:, ::-1]
    elif kind == "poster":
        g = cv2.cvtColor(face, cv2.COLOR_RGB2GRAY)
        g = cv2.normalize(g, None, 30, 230, cv2.NORM_MINMAX)
        rgb = np.dstack([g, g, g])
    elif kind == "smiley":
        rgb = np.full((162, 162, 3), 235, np.uint8)
        cv2.circle(rgb, (81, 81), 70, (230, 190, 60), -1)
        cv2.circle(rgb, (56, 62), 10, (30, 30, 30), -1)
        cv2.circle(rgb, (106, 62), 10, (30, 30, 30), -1)
        cv2.ellipse(rgb, (81, 95), (38, 24), 0, 15, 165, (30, 30, 30), 5)
    else:
        raise ValueError(f"face_texture: kind {kind!r} not one of "
                         "target|bystander|poster|smiley")
    path = cache_dir() / f"face_{kind}.png"
    return str(path) if path.exists() else write_png(path, rgb)


@dataclass(frozen=True)
class WalkerParams:
    """The walking person and the room.

    speed: walking speed along the path [m/s] (an indoor stroll ~0.5 m/s).
    rectangle: (width, depth) of the rectangular path of Fig. 5-7 [m]:
        width along world +y (lateral to the drone), depth along +x (away).
    start: (x, y) of the first corner [m]; the drone starts 2 m in front.
    laps: rectangles walked before the altitude test.
    face_height: height of the face centre while standing [m].
    dip_depth, dip_period, dips: the altitude test after the laps: the
        head goes down by dip_depth [m] and up again, dips times, each a
        raised-cosine of dip_period [s].
    pause: standing still before walking and between the phases [s].
    face_diameter: d_f of (5.5), the Haar box width of the face [m].
    bystanders: (x, y, face height) of other people, facing -x.
    walls: a floor and a back wall at ``wall_x``. Off by default: llvmpipe
        shades every pixel they cover, ~7 ms of CPU per 640x360 frame (of
        ~22 ms with them, measured by bench/face.py), while the renderer's
        clear colour gives the same plain grey background for free.
    posters: (x, y, z, size) of face posters on the back wall (size = the
        poster's face box width [m]), alternately "poster" and "smiley".
        At 5-7 m a 1 m poster face looks 50-65 px wide, 1.8-2.3x the
        walker's face at 2 m: outside the detector's size bounds around the
        track; hung high (centres at 2.9-3 m) they stay above the walker's
        face in the drone's view. (0.5 m posters at face height look exactly
        as big as the target, and the tracker jumped to one when the
        walker's face crossed it in the image.)
    """

    speed: float = 0.5
    rectangle: tuple[float, float] = (2.0, 1.5)
    start: tuple[float, float] = (2.5, -1.0)
    laps: int = 2
    face_height: float = 1.6
    dip_depth: float = 0.5
    dip_period: float = 6.0
    dips: int = 2
    pause: float = 3.0
    face_diameter: float = 0.16
    bystanders: tuple[tuple[float, float, float], ...] = (
        (3.2, 2.2, 1.65), (4.6, -1.9, 1.55))
    posters: tuple[tuple[float, float, float, float], ...] = (
        (7.4, 1.4, 3.0, 1.0), (7.4, -2.4, 2.9, 1.0))
    wall_x: float = 7.5  # back wall [m]
    walls: bool = False  # render a floor and a back wall

    def __post_init__(self):
        if not self.speed > 0:
            raise ConfigError("speed", "must be > 0 [m/s]")
        if len(self.rectangle) != 2 or min(self.rectangle) < 0:
            raise ConfigError("rectangle", "must be [width, depth] "
                             ">= 0 [m]")
        if self.laps < 0 or self.dips < 0:
            raise ConfigError("laps", "laps and dips must be >= 0")
        if not self.face_diameter > 0:
            raise ConfigError("face_diameter", "must be > 0 [m]")
        if not 0 <= self.dip_depth < self.face_height:
            raise ConfigError("dip_depth", "must be in "
                             "[0, face_height)")
        if not self.dip_period > 0:
            raise ConfigError("dip_period", "must be > 0 [s]")

    @property
    def lap_length(self) -> float:
        return 2.0 * (self.rectangle[0] + self.rectangle[1])

    @property
    def walk_duration(self) -> float:
        return self.laps * self.lap_length / self.speed

    @property
    def duration(self) -> float:
        """Time to complete the whole programme [s]."""
        return (3 * self.pause + self.walk_duration
                + self.dips * self.dip_period)


def face_position(t: float, params: WalkerParams) -> tuple:
    """World position (x, y, z) of the walker's face centre at time t.

    Programme: stand (pause), walk the rectangle laps times (+y width, +x
    depth, -y width, -x depth, at constant speed), stand (pause), dip the
    head dips times, stand."""
    w, dp = params.rectangle
    x0, y0 = params.start
    z = params.face_height
    s = t - params.pause
    if s <= 0 or params.laps == 0:
        return (x0, y0, z)
    if s < params.walk_duration:
        arc = (s * params.speed) % params.lap_length
        if arc < w:
            return (x0, y0 + arc, z)
        arc -= w
        if arc < dp:
            return (x0 + arc, y0 + w, z)
        arc -= dp
        if arc < w:
            return (x0 + dp, y0 + w - arc, z)
        return (x0 + dp - (arc - w), y0, z)
    s -= params.walk_duration + params.pause
    if 0 < s < params.dips * params.dip_period:
        phase = (s % params.dip_period) / params.dip_period
        z -= params.dip_depth * 0.5 * (1.0 - math.cos(2 * math.pi * phase))
    return (x0, y0, z)


# Walker yaw: facing world -x, towards the drone.
R_WALKER = RollPitchYaw(0.0, 0.0, math.pi)


def _add_visual(scene_graph, source_id, frame_id, name, shape, X, *,
                rgba=None, texture=None, label=1):
    instance = visual_instance(
        X, shape, name, label=label, rgba=rgba, texture=texture,
        illustration_rgba=None if texture is None else (0.9, 0.8, 0.7, 1.0))
    if frame_id is None:
        scene_graph.RegisterAnchoredGeometry(source_id, instance)
    else:
        scene_graph.RegisterGeometry(source_id, frame_id, instance)


def _person(face_box: float, texture: str, shirt_rgba):
    """(name, shape, X_FG, rgba, texture) of a person, in the frame F at the
    face centre whose +x points out of the face (the person's front)."""
    side = face_box / FACE_BOX_FRACTION
    skin = (0.85, 0.7, 0.6, 1.0)
    yield "face", Box(0.004, side, side), RigidTransform([0.0, 0, 0]), None, \
        texture
    yield "head", Sphere(0.10), RigidTransform([-0.11, 0, 0.0]), skin, None
    yield "torso", Box(0.22, 0.42, 0.60), RigidTransform([-0.11, 0, -0.50]), \
        shirt_rgba, None
    for k, y in enumerate((-0.11, 0.11)):
        yield f"leg{k}", Box(0.14, 0.14, 0.80), \
            RigidTransform([-0.11, y, -1.20]), (0.2, 0.22, 0.35, 1.0), None


class Walker(LeafSystem):
    """The followed person: a SceneGraph frame moved along the path.

    .. pydrake_system::
        name: Walker
        output_ports:
        - geometry_pose
        - face_position

    ``geometry_pose``: the FramePoseVector for
    ``scene_graph.get_source_pose_port(walker.source_id)``;
    ``face_position`` (3): world position of the face centre [m].
    Time is the only input: the outputs are pure functions of it.
    """

    def __init__(self, scene_graph: SceneGraph,
                 params: WalkerParams = WalkerParams()):
        super().__init__()
        self._params = params
        self._source_id = scene_graph.RegisterSource("walker")
        self._frame_id = scene_graph.RegisterFrame(
            self._source_id, GeometryFrame("walker_face"))
        target = face_texture("target")
        for name, shape, X, rgba, tex in _person(params.face_diameter, target,
                                                 (0.7, 0.15, 0.15, 1.0)):
            _add_visual(scene_graph, self._source_id, self._frame_id,
                        f"walker_{name}", shape, X, rgba=rgba, texture=tex,
                        label=2)
        _add_room(scene_graph, self._source_id, params)
        self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()),
            self._calc_pose)
        self.DeclareVectorOutputPort("face_position", 3, self._calc_face)

    @property
    def source_id(self):
        return self._source_id

    @property
    def params(self) -> WalkerParams:
        return self._params

    def other_faces(self) -> np.ndarray:
        """World positions (K, 3) of every other face in the room."""
        return other_faces(self._params)

    def _calc_pose(self, context, output):
        p = face_position(context.get_time(), self._params)
        output.get_mutable_value().set_value(
            self._frame_id, RigidTransform(R_WALKER, list(p)))

    def _calc_face(self, context, output: BasicVector):
        output.SetFromVector(face_position(context.get_time(), self._params))


def other_faces(params: WalkerParams) -> np.ndarray:
    rows = [list(b) for b in params.bystanders]
    rows += [list(p[:3]) for p in params.posters]
    return np.array(rows, dtype=float).reshape(-1, 3)


ROOM_GREY = (0.55, 0.55, 0.55, 1.0)


def _add_room(scene_graph, source_id, params: WalkerParams):
    """Bystanders, posters and (if ``walls``) floor and back wall."""
    if params.walls:
        _add_visual(scene_graph, source_id, None, "floor",
                    Box(20, 20, 0.02), RigidTransform([0, 0, -0.01]),
                    rgba=(0.45, 0.42, 0.40, 1.0), label=3)
        _add_visual(scene_graph, source_id, None, "back_wall",
                    Box(0.1, 24, 4),
                    RigidTransform([params.wall_x + 0.05, 0, 2.0]),
                    rgba=ROOM_GREY, label=3)
    bystander = face_texture("bystander")
    for k, (x, y, z) in enumerate(params.bystanders):
        X_WF = RigidTransform(R_WALKER, [x, y, z])
        for name, shape, X, rgba, tex in _person(
                params.face_diameter, bystander, (0.15, 0.4, 0.2, 1.0)):
            _add_visual(scene_graph, source_id, None, f"bystander{k}_{name}",
                        shape, X_WF @ X, rgba=rgba, texture=tex, label=4)
    kinds = ("poster", "smiley")
    for k, (x, y, z, size) in enumerate(params.posters):
        tex = face_texture(kinds[k % 2])
        side = size / FACE_BOX_FRACTION
        _add_visual(scene_graph, source_id, None, f"poster{k}",
                    Box(0.004, side, side),
                    RigidTransform(R_WALKER, [x, y, z]), texture=tex, label=5)


def add_walker(builder: DiagramBuilder, scene_graph: SceneGraph,
               params: WalkerParams = WalkerParams()) -> Walker:
    """Adds the Walker (and the room) and wires its poses to SceneGraph."""
    walker = builder.AddNamedSystem("walker", Walker(scene_graph, params))
    builder.Connect(walker.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(walker.source_id))
    return walker


def add_room_renderer(scene_graph: SceneGraph, *, lighting: float = 1.0,
                      name: str = "vtk") -> str:
    """Adds the headless VTK renderer (EGL) lit for the room, unless one of
    that name exists: a camera headlight (0.55 x lighting) and a ceiling
    light from above-behind the drone (0.6 x lighting), so the floor and
    the faces are lit. ``lighting`` scales both (the illumination changes
    the thesis claims robustness to). Call it before
    ``uavlab.systems.sensors.cameras.add_camera``, which then reuses it."""
    from pydrake.geometry import (
        LightParameter,
        MakeRenderEngineVtk,
        RenderEngineVtkParams,
    )

    if not lighting > 0:
        raise ValueError("add_room_renderer: lighting must be > 0")
    if not scene_graph.HasRenderer(name):
        params = RenderEngineVtkParams(backend="EGL")
        params.default_clear_color = list(ROOM_GREY[:3])
        params.lights = [
            LightParameter(type="directional", frame="camera",
                           intensity=0.55 * lighting,
                           direction=[0.0, 0.0, 1.0]),
            LightParameter(type="directional", frame="world",
                           intensity=0.6 * lighting,
                           direction=[0.5, 0.0, -1.0]),
        ]
        scene_graph.AddRenderer(name, MakeRenderEngineVtk(params))
    return name
