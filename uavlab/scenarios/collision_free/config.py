"""collision-free's config: the sections of `CollisionFreeConfig` and
the run's `World` (`world_of`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from uavlab.blocks.block import RunConfig
from uavlab.blocks.estimators import estimator_choice
from uavlab.blocks.fusion import FusionConfig
from uavlab.blocks.sensors import InertialSensorsConfig
from uavlab.blocks.vehicles import ArDroneConfig
from uavlab.blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
)
from uavlab.config import require
from uavlab.systems.controllers.approach_limit import ApproachLimitParams
from uavlab.systems.controllers.potential_field import PotentialFieldParams
from uavlab.systems.controllers.sliding_mode import (
    SlidingModeParams,
    TwistingGains,
)
from uavlab.systems.planning.local_planner import LocalPlannerParams
from uavlab.systems.plants.ardrone import ArDroneParams
from uavlab.systems.references import ReferenceConfig, long_axis_yaw
from uavlab.systems.references.governor import GovernorParams
from uavlab.systems.references.heading import TravelHeadingParams
from uavlab.systems.references.weave import WeaveParams
from uavlab.systems.vision.features import OrbParams
from uavlab.systems.vision.free_space import FreeSpaceParams
from uavlab.systems.vision.monocular_slam import MonocularSlamParams
from uavlab.systems.vision.obstacle_distance import (
    ObstacleDistance3dParams,
    ObstacleDistanceParams,
)


@dataclass(frozen=True)
class AvoidanceConfig:
    """(4.22) window and (4.23) field; Table 4.1 values as defaults.

    source: what the distance reads: map (the SLAM's sparse map) | truth
        (frontal: the room's exact geometry; 3d: a perfect map, points on
        every box's faces, `uavlab.diagrams.collision_free.surface_points`).
    mode: auto (3d in the cluttered world, frontal by the wall) | frontal
        (the thesis's (4.22)-(4.25): distance along the heading, repulsion
        on pitch) | 3d (the nearest map points in the camera's view along
        the direction of travel, repulsion on roll, pitch and climb rate;
        future work 7.3).
    repulsion: the frontal pair's (4.23) field.
    distance: the frontal pair's (4.22) window.
    repulsion_3d: the 3-D pair's (4.23) field (Table 4.1's k_rep and d_s,
        the same saturation).
    distance_3d: the 3-D pair's corridor
        (`uavlab.systems.vision.obstacle_distance.ObstacleDistance3dParams`),
        tuned here on a perfect map (avoidance.source=truth):
        the whole map, not only the camera's view (the forward camera
        holds the yaw at the front wall, so the lemniscate's sideways and
        backward legs fly out of its view: with the view filter the drone
        met obstacles it could not see), a 0.7 m
        corridor (hull 0.265 m + margin) and the nearest point's distance
        (min; the mean of 5 let a stalled drone graze a crate). The
        figures, and those of the options not adopted:
        ``bench/RESULTS.md``.
    climb_unit: the 3-D field's climb rate per normalised unit [m/s].
    yield_distance: the 3-D pair: within it of the nearest obstacle the
        tracking command loses its component toward it
        (`uavlab.systems.controllers.potential_field.yield_command`; 0: never,
        the thesis's plain sum) [m]. 0.6 m: the hull's 0.265 m and a
        margin. Where the reference runs through an obstacle the saturated
        field (0.315 rad) and the saturated tracking command (0.30 rad)
        balance and the drone was pressed into it; yielding, it is not
        (``bench/RESULTS.md``).
    memory: the 3-D pair also reads the SLAM's earlier maps, kept in the
        world frame across map resets
        (`uavlab.systems.vision.map_memory.SparseMapMemory`). Off: measured with
        the travel heading, no fewer contacts with it
        (``bench/RESULTS.md``).
    approach_limit: the 3-D pair's braking-distance filter on the flown
        command (`uavlab.systems.controllers.approach_limit.ApproachLimit`: the
        speed toward any point of the same map within ``range`` kept low
        enough to stop at ``stop_distance``, centre to point, plus
        ``std_margin`` 2 times the visual EKF's position std; inside it
        the drone must move back out at ``intrusion_gain`` 1 m/s per m;
        the frontal pair flies without it); logged as ``approach/*``.
        Measured with the travel heading (45 s, `bench/cluttered.py`;
        the README's collision-free row, ``bench/RESULTS.md``): without
        the free space the SLAM's own map leaves contacts, with the filter
        as without it (the obstacles struck hold no map point); on a
        perfect map few are left, fewer with the margin and the intrusion
        term. ``unseen_speed`` and ``max_speed`` (off) were measured only
        with other options.
    free_space: the 3-D pair on the SLAM's map also brakes before the
        space no line of sight of the SLAM has crossed
        (`uavlab.systems.vision.free_space.FreeSpaceMap` in the room's bounding
        box, 0.15 m voxels; the filter's ``unknown_stop_distance`` 0.55 m
        to a voxel's centre, each of 8 azimuth sectors braked for); logged
        as ``free_space/*``, the carved voxels as ``free_space/voxels``
        (grey in the top view), metric ``free_space_false_free``. On by
        default: no contacts where the SLAM's map alone left them (the
        README's collision-free row: travel heading, SLAM localization
        and map, 45 s); the price is progress: the drone flies a third of
        the reference's path (``flown_path_ratio``) and gives the
        reference up most of the run (a forward camera sees a cone: the
        space beside, above and below the drone that it has not looked at
        stays unknown, and the hull is kept 0.55 m plus the margin from
        it, see ``planner``). The unknown space's sectors must be braked
        for at once (applied one after another, a drone was pushed
        through a pole);
        the margin, the intrusion term and leaving the drone's own ball
        unknown each removed contacts. ``unobserved_speed`` (creeping
        into never-observed space, 0 by default) flies more of the path
        but collides. The per-seed figures: ``bench/RESULTS.md``.
    planner: the local planner in the carved map
        (`uavlab.systems.planning.local_planner.LocalPlanner`: a detour through
        known free space where the lemniscate runs through unknown or
        occupied space, to its next reachable point; the travel heading
        looks at the unknown space ahead); with the free space on the
        SLAM's map only, and off with the governed pace or the weave;
        logged as ``planner/*``. Its passable voxels keep 0.55 m from
        every voxel not known free, 0.3 m up and down (the hull is flat:
        with one clearance all round few voxels stay passable), and the
        braking filter counts the unknown space the same way
        (``unknown_stop_distance`` 0.55 m, ``unknown_vertical_scale``
        0.55/0.3). Not less than 0.55 m: a voxel a line of sight grazed
        counts as free, so the surface may lie a voxel's diagonal nearer
        than the nearest unknown voxel's centre. The route clock
        (``planner.max_lead``) is off: measured worse. The per-seed
        figures: ``bench/RESULTS.md``.
    """

    source: Literal["map", "truth"] = "map"
    mode: Literal["auto", "frontal", "3d"] = "auto"
    repulsion: PotentialFieldParams = field(
        default_factory=PotentialFieldParams)
    distance: ObstacleDistanceParams = field(
        default_factory=ObstacleDistanceParams)
    repulsion_3d: PotentialFieldParams = field(
        default_factory=PotentialFieldParams)
    distance_3d: ObstacleDistance3dParams = field(
        default_factory=lambda: ObstacleDistance3dParams(
            radius=0.7, statistic="min", use_field_of_view=False))
    climb_unit: float = 0.5
    yield_distance: float = 0.6
    memory: bool = False
    approach_limit: ApproachLimitParams = field(
        default_factory=lambda: ApproachLimitParams(
            intrusion_gain=1.0, std_margin=2.0, unknown_stop_distance=0.55,
            unknown_vertical_scale=0.55 / 0.3))
    free_space: FreeSpaceParams = field(default_factory=FreeSpaceParams)
    planner: LocalPlannerParams = field(
        default_factory=lambda: LocalPlannerParams(
            clearance=0.55, vertical_clearance=0.3))

    def __post_init__(self):
        require(math.isfinite(self.climb_unit) and self.climb_unit >= 0,
                "climb_unit", "must be >= 0 m/s")
        require(math.isfinite(self.yield_distance)
                and self.yield_distance >= 0, "yield_distance",
                "must be >= 0 m")

    def resolved_mode(self, layout: str) -> str:
        """frontal | 3d: ``mode``, or by the world's layout when auto."""
        if self.mode != "auto":
            return self.mode
        return "3d" if layout == "cluttered" else "frontal"


@dataclass(frozen=True)
class YawConfig:
    """Where the forward camera looks.

    mode: fixed (the thesis's constant psi_d (4.20): the camera on the
        front wall; the lemniscate's sideways and backward legs are flown
        blind) | travel (turned toward the direction of travel,
        `uavlab.systems.references.heading.TravelHeading`, so that the sparse map
        holds what lies ahead) | auto (the default: travel in the
        cluttered world, fixed by the wall). The free space
        (``avoidance.free_space``) needs the camera to look where the
        drone goes: with the fixed yaw the lemniscate's backward legs are
        never seen (every contact without it far off the camera's axis;
        ``bench/RESULTS.md``).
    travel: the travel heading's lead, lag and rate limits; it starts
        turning at 5 s, once the lemniscate's ramp is flown (the SLAM's
        first map is built on the front wall, where it starts), and turns
        at most 1.5 rad per metre flown (``turn_per_metre``: turned in
        place, the camera sees views the SLAM cannot triangulate, and the
        SLAM loses its track). Its ``min_rate`` and ``chase_distance`` (a
        held drone still turning, toward its reference; off) measured no
        better with the free space (``bench/RESULTS.md``).
    """

    mode: Literal["auto", "fixed", "travel"] = "auto"
    travel: TravelHeadingParams = field(
        default_factory=lambda: TravelHeadingParams(start_time=5.0,
                                                    turn_per_metre=1.5))

    def resolved_mode(self, layout: str) -> str:
        """fixed | travel: ``mode``, or by the world's layout when auto."""
        if self.mode != "auto":
            return self.mode
        return "travel" if layout == "cluttered" else "fixed"


@dataclass(frozen=True)
class GovernorConfig:
    """The lemniscate's pace (`uavlab.systems.references.governor`).

    mode: nominal (the thesis's reference, its own pace) | governed
        (slower without a metric map, while the camera looks away from the
        path and near obstacles of the sparse map) | auto (governed in the
        cluttered world, nominal by the wall). Default nominal: governed,
        the drone collided no less, and with the free space it flew no
        farther (``bench/RESULTS.md``).
    params: the governor's factors.
    """

    mode: Literal["auto", "nominal", "governed"] = "nominal"
    params: GovernorParams = field(default_factory=GovernorParams)

    def resolved(self, layout: str) -> bool:
        """True when governed: ``mode``, or by the layout when auto."""
        if self.mode != "auto":
            return self.mode == "governed"
        return layout == "cluttered"


def _turning_slam() -> MonocularSlamParams:
    """The SLAM for a camera that turns and meets obstacles close ahead:
    bucketed ORB keypoints (``orb.detection=grid``: a textured obstacle in
    front of the sharper wall keeps its corners), keyframes every 0.2 s or
    when the tracked points fall below 80 % of the last keyframe's, each
    triangulated against the last and the two farthest keyframes looking
    the same way (``kf_pairing=parallax``). Measured in the cluttered
    world with the travel heading: the grid, then the parallax pairing,
    added to the faster keyframes cut the time the SLAM was lost and its
    position error; by the wall the same flight as
    with the PTAM-like defaults; the extraction costs about twice as much
    a frame (``bench/RESULTS.md``)."""
    return MonocularSlamParams(
        orb=OrbParams(detection="grid"), kf_min_interval_s=0.2,
        kf_overlap_ratio=0.8, kf_pairing="parallax", kf_neighbours=3)


@dataclass(frozen=True)
class SlamConfig(VisualLocalizationParams):
    """The visual chain of 4.2 (`uavlab.blocks.visual`: SLAM rate, SLAM and visual
    EKF settings) and whether it runs (``enabled``; with
    estimator=truth and avoidance.source=truth it only feeds the log);
    ``slam``: `_turning_slam`'s settings."""

    slam: MonocularSlamParams = field(default_factory=_turning_slam)
    enabled: bool = True


def _lemniscate() -> ReferenceConfig:
    return ReferenceConfig(shape="lemniscate", size=3.0, period=20.0,
                           altitude=1.0, ramp_time=3.0, start_time=2.0)


def _ardrone_controller() -> SlidingModeParams:
    """Table 4.1's k1 = 2, k2 = 25 on x and y. Table 4.1 gives no z gains:
    the AR.Drone's own altitude loop takes zdot_d, and k2 = 25 on the
    visual-inertial estimate's vertical velocity (ultrasonic at 20 Hz)
    drives a 1 Hz vertical limit cycle, so z uses k1 = 1, k2 = 3. The
    discontinuous gains are small, as 4.5.1 says ("small gains have been
    chosen in the discontinuous terms"): indoors the disturbance bound is
    a ~ 0.2 m/s^2, r2 = 0.25 > a, r1 = 0.5 > r2 + a, (4.13)-(4.17)."""
    return SlidingModeParams(
        twisting=TwistingGains(k1=(2.0, 2.0, 1.0), k2=(25.0, 25.0, 3.0),
                               r1=0.5, r2=0.25),
        mass=ArDroneParams().mass, max_tilt=ArDroneParams().euler_angle_max)


# the controller's feedback: the visual EKF, truth or any registered estimator
EstimatorChoice = estimator_choice("slam", "truth")


@dataclass(frozen=True)
class CollisionFreeConfig(FusionConfig, InertialSensorsConfig, ArDroneConfig,
                          RunConfig):
    """The experiment of 4.5.1: the run's fields, the AR.Drone's, its
    inertial sensors' and the fusion filters' sections (`uavlab.blocks.vehicles`,
    `uavlab.blocks.sensors`, `uavlab.blocks.fusion`) and the experiment's own fields.

    estimator: the controller's feedback: slam (the visual EKF), truth,
        or a registered chapter-3 fusion filter (ekf | bias_ekf | pf |
        pf_bias, `uavlab.blocks.estimators`) on the IMU, optic flow, ultrasonic,
        the AR.Drone's thrust and the visual EKF's position as its
        position fix.
    ardrone: the AR.Drone's body, firmware limits and autopilot.
    imu, optic_flow, ultrasonic, barometer, sensors: the inertial sensors
        of the visual EKF (and of the fusion filter).
    fusion, pf, bias_ekf: the fusion filter's tuning (estimator other
        than slam and truth).
    world: the room; ``world.layout=cluttered`` adds seeded boxes and poles
        around and across the lemniscate, placed from the run's seed
        (`uavlab.blocks.visual.room_clutter_seed`: stream 11 of `uavlab.blocks.seeding`).
    avoidance: the distance and repulsion pair (``avoidance.mode``).
    yaw: the camera's heading (``yaw.mode``: fixed on the front wall, or
        toward the direction of travel; auto: travel when cluttered).
    governor: the reference's pace (``governor.mode``: nominal, or slowed
        where the sparse map cannot vouch for the path; auto: governed
        when cluttered).
    weave: the lemniscate flown weaving across itself
        (`uavlab.systems.references.weave`: ``weave.amplitude`` > 0; the nominal
        pace only).
    hull_radius: the drone's body radius for the clearance metrics: half
        the indoor hull's 53 cm length [m] (body clearance = distance from
        the centre to the nearest obstacle box - hull_radius).
    give_up_error: the reference counts as given up while the true 3-D
        tracking error exceeds this [m] (cluttered metrics).
    away_clearance: "away from obstacles" = body clearance above this [m]
        (cluttered metrics).
    slowed_pace: the governed reference counts as slowed while its pace is
        below this fraction of the nominal (cluttered metrics).
    """

    duration: float = 45.0
    estimator: EstimatorChoice = "slam"
    reference: ReferenceConfig = field(default_factory=_lemniscate)
    world: RoomParams = field(default_factory=RoomParams)
    camera: ForwardCameraParams = field(default_factory=ForwardCameraParams)
    controller: SlidingModeParams = field(default_factory=_ardrone_controller)
    avoidance: AvoidanceConfig = field(default_factory=AvoidanceConfig)
    yaw: YawConfig = field(default_factory=YawConfig)
    governor: GovernorConfig = field(default_factory=GovernorConfig)
    weave: WeaveParams = field(default_factory=WeaveParams)
    slam: SlamConfig = field(default_factory=SlamConfig)
    frames: tuple[float, ...] = (4.0, 8.0, 12.0, 20.0)  # saved images [s]
    log_period: float = 0.01  # [s]
    collision_distance: float = 0.3  # target: true distance stays above [m]
    away_repulsion: float = 0.02  # |F_rep| below this counts as away [rad]
    hull_radius: float = 0.265
    give_up_error: float = 0.5
    away_clearance: float = 0.5
    slowed_pace: float = 0.5

    def __post_init__(self):
        super().__post_init__()
        require(math.isfinite(self.log_period) and self.log_period > 0,
                "log_period", "must be > 0 s")
        require(not self.slam.enabled or self.camera.render, "camera.render",
                "must be true when slam.enabled (the SLAM needs images)")
        if self.estimator != "truth" or self.avoidance.source == "map":
            require(self.slam.enabled and self.camera.render, "slam.enabled",
                    f"estimator={self.estimator} and avoidance.source="
                    f"{self.avoidance.source} need the SLAM and the rendered "
                    "camera (slam.enabled=true, camera.render=true)")
        require(self.world.wall_distance > 0.3, "world.wall_distance",
                "must be > 0.3 m (the drone starts at the centre)")
        require(math.isfinite(self.slowed_pace)
                and 0 <= self.slowed_pace <= 1, "slowed_pace",
                "must be in [0, 1]")
        for name in ("hull_radius", "give_up_error", "away_clearance"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name,
                    "must be >= 0 m")
        require(self.weave.amplitude == 0 or not self.governed,
                "weave.amplitude", "must be 0 with the governed pace "
                "(governor.mode=governed, or auto in the cluttered world)")

    @property
    def avoidance_mode(self) -> str:
        """frontal | 3d (`AvoidanceConfig.resolved_mode`)."""
        return self.avoidance.resolved_mode(self.world.layout)

    @property
    def governed(self) -> bool:
        """Whether the reference's pace is governed
        (`GovernorConfig.resolved`)."""
        return self.governor.resolved(self.world.layout)

    @property
    def yaw_mode(self) -> str:
        """fixed | travel (`YawConfig.resolved_mode`)."""
        return self.yaw.resolved_mode(self.world.layout)


def world_of(config: CollisionFreeConfig):
    """The run's `World` (the room and, cluttered, the seeded obstacles)."""
    from uavlab.blocks.visual import room_clutter_seed
    from uavlab.systems.plants.world import World

    return World(config.world.world_params(
        centre=config.reference.center,
        wall_yaw=long_axis_yaw(config.reference),
        clutter_seed=room_clutter_seed(config.seed),
        path_size=config.reference.size,
        path_altitude=config.reference.altitude))
