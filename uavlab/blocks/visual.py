"""The visual localization chain of ch. 4.2-4.3, and the room it sees.

    SceneGraph --> forward camera (VTK) --color_image--> monocular SLAM
        (PTAM-like: pose up to scale, sparse map) --> visual EKF (+ the
        inertial block's IMU, optic flow, ultrasonic) --> metric state,
        map in the world, scale

`add_visual_localization` adds the camera on the drone's SceneGraph frame,
the SLAM and the visual EKF (:mod:`uavlab.systems.estimators.visual_ekf`), wires
them to an inertial block (:func:`uavlab.blocks.sensors.add_inertial_sensors`) by
the contract's signal names (:mod:`uavlab.systems.estimators.contract`) and seeds
the SLAM's RANSAC from the run's seed (:mod:`uavlab.blocks.seeding`).
`add_visual_estimator` is the same chain on any image source (a rendered
camera, synthetic views).

The block is an estimator of the contract (``estimated_state``,
``state_std``, ``valid``) and also a *position source* for the fusion
filters of ch. 3 (:func:`uavlab.blocks.estimators.add_fusion_estimator`): its
``position_fix`` is the visual EKF's metric position, ``position_fix_valid``
its ``visual_valid`` flag, and ``params['position_noise']`` (a `GpsNoise`)
and ``params['position_period']`` (the SLAM's frame period) declare them, as
the GPS block declares the receiver's.

`add_room` registers the textured room of :mod:`uavlab.systems.plants.world`
(`RoomParams`: the scenarios' ``world.*`` keys); `log_visual_localization`
adds the ``slam/*`` and ``vision/*`` log groups and the final sparse map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from uavlab.blocks.block import Block
from uavlab.blocks.camera_rig import add_camera_on_frame
from uavlab.blocks.seeding import seeded, stream_seed
from uavlab.systems.estimators.contract import connect_inputs
from uavlab.systems.estimators.visual_ekf import (
    VisualEkfParams,
    VisualEkfSystem,
)
from uavlab.systems.plants.world import World, WorldParams, default_obstacles
from uavlab.systems.sensors.cameras import (
    FORWARD_CAMERA,
    CameraParams,
)
from uavlab.systems.sensors.gps import GpsNoise
from uavlab.systems.state import POSITION, YAW
from uavlab.systems.validation import require
from uavlab.systems.vision.monocular_slam import (
    MonocularSlamParams,
    MonocularSlamSystem,
)

# The SLAM's outputs the visual EKF reads, by the EKF's input names.
_SLAM_TO_EKF = ("pose_visual", "tracking", "map_info", "map_points",
                "view_points")


@dataclass(frozen=True)
class ForwardCameraParams:
    """The AR.Drone's forward camera (`FORWARD_CAMERA`: 640x360, rendered
    by VTK on EGL) as a scenario sets it (``camera.*`` keys).

    render: add the camera at all (the visual localization needs it).
    rate: frame rate [Hz] (the AR.Drone's forward stream: 30 Hz).
    on_demand: render only the frames a consumer reads (the SLAM at its
        rate, saved frames) instead of every tick: same images, less work
        (`uavlab.systems.sensors.cameras.ColorCamera`).
    """

    render: bool = True
    rate: float = 30.0
    on_demand: bool = True

    def __post_init__(self):
        require(math.isfinite(self.rate) and self.rate > 0, "rate",
                "must be > 0 Hz")

    def camera_params(self) -> CameraParams:
        """`FORWARD_CAMERA` at ``rate``."""
        return replace(FORWARD_CAMERA, rate=self.rate)


@dataclass(frozen=True)
class VisualLocalizationParams:
    """The monocular SLAM and the visual EKF (``slam.*`` keys).

    rate: frames the SLAM processes per second [Hz] (every other frame of
        the 30 Hz stream).
    slam: the PTAM-like SLAM's settings; its ``seed`` is the stream id of
        OpenCV's RANSAC generator (reseeded per frame), replaced by the
        run's seed (:mod:`uavlab.blocks.seeding`).
    ekf: the visual EKF's noise figures (its camera mount is the camera's).
    fix_white_std, fix_bias_std, fix_bias_tau_s: what the visual EKF's
        metric position is worth as a ``position_fix`` for a ch. 3 fusion
        filter, per axis: a fast part [m] and a slowly varying part (first
        order Gauss-Markov, std [m] and correlation time [s]: the scale
        error and the map's anchoring). Chosen from the collision-free
        run's ``slam/position`` - ``truth/position`` while
        ``visual_valid`` (``bench/RESULTS.md``).
    """

    rate: float = 15.0
    slam: MonocularSlamParams = field(default_factory=MonocularSlamParams)
    ekf: VisualEkfParams = field(default_factory=VisualEkfParams)
    fix_white_std: float = 0.005
    fix_bias_std: float = 0.03
    fix_bias_tau_s: float = 2.5

    def __post_init__(self):
        require(math.isfinite(self.rate) and self.rate > 0, "rate",
                "must be > 0 Hz")
        for name in ("fix_white_std", "fix_bias_std", "fix_bias_tau_s"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, "must be > 0")


def visual_position_noise(visual: VisualLocalizationParams) -> GpsNoise:
    """The declared error of the visual ``position_fix`` (`GpsNoise`, as a
    receiver declares its own): white + Gauss-Markov parts, total std the
    root sum of squares of the two."""
    white, bias = visual.fix_white_std, visual.fix_bias_std
    total = math.hypot(white, bias)
    return GpsNoise(total_std=(total,) * 3, white_std=(white,) * 3,
                    bias_std=(bias,) * 3, bias_tau_s=visual.fix_bias_tau_s)


@dataclass(frozen=True)
class RoomParams:
    """The textured room of :mod:`uavlab.systems.plants.world` as a scenario sets
    it (``world.*`` keys); its centre and the front wall's direction come
    from the flight (`add_room`).

    wall_distance: centre -> front wall face [m].
    obstacles: the columns and crates near the side walls.
    texture_seed: the walls' texture.
    layout: wall (the room alone, the thesis's 4.5.1) | cluttered (also
        seeded boxes and poles around and across the flown path, the
        thesis's future work 7.3: `uavlab.systems.plants.world.cluttered_obstacles`;
        their seed is the run's, passed by the scenario to `add_room`).
    clutter_count: obstacles of the cluttered layout.
    clutter_crossing: how many of them stand on the path (0-4).
    start_clearance: no clutter within this of the start [m] (horizontal).
    """

    wall_distance: float = 2.5
    obstacles: bool = True
    texture_seed: int = 7
    layout: Literal["wall", "cluttered"] = "wall"
    clutter_count: int = 10
    _BOUNDS = {"clutter_count": (0, 1000)}  # uavlab.config: bounds
    clutter_crossing: int = 3
    start_clearance: float = 0.8

    def __post_init__(self):
        require(math.isfinite(self.wall_distance) and self.wall_distance > 0,
                "wall_distance", "must be > 0 m")
        require(self.layout in ("wall", "cluttered"), "layout",
                f"must be wall|cluttered, got {self.layout!r}")
        require(1 <= self.clutter_count <= 30, "clutter_count",
                "must be in 1..30")
        require(0 <= self.clutter_crossing <= min(4, self.clutter_count),
                "clutter_crossing", "must be in 0..min(4, clutter_count)")
        require(math.isfinite(self.start_clearance)
                and self.start_clearance >= 0, "start_clearance",
                "must be >= 0 m")

    def world_params(self, *, centre=(0.0, 0.0), wall_yaw: float = 0.0,
                     clutter_seed: int = 0, path_size: float = 3.0,
                     path_altitude: float = 1.0) -> WorldParams:
        """The `WorldParams`; ``clutter_seed`` (the cluttered layout's, from
        the run's seed: `room_clutter_seed`) and the flown lemniscate's
        ``path_size`` / ``path_altitude`` [m] place the clutter (unused by
        the wall layout)."""
        extra = {}
        if self.layout == "cluttered":
            extra = dict(layout="cluttered", clutter_seed=int(clutter_seed),
                         clutter_count=self.clutter_count,
                         clutter_crossing=self.clutter_crossing,
                         path_size=float(path_size),
                         path_altitude=float(path_altitude),
                         start_clearance=self.start_clearance)
        return WorldParams(
            wall_distance=self.wall_distance, seed=self.texture_seed,
            centre=tuple(float(v) for v in centre), wall_yaw=float(wall_yaw),
            obstacles=default_obstacles() if self.obstacles else (), **extra)


# The clutter's stream id in uavlab.blocks.seeding (0-10 are taken).
CLUTTER_STREAM = 11


def room_clutter_seed(run_seed: int) -> int:
    """The cluttered layout's seed for run ``run_seed`` (`uavlab.blocks.seeding`,
    stream `CLUTTER_STREAM`): every run seed places its own obstacles."""
    return stream_seed(run_seed, CLUTTER_STREAM)


def add_room(scene_graph, room: RoomParams, *, centre=(0.0, 0.0),
             wall_yaw: float = 0.0, clutter_seed: int = 0,
             path_size: float = 3.0, path_altitude: float = 1.0) -> World:
    """Registers the room centred on ``centre`` with its front wall along
    ``wall_yaw`` [rad] in ``scene_graph``; returns the `World`. The
    cluttered layout's obstacles come from ``clutter_seed`` (pass
    `room_clutter_seed` of the run's seed) around the lemniscate of
    ``path_size`` at ``path_altitude`` [m]."""
    world = World(room.world_params(
        centre=centre, wall_yaw=wall_yaw, clutter_seed=clutter_seed,
        path_size=path_size, path_altitude=path_altitude))
    world.register(scene_graph)
    return world


def add_forward_camera(builder, scene_graph, drone_frame_id,
                       camera: ForwardCameraParams = ForwardCameraParams(),
                       *, prefix: str = "") -> Block:
    """The forward camera on SceneGraph frame ``drone_frame_id`` (the
    drone's body, `uavlab.systems.plants.drone_geometry`), with the VTK renderer:
    `uavlab.blocks.camera_rig.add_camera_on_frame` with the room's camera.

    System ``camera`` (``<prefix>forward_camera``); signals ``color_image``,
    ``camera_pose``; ``params['camera']`` the `CameraParams` (K, size, rate,
    mount).
    """
    require(camera.render, "camera.render",
            "must be true for a forward camera (the SLAM needs images)")
    return add_camera_on_frame(builder, scene_graph, drone_frame_id,
                               camera.camera_params(), prefix=prefix,
                               on_demand=camera.on_demand)


def add_visual_estimator(builder, color_image, camera: CameraParams, *,
                         inertial: Block, initial_state, run_seed: int,
                         visual: VisualLocalizationParams =
                         VisualLocalizationParams(), prefix: str = "",
                         instance: int = 0) -> Block:
    """The SLAM on ``color_image`` (ImageRgba8U output port of a camera with
    ``camera``'s intrinsics and mount) and the visual EKF fusing it with
    ``inertial`` (``imu_rpy``, ``optic_flow``, ``altitude`` required;
    ``imu_euler_rates``, ``imu_acceleration`` used when there).

    ``initial_state`` (12): the take-off state (the map is anchored on the
    filter's estimate, which starts there). The IMU attitude is also the
    SLAM's rotation prior (tum_ardrone feeds PTAM its filter's prediction).

    Systems ``slam`` (``<prefix>monocular_slam``) and ``visual_ekf``
    (``<prefix>visual_ekf``). Signals: ``estimated_state``, ``state_std``,
    ``valid`` (the contract), ``position``, ``position_std``, ``scale`` (m
    per map unit), ``visual_valid``, ``map_points_world`` (abstract (N, 3),
    world, metric), ``view_points_world`` (the last frame's camera centre
    and the points it saw, world), ``tracking``, ``keypoints``, ``keypoint_tracked`` and
    the position source ``position_fix`` / ``position_fix_valid``.
    ``params``: ``visual`` (seeded), ``camera``, ``position_noise``,
    ``position_period``.
    """
    visual = replace(visual, slam=seeded(visual.slam, run_seed, instance))
    ekf_params = replace(visual.ekf, p_BC=tuple(camera.p_BC),
                         rpy_BC=tuple(camera.rpy_BC))
    x0 = np.asarray(initial_state, float)
    slam = builder.AddNamedSystem(
        f"{prefix}monocular_slam", MonocularSlamSystem.from_camera(
            camera, params=visual.slam, rate_hz=visual.rate))
    ekf = builder.AddNamedSystem(f"{prefix}visual_ekf", VisualEkfSystem(
        ekf_params, initial_position=tuple(x0[POSITION]),
        initial_yaw=float(x0[YAW])))
    builder.Connect(color_image, slam.GetInputPort("color_image"))
    builder.Connect(inertial["imu_rpy"], slam.GetInputPort("rpy"))
    connect_inputs(builder, ekf, {
        **inertial.outputs,
        **{n: slam.GetOutputPort(n) for n in _SLAM_TO_EKF}})
    outputs = {n: ekf.GetOutputPort(n) for n in (
        "estimated_state", "state_std", "valid", "position", "position_std",
        "scale", "visual_valid", "map_points_world", "view_points_world")}
    outputs.update({n: slam.GetOutputPort(n) for n in (
        "tracking", "keypoints", "keypoint_tracked")})
    outputs.update(position_fix=outputs["position"],
                   position_fix_valid=outputs["visual_valid"])
    return Block(
        systems={"slam": slam, "visual_ekf": ekf}, outputs=outputs,
        params={"visual": visual, "camera": camera,
                "position_noise": visual_position_noise(visual),
                "position_period": 1.0 / visual.rate})


def add_visual_localization(builder, scene_graph, *, drone_frame_id,
                            inertial: Block, initial_state, run_seed: int,
                            camera: ForwardCameraParams =
                            ForwardCameraParams(),
                            visual: VisualLocalizationParams =
                            VisualLocalizationParams(), prefix: str = "",
                            instance: int = 0) -> Block:
    """The whole chain on a drone in ``scene_graph``: `add_forward_camera`
    on ``drone_frame_id`` then `add_visual_estimator` on its images.

    Systems ``camera``, ``slam``, ``visual_ekf``; the signals of
    `add_visual_estimator` and ``color_image``.
    """
    cam = add_forward_camera(builder, scene_graph, drone_frame_id, camera,
                             prefix=prefix)
    chain = add_visual_estimator(
        builder, cam["color_image"], cam.params["camera"], inertial=inertial,
        initial_state=initial_state, run_seed=run_seed, visual=visual,
        prefix=prefix, instance=instance)
    return cam.merged(chain)


# -- logs --------------------------------------------------------------------

VISION_SIGNALS = {"tracking": 0, "quality": 1, "map_id": 2, "frame_time": 4,
                  "map_points": 5, "timings_ms": slice(6, 9),
                  "p_MC": slice(9, 12)}

SLAM_SIGNALS = {"position": slice(0, 3), "rpy": slice(3, 6),
                "velocity": slice(6, 9), "tracking": 12, "scale": 13,
                "visual_valid": 14, "position_std": slice(15, 18)}


def log_visual_localization(builder, recorder, visual: Block, *,
                            estimate_period: float, prefix: str = ""):
    """The chain's log groups; returns the ``collect`` callable that adds
    the final sparse map to the log (``map/points``, world frame, N x 3, and
    ``map/points_M``, the map frame).

    ``vision`` (every SLAM frame): ``tracking``, ``quality``, ``map_id``,
    ``frame_time``, ``map_points`` (count), ``timings_ms`` (extract, track,
    map), ``p_MC`` (camera position in map units, for the true-scale check).
    ``slam`` (every ``estimate_period`` s, the camera's): the fused metric
    estimate (``position``, ``rpy``, ``velocity``, ``position_std``), the
    SLAM's ``tracking`` (0/1), the EKF's ``scale`` (m per map unit) and
    ``visual_valid``. (The contract's ``<estimator>/*`` group of the visual
    EKF is `uavlab.blocks.logs.log_estimate`'s.)
    """
    from pydrake.systems.primitives import Multiplexer

    slam, ekf = visual.system("slam"), visual.system("visual_ekf")
    mux = builder.AddNamedSystem(f"{prefix}vision_log",
                                 Multiplexer([1, 1, 4, 3, 6]))
    for i, name in enumerate(("tracking", "tracking_quality", "map_info",
                              "timings_ms", "pose_visual")):
        builder.Connect(slam.GetOutputPort(name), mux.get_input_port(i))
    recorder.add(f"{prefix}vision", mux.get_output_port(), VISION_SIGNALS,
                 period=1.0 / visual.params["visual"].rate)
    mux = builder.AddNamedSystem(f"{prefix}slam_log",
                                 Multiplexer([12, 1, 1, 1, 3]))
    for i, name in enumerate(("estimated_state", "tracking", "scale",
                              "visual_valid", "position_std")):
        builder.Connect(visual[name], mux.get_input_port(i))
    recorder.add(f"{prefix}slam", mux.get_output_port(), SLAM_SIGNALS,
                 period=estimate_period)
    map_world = visual["map_points_world"]

    def collect(root_context):
        out = {}
        ctx = ekf.GetMyContextFromRoot(root_context)
        out["map/points"] = np.asarray(map_world.Eval(ctx))
        ctx = slam.GetMyContextFromRoot(root_context)
        out["map/points_M"] = np.asarray(
            slam.GetOutputPort("map_points").Eval(ctx))
        return out

    return collect
