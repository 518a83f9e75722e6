"""collision-free's config: the sections of `CollisionFreeConfig` and
the run's `World` (`world_of`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
)
from systems.controllers.approach_limit import ApproachLimitParams
from systems.controllers.potential_field import PotentialFieldParams
from systems.controllers.sliding_mode import (
    SlidingModeParams,
    TwistingGains,
)
from systems.estimators.fusion_system import FusionParams
from systems.estimators.particle_filter import ParticleFilterParams
from systems.planning.local_planner import LocalPlannerParams
from systems.plants.ardrone import ArDroneParams
from systems.references import ReferenceConfig, long_axis_yaw
from systems.references.governor import GovernorParams
from systems.references.heading import TravelHeadingParams
from systems.references.weave import WeaveParams
from systems.sensors.altimeter import UltrasonicParams
from systems.sensors.imu import ImuParams
from systems.sensors.optic_flow import OpticFlowParams
from systems.vision.features import OrbParams
from systems.vision.free_space import FreeSpaceParams
from systems.vision.monocular_slam import MonocularSlamParams
from systems.vision.obstacle_distance import (
    ObstacleDistance3dParams,
    ObstacleDistanceParams,
)
from uavlab.config import require


@dataclass(frozen=True)
class AvoidanceConfig:
    """(4.22) window and (4.23) field; Table 4.1 values as defaults.

    source: what the distance reads: map (the SLAM's sparse map) | truth
        (frontal: the room's exact geometry; 3d: a perfect map, points on
        every box's faces, `diagrams.collision_free.surface_points`).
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
        (`systems.vision.obstacle_distance.ObstacleDistance3dParams`),
        tuned here on a perfect map (avoidance.source=truth, seeds 0-3):
        the whole map, not only the camera's view (the forward camera
        holds the yaw at the front wall, so the lemniscate's sideways and
        backward legs fly out of its view: with the view filter the drone
        met obstacles it could not see, 4 contacts at seed 0), a 0.7 m
        corridor (hull 0.265 m + margin) and the nearest point's distance
        (min; the mean of 5 let a stalled drone graze a crate at seed 1).
        Not adopted (measured on the perfect map, seed 0, true feedback,
        45 s, 0 contacts with these defaults): proximity_radius 0.6 +
        hold_s 0.5 + min_points 3 gave 3 contacts, with repulsion_3d's
        max_command 2.0 as well 7 (the stiffer field throws the drone
        about the room: tracking error away from obstacles 3.7 m).
    climb_unit: the 3-D field's climb rate per normalised unit [m/s].
    yield_distance: the 3-D pair: within it of the nearest obstacle the
        tracking command loses its component toward it
        (`systems.controllers.potential_field.yield_command`; 0: never,
        the thesis's plain sum) [m]. 0.6 m: the hull's 0.265 m and a
        margin. Where the reference runs through an obstacle the saturated
        field (0.315 rad) and the saturated tracking command (0.30 rad)
        balance and the drone was pressed into it (seed 0: 1.7 s in
        contact with the field saturated and the map seeing the crate at
        0.12 m); yielding, no contact there.
    memory: the 3-D pair also reads the SLAM's earlier maps, kept in the
        world frame across map resets
        (`systems.vision.map_memory.SparseMapMemory`). Off: measured with
        the travel heading, seeds 0/2, 6/5 contacts with it and without
        (min clearance -0.19/-0.41 m against -0.40/-0.43 m).
    approach_limit: the 3-D pair's braking-distance filter on the flown
        command (`systems.controllers.approach_limit.ApproachLimit`: the
        speed toward any point of the same map within ``range`` kept low
        enough to stop at ``stop_distance``, centre to point, plus
        ``std_margin`` 2 times the visual EKF's position std; inside it
        the drone must move back out at ``intrusion_gain`` 1 m/s per m;
        the frontal pair flies without it); logged as ``approach/*``.
        Measured with the travel heading (45 s, `bench/cluttered.py`):
        with ``free_space`` (the defaults) see there. Without the free
        space, on the SLAM's own map and without the margin and intrusion
        terms: 2/7/5/1/5/5/2/2 contacts on seeds 0-7 (29), 0/2/6/0/4/6/2/2
        (22) before the visual EKF's map-offset state, 6/2/5/0/5/6/0/5
        (29) without the filter: the obstacles struck hold no map point.
        On the perfect map with SLAM localization: 0/2/0/0/0/0/0/0 on
        seeds 0-7 with these defaults (84-110 % of the path flown; the
        seed-1 contacts came with the visual EKF 0.45 m off, position NEES
        25), 0/4/0/0/0/0/0/0 without the margin and the intrusion term. ``unseen_speed`` and ``max_speed`` (off)
        were measured only with other options: the governed pace +
        max_speed 1 m/s gave 1/3/2 on seeds 2/1/3, max_speed 1 +
        unseen_speed 0.3 beyond 1 rad + the map memory 3/8/0.
    free_space: the 3-D pair on the SLAM's map also brakes before the
        space no line of sight of the SLAM has crossed
        (`systems.vision.free_space.FreeSpaceMap` in the room's bounding
        box, 0.15 m voxels; the filter's ``unknown_stop_distance`` 0.45 m
        to a voxel's centre, each of 8 azimuth sectors braked for); logged
        as ``free_space/*``, the carved voxels as ``free_space/voxels``
        (grey in the top view), metric ``free_space_false_free``. On by
        default: measured on seeds 0-11 (travel heading, SLAM localization
        and map, 45 s) 0 contacts on every seed, min body clearance
        0.30-0.66 m, 0.2-0.9 % of the carved voxels inside an obstacle;
        the price is progress: the drone flies 28-40 % of the reference's
        path (``flown_path_ratio``) and gives the reference up 31-33 s of
        45 (a forward camera sees a cone: the space beside, above and below
        the drone that it has not looked at stays unknown, and the hull is
        kept 0.45 m plus the margin from it). Seed 10 showed the unknown
        space's sectors must be braked for at once (applied one after
        another, 1 contact: pushed through a pole). Without the margin
        (``std_margin`` 0) 0/0/0/3/0/0/2/0/0/0 on seeds 0-9; without the
        intrusion term as well 1/2 contacts on seeds 1/2; with the drone's
        own ball marked free at every step (it carved its way into the
        unknown as it crept) 1 on seed 1. ``unobserved_speed`` 0.15 m/s
        (creeping into never-observed space, 0 by default): 49-83 % of the
        path flown, but 3 contacts on seeds 0-11 (seeds 7, 8, 10; measured
        with the sectors braked one after another).
    planner: the local planner in the carved map
        (`systems.planning.local_planner.LocalPlanner`: a detour through
        known free space where the lemniscate runs through unknown or
        occupied space, to its next reachable point; the travel heading
        looks at the unknown space ahead); with the free space on the
        SLAM's map only, and off with the governed pace or the weave;
        logged as ``planner/*``. Its passable voxels keep 0.55 m from
        every voxel not known free, 0.3 m up and down (the hull is flat;
        measured on seed 0's carving after 20 s: 17 passable voxels with
        0.5 m all round, 296 with 0.45/0.3 m), and the braking filter
        counts the unknown space the same way (``unknown_stop_distance``
        0.55 m, ``unknown_vertical_scale`` 0.55/0.3). With 0.45 m (and
        the filter's 0.45 m) seed 0 met a crate twice (min body clearance
        -0.04 m at 31 s: a voxel a line of sight grazed counts as free,
        so the surface may lie a voxel's diagonal nearer than the nearest
        unknown voxel's centre). Not adopted (seeds 0/1/2, 45 s, route
        progress; defaults 0.10/0.52/0.52): the route clock
        (``planner.max_lead`` 1 s: the reference waits for the drone)
        0.08/0.33/0.07 (3 s: 0.08/0.07/0.07; the SLAM never lost, but the
        drone kept on detours); ``approach_limit.unobserved_speed`` 0.15
        0.15/0.55/0.50 (0 contacts; min clearance 0.13-0.21 m).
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
        `systems.references.heading.TravelHeading`, so that the sparse map
        holds what lies ahead) | auto (the default: travel in the
        cluttered world, fixed by the wall). The free space
        (``avoidance.free_space``) needs the camera to look where the
        drone goes: with the fixed yaw the lemniscate's backward legs are
        never seen (seed 0: every contact without it 103-173 deg off the
        camera's axis). Before the free space, contacts on seeds 0-7
        (SLAM localization and map, 45 s, `bench/cluttered.py`) were
        3/5/4/2/4/4/2/3 fixed (27), 6/2/5/0/5/6/0/5 travel (29).
    travel: the travel heading's lead, lag and rate limits; it starts
        turning at 5 s, once the lemniscate's ramp is flown (the SLAM's
        first map is built on the front wall, where it starts), and turns
        at most 1.5 rad per metre flown (``turn_per_metre``: turned in
        place, the camera sees views the SLAM cannot triangulate; seed 2,
        tracking lost 12.3 s without it, 1.4 s with it). Its
        ``min_rate`` and ``chase_distance`` (a held drone still turning,
        toward its reference; off) measured no better with the free space:
        min_rate 0.3 rad/s + chase_distance 0.5 m flew 0.33/0.30 of the
        path on seeds 2/5, 0.29/0.34 without.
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
    """The lemniscate's pace (`systems.references.governor`).

    mode: nominal (the thesis's reference, its own pace) | governed
        (slower without a metric map, while the camera looks away from the
        path and near obstacles of the sparse map) | auto (governed in the
        cluttered world, nominal by the wall). Default nominal: measured
        with the fixed yaw at seed 0 on a perfect map and true feedback,
        governed 1 contact (min clearance -0.20 m), nominal none (0.17 m);
        on the SLAM map 5 contacts either way. With the free space, the
        governed pace waiting for the drone (``lag_min_factor`` 0) and the
        heading's min_rate 0.3 + chase_distance 0.5: 0/0 contacts on seeds
        2/6, the drone flying 5.4/5.7 m in 45 s (no more than without).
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
    world with the travel heading, seed 0 (45 s): tracking lost 16.1 s and
    SLAM position RMSE 0.29 m with the faster keyframes alone, 12.3 s /
    0.073 m with the grid too, 2.8 s / 0.029 m with the parallax pairing
    as well; with the fixed yaw, seeds 0-7: RMSE 0.025-0.048 m, lost
    0.2-4.1 s. By the wall (seeds 0/1) the same flight as with the
    PTAM-like defaults: min true wall distance 1.237/1.268 m
    (1.242/1.276 m), localization RMSE 0.033/0.023 m (0.037/0.025 m); the
    extraction costs 27 ms a frame instead of 12."""
    return MonocularSlamParams(
        orb=OrbParams(detection="grid"), kf_min_interval_s=0.2,
        kf_overlap_ratio=0.8, kf_pairing="parallax", kf_neighbours=3)


@dataclass(frozen=True)
class SlamConfig(VisualLocalizationParams):
    """The visual chain of 4.2 (`blocks.visual`: SLAM rate, SLAM and visual
    EKF settings) and whether it runs (``enabled``; with
    localization=truth and avoidance.source=truth it only feeds the log);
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


@dataclass(frozen=True)
class CollisionFreeConfig:
    """The experiment of 4.5.1.

    localization: the controller's feedback: slam (the visual EKF), truth,
        or a chapter-3 fusion filter (ekf | pf | bias_ekf) on the IMU,
        optic flow, ultrasonic, the AR.Drone's thrust and the visual EKF's
        position as its position fix.
    imu, optic_flow, ultrasonic: the inertial sensors of the visual EKF
        (and of the fusion filter).
    fusion, pf: the fusion filter's tuning (localization=ekf|pf|bias_ekf).
    world: the room; ``world.layout=cluttered`` adds seeded boxes and poles
        around and across the lemniscate, placed from the run's seed
        (`blocks.visual.room_clutter_seed`: stream 11 of `blocks.seeding`).
    avoidance: the distance and repulsion pair (``avoidance.mode``).
    yaw: the camera's heading (``yaw.mode``: fixed on the front wall, or
        toward the direction of travel; auto: travel when cluttered).
    governor: the reference's pace (``governor.mode``: nominal, or slowed
        where the sparse map cannot vouch for the path; auto: governed
        when cluttered).
    weave: the lemniscate flown weaving across itself
        (`systems.references.weave`: ``weave.amplitude`` > 0; the nominal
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
    seed: int = 0
    localization: Literal["slam", "truth", "ekf", "pf", "bias_ekf"] = "slam"
    reference: ReferenceConfig = field(default_factory=_lemniscate)
    world: RoomParams = field(default_factory=RoomParams)
    camera: ForwardCameraParams = field(default_factory=ForwardCameraParams)
    controller: SlidingModeParams = field(default_factory=_ardrone_controller)
    ardrone: ArDroneParams = field(default_factory=ArDroneParams)
    avoidance: AvoidanceConfig = field(default_factory=AvoidanceConfig)
    yaw: YawConfig = field(default_factory=YawConfig)
    governor: GovernorConfig = field(default_factory=GovernorConfig)
    weave: WeaveParams = field(default_factory=WeaveParams)
    slam: SlamConfig = field(default_factory=SlamConfig)
    imu: ImuParams = field(default_factory=ImuParams)
    optic_flow: OpticFlowParams = field(default_factory=OpticFlowParams)
    ultrasonic: UltrasonicParams = field(default_factory=UltrasonicParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    pf: ParticleFilterParams = field(default_factory=ParticleFilterParams)
    frames: tuple[float, ...] = (4.0, 8.0, 12.0, 20.0)  # saved images [s]
    log_period: float = 0.01  # [s]
    collision_distance: float = 0.3  # target: true distance stays above [m]
    away_repulsion: float = 0.02  # |F_rep| below this counts as away [rad]
    hull_radius: float = 0.265
    give_up_error: float = 0.5
    away_clearance: float = 0.5
    slowed_pace: float = 0.5

    def __post_init__(self):
        require(math.isfinite(self.log_period) and self.log_period > 0,
                "log_period", "must be > 0 s")
        require(not self.slam.enabled or self.camera.render, "camera.render",
                "must be true when slam.enabled (the SLAM needs images)")
        if self.localization != "truth" or self.avoidance.source == "map":
            require(self.slam.enabled and self.camera.render, "slam.enabled",
                    f"localization={self.localization} and avoidance.source="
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
    from blocks.visual import room_clutter_seed
    from systems.plants.world import World

    return World(config.world.world_params(
        centre=config.reference.center,
        wall_yaw=long_axis_yaw(config.reference),
        clutter_seed=room_clutter_seed(config.seed),
        path_size=config.reference.size,
        path_altitude=config.reference.altitude))
