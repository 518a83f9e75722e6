"""Scenario ``collision-free``: lemniscate tracking close to a wall, 4.5.1.

The AR.Drone flies the 3 m lemniscate (Table 4.1 gains, twisting 2-SM
(4.4)-(4.21)) in a textured room whose front wall is ``world.wall_distance``
metres from the lemniscate's centre, across its long axis. The forward
camera (640x360, 30 Hz, rendered by VTK) feeds the PTAM-like monocular
SLAM; its sparse map gives the frontal distance d (4.22), and the saturated
repulsive potential (4.23) bends the path away from the wall (4.24)-(4.25),
Figs. 4-3 to 4-8.

``--set world.layout=cluttered`` (the thesis's future work 7.3): the room
also holds 10 boxes and poles placed from the run's seed around and across
the lemniscate at different heights
(`systems.plants.world.cluttered_obstacles`; three stand on the path);
``avoidance.mode`` (auto: 3d there) swaps the frontal pair for the 3-D distance on the sparse map
(`ObstacleDistance3d`: the nearest map points in a corridor along the
direction of travel, above and below) and the 3-D repulsion
(`CollisionAvoidance3d`: (4.23)'s magnitude away from them, on roll, pitch
and the climb rate). Metrics: the minimum true body clearance (the exact
distance from the logged true centre to the nearest obstacle box minus
``hull_radius``), contacts, the time the reference was given up (true 3-D
error > ``give_up_error``), tracking away from obstacles; plots
``clutter_top.png`` (footprints) and ``clearance.png``; the replay draws
the obstacles. ``python bench/cluttered.py`` runs the seeds.
Within ``avoidance.yield_distance`` (0.6 m) of a mapped obstacle the
tracking command loses its component toward it
(`systems.controllers.potential_field.yield_command`); the flown command
then passes the braking-distance filter
(`systems.controllers.approach_limit.ApproachLimit`,
``avoidance.approach_limit``: the speed toward any map point within 2 m
kept low enough to stop 0.5 m from it, plus twice the estimate's std;
logged as ``approach/*``). The same filter brakes before the space the
SLAM has not seen (``avoidance.free_space``,
`systems.vision.free_space.FreeSpaceMap`: voxels carved free along the
lines of sight from the camera to the map points it tracks; an obstacle
without map points hides what is behind it, so its voxels stay unknown),
and the SLAM runs with bucketed keypoints and parallax-paired keyframes
(`_turning_slam`). ``yaw.mode=travel`` (auto: in the cluttered world)
turns the camera toward the direction of travel
(`systems.references.heading.TravelHeading`, rate-limited to 0.4 rad/s
and to 1.5 rad per metre flown, into the sliding mode's yaw channel) so
that the map is built where the drone goes; see `YawConfig`. Metric
``flown_path_ratio``: the path flown over the reference's (a drone held
before unknown space flies less). ``governor.mode=governed`` flies the lemniscate at a governed pace
(`systems.references.governor.ReferenceGovernor`: slower while the
camera looks away from the path and near obstacles of the sparse map;
logged as ``governor/*``, metrics ``reference_slowed_time`` and
``reference_delay``); off by default, see `GovernorConfig`.
``weave.amplitude`` > 0 flies the lemniscate weaving across itself
(`systems.references.weave.Weave`: the obstacle ahead, at the focus of
expansion, is seen from both sides and triangulated; the heading follows
the lemniscate itself); off by default. The heading is logged as
``heading/*``.

``--set estimator=slam|truth|ekf|bias_ekf|pf|pf_bias`` selects the
controller's feedback: the fused visual-inertial estimate (the visual EKF),
the true state, or a registered chapter-3 filter (`blocks.estimators`: EKF
(3.5)-(3.15), bias EKF, particle filter (3.16)-(3.23), bias PF) on the IMU, optic flow, ultrasonic and the
AR.Drone's thrust with the visual EKF's metric position as its position
fix (`blocks.visual`, `blocks.estimators`); ``--set
avoidance.source=map|truth`` where d comes from (the sparse map, or the
room's exact geometry); ``--set avoidance.repulsion.enabled=false`` flies
without avoidance.

Log groups: ``truth/*`` (position, rpy, velocity, angular_velocity; 100 Hz),
``reference/*`` (position, velocity, acceleration), ``command/*`` (phi_d,
theta_d, zdot_d, psidot_d, Fig. 4-8), ``avoidance/repulsive_force``,
``obstacle/*`` (distance_estimate, valid, distance_true,
wall_distance; 30 Hz), ``feedback/*`` (the estimate fed to the controller,
unless estimator=truth), ``<estimator>/*`` for every estimator
(`blocks.logs.log_estimate`: ``visual_ekf`` with the SLAM, and the fusion
filter named by ``estimator``: position, rpy, velocity, euler_rates,
their std and valid; 100 Hz), and
with SLAM: ``slam/*`` (30 Hz: ``position`` metric and fused, ``rpy``,
``velocity``, ``position_std``, ``tracking`` 0/1, ``scale`` m per map unit,
``visual_valid``), ``vision/*`` (the SLAM's rate: ``tracking``,
``quality``, ``map_id``, ``frame_time``, ``map_points`` count,
``timings_ms``, ``p_MC``), ``map/points`` (the final sparse map, world
frame, N x 3) and ``map/points_M`` (the same in the map frame). The 3-D
pair (``avoidance.mode=3d``) logs ``avoidance/*`` as ``repulsive_vector``
(3, normalised), ``angle_offset`` (2) and ``climb_rate_offset`` instead,
and ``obstacle/*`` also has ``direction`` (3), ``num_points`` and
``clearance`` (the true distance from the centre to the nearest obstacle
box, negative inside: minus ``hull_radius`` it is the body clearance);
``approach/*`` (excess [m/s], distance [m], binding: 1 map, 2 speed
limit, 3 unknown space, 0 free) and ``flown_command/*`` (the command after
it, the names of ``command/*``) with the braking-distance filter,
``free_space/*`` (free_fraction of the room, unknown_near: the unknown
voxels within range) and ``free_space/voxels`` (the carved voxels' centres
at the end) with the free-space map, ``heading/*`` (psi_d,
psidot_d) with the travel heading, ``governor/*`` with the governed pace.
Camera frames with the tracked features drawn go to ``frames/*.png``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from blocks.estimators import estimator_choice, estimator_names
from blocks.logs import (
    ARDRONE_COMMAND,
    STATE_SIGNALS,
    log_command,
    log_estimate,
    log_reference,
    log_truth,
)
from blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
    log_visual_localization,
)
from diagrams.collision_free import build_collision_free
from systems.controllers.approach_limit import ApproachLimitParams
from systems.controllers.potential_field import (
    PotentialFieldParams,
    Repulsion3dParams,
)
from systems.controllers.sliding_mode import (
    SlidingModeParams,
    TwistingGains,
)
from systems.estimators.bias_ekf import BiasEkfParams
from systems.estimators.fusion_system import FusionParams
from systems.estimators.particle_filter import ParticleFilterParams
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
from systems.vision.map_memory import MapMemoryParams
from systems.vision.monocular_slam import MonocularSlamParams
from systems.vision.obstacle_distance import (
    ObstacleDistance3dParams,
    ObstacleDistanceParams,
)
from uavlab.config import require
from uavlab.plotting import interp_rows
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check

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
        default_factory=lambda: ApproachLimitParams(intrusion_gain=1.0,
                                                    std_margin=2.0))
    free_space: FreeSpaceParams = field(default_factory=FreeSpaceParams)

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
class CollisionFreeConfig:
    """The experiment of 4.5.1.

    estimator: the controller's feedback: slam (the visual EKF), truth,
        or a registered chapter-3 fusion filter (ekf | bias_ekf | pf |
        pf_bias, `blocks.estimators`) on the IMU, optic flow, ultrasonic,
        the AR.Drone's thrust and the visual EKF's position as its
        position fix.
    imu, optic_flow, ultrasonic: the inertial sensors of the visual EKF
        (and of the fusion filter).
    fusion, pf, bias_ekf: the fusion filter's tuning (estimator other
        than slam and truth).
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
    estimator: EstimatorChoice = "slam"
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
    bias_ekf: BiasEkfParams = field(default_factory=BiasEkfParams)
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


def build(config: CollisionFreeConfig, session) -> BuiltRun:
    from pydrake.systems.primitives import Multiplexer

    c = config
    frames_dir = None
    if session is not None and session.out_dir is not None:
        frames_dir = session.out_dir / "frames"
    h = build_collision_free(
        reference=c.reference, world=c.world, ardrone=c.ardrone,
        controller=c.controller, estimator=c.estimator,
        camera=c.camera, visual=c.slam if c.slam.enabled else None,
        imu=c.imu, optic_flow=c.optic_flow, ultrasonic=c.ultrasonic,
        fusion=c.fusion, pf=c.pf, bias_ekf=c.bias_ekf,
        avoidance_source=c.avoidance.source,
        repulsion=c.avoidance.repulsion, distance=c.avoidance.distance,
        seed=c.seed, frames=c.frames, frames_dir=frames_dir,
        avoidance_mode=c.avoidance_mode, distance3d=c.avoidance.distance_3d,
        repulsion3d=Repulsion3dParams(repulsion=c.avoidance.repulsion_3d,
                                      climb_unit=c.avoidance.climb_unit,
                                      command_offsets="climb",
                                      yield_distance=c.avoidance
                                      .yield_distance),
        heading=c.yaw.travel if c.yaw_mode == "travel" else None,
        governor=c.governor.params if c.governed else None,
        map_memory=MapMemoryParams() if c.avoidance.memory else None,
        weave=c.weave,
        approach_limit=replace(c.avoidance.approach_limit,
                               max_tilt=min(c.avoidance.approach_limit
                                            .max_tilt,
                                            c.ardrone.euler_angle_max),
                               gravity=c.ardrone.gravity)
        if c.avoidance.approach_limit.enabled else None,
        free_space=c.avoidance.free_space
        if c.avoidance.free_space.enabled else None)
    b = h.builder
    three_d = c.avoidance_mode == "3d"
    rec = SignalRecorder(b)
    period = c.log_period
    log_truth(rec, h.plant.GetOutputPort("state"), period)
    log_reference(rec, h.reference_port, period)
    if c.governed:
        rec.add("governor", h.reference.GetOutputPort("pace"),
                {"phase": 0, "pace": 1, "pace_rate": 2, "map_factor": 3,
                 "view_factor": 4, "obstacle_factor": 5, "lag_factor": 6},
                period=period)
    log_command(rec, h.controller.GetOutputPort("ardrone_command"),
                ARDRONE_COMMAND, period)
    if three_d:
        mux = b.AddNamedSystem("avoidance_log", Multiplexer([3, 2, 1]))
        for i, name in enumerate(("repulsive_vector", "angle_offset",
                                  "climb_rate_offset")):
            b.Connect(h.avoidance.GetOutputPort(name), mux.get_input_port(i))
        rec.add("avoidance", mux.get_output_port(),
                {"repulsive_vector": slice(0, 3),
                 "angle_offset": slice(3, 5), "climb_rate_offset": 5},
                period=period)
    else:
        rec.add("avoidance", h.avoidance.GetOutputPort("repulsive_force"),
                {"repulsive_force": 0}, period=period)
    if h.approach_limit is not None:
        rec.add("approach", h.approach_limit.GetOutputPort("limit"),
                {"excess": 0, "distance": 1, "binding": 2}, period=period)
        log_command(rec, h.drone_command, ARDRONE_COMMAND, period,
                    group="flown_command")
    if h.free_space is not None:
        rec.add("free_space", h.free_space.GetOutputPort("free_space"),
                {"free_fraction": 0, "unknown_near": 1}, period=period)
    if h.heading is not None:
        rec.add("heading", h.heading.GetOutputPort("yaw_reference"),
                {"psi_d": 0, "psidot_d": 1}, period=period)
    if c.estimator != "truth":
        rec.add("feedback", h.feedback, STATE_SIGNALS, period=period)
    for name, estimator in h.estimators.items():
        log_estimate(b, rec, name, estimator, period)
    if three_d:
        # distance_true: the exact distance along the velocity (the 3-D
        # distance's truth twin); clearance: true, centre, obstacles only
        mux = b.AddNamedSystem("obstacle_log",
                               Multiplexer([1, 1, 3, 1, 1, 1, 1]))
        ports = [h.obstacle.GetOutputPort(n) for n in (
            "distance", "valid", "direction", "num_points")] + [
            h.clearance.GetOutputPort("travel_distance"),
            h.true_distance.GetOutputPort("wall_distance"),
            h.clearance.GetOutputPort("obstacle_clearance")]
        for i, port in enumerate(ports):
            b.Connect(port, mux.get_input_port(i))
        rec.add("obstacle", mux.get_output_port(),
                {"distance_estimate": 0, "valid": 1,
                 "direction": slice(2, 5), "num_points": 5,
                 "distance_true": 6, "wall_distance": 7, "clearance": 8},
                period=1.0 / c.camera.rate)
    else:
        mux = b.AddNamedSystem("obstacle_log", Multiplexer([1, 1, 1, 1]))
        b.Connect(h.obstacle.GetOutputPort("distance"),
                  mux.get_input_port(0))
        b.Connect(h.obstacle.GetOutputPort("valid"), mux.get_input_port(1))
        b.Connect(h.true_distance.GetOutputPort("distance"),
                  mux.get_input_port(2))
        b.Connect(h.true_distance.GetOutputPort("wall_distance"),
                  mux.get_input_port(3))
        rec.add("obstacle", mux.get_output_port(),
                {"distance_estimate": 0, "valid": 1, "distance_true": 2,
                 "wall_distance": 3}, period=1.0 / c.camera.rate)
    collect = None
    if h.visual is not None:
        collect = log_visual_localization(b, rec, h.visual,
                                          estimate_period=1.0 / c.camera.rate)
    if h.free_space is not None:
        collect = _with_free_voxels(collect, h.free_space)
    diagram = b.Build()
    return BuiltRun(diagram=diagram, recorder=rec,
                    check=truth_check(h.plant), collect=collect, handles=h)


# -- metrics ---------------------------------------------------------------

def _with_free_voxels(collect, free_space):
    """``collect`` plus ``free_space/voxels``: the centres (K, 3) of the
    voxels carved free by the run's end."""

    def both(root_context):
        out = collect(root_context) if collect is not None else {}
        ctx = free_space.GetMyContextFromRoot(root_context)
        space = free_space.space(ctx)
        out["free_space/voxels"] = free_space.grid.centres(
            np.argwhere(space.free))
        return out

    return both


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


def repulsion_magnitude(config: CollisionFreeConfig, log: dict,
                        t=None) -> np.ndarray:
    """|F_rep| as an angle [rad] per ``avoidance/t`` sample (or at ``t``):
    the frontal law's |repulsive_force|, or command_unit |F| of the 3-D
    field."""
    ta = np.asarray(log["avoidance/t"])
    if "avoidance/repulsive_vector" in log:
        f = (config.avoidance.repulsion_3d.command_unit * np.linalg.norm(
            np.asarray(log["avoidance/repulsive_vector"]), axis=1))
    else:
        f = np.abs(np.asarray(log["avoidance/repulsive_force"]))
    return f if t is None else interp_rows(ta, f, t)


def metrics(config: CollisionFreeConfig, log: dict) -> dict:
    if config.avoidance_mode == "3d" or config.world.layout != "wall":
        out = clutter_metrics(config, log)
    else:
        out = wall_metrics(config, log)
    out.update(localization_metrics(config, log))
    return out


def clutter_metrics(config: CollisionFreeConfig, log: dict) -> dict:
    """True clearance (`World.clearance` on the logged truth, 100 Hz),
    collisions, time the reference was given up, tracking away from the
    obstacles, and the 3-D distance's error."""
    c = config
    out = {}
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    e3 = np.linalg.norm(p - ref, axis=1)
    world = world_of(c)
    centre = world.clearance(p)
    body = centre - c.hull_radius
    with_walls = world.clearance(p, include_walls=True) - c.hull_radius
    dt = np.diff(t, append=t[-1]) if t.size else t
    hull = (f"centre distance to the nearest obstacle box - hull_radius "
            f"{c.hull_radius:g} m")
    k = int(np.argmin(body)) if body.size else 0
    finite = np.isfinite(body)
    out["min_clearance"] = {
        "value": float(body[k]) if finite.any() else math.nan, "unit": "m",
        "target": 0.0, "note": hull + "; obstacles and the room's "
        "columns/crates, not the walls"}
    out["min_clearance_at"] = {"value": float(t[k]) if t.size else math.nan,
                               "unit": "s",
                               "note": world.nearest_obstacle(p[k])[1]
                               if t.size else ""}
    out["min_centre_clearance"] = {
        "value": float(np.min(centre)) if t.size else math.nan, "unit": "m",
        "note": "drone centre to the nearest obstacle box"}
    out["min_clearance_with_walls"] = {
        "value": float(np.min(with_walls)) if t.size else math.nan,
        "unit": "m", "note": hull + ", walls included"}
    hit = body < 0.0
    contacts = int(np.count_nonzero(hit[1:] & ~hit[:-1]) + (
        1 if hit.size and hit[0] else 0))
    out["collisions"] = {"value": contacts, "thesis": 0, "unit": "",
                         "note": "contacts: runs of samples with body "
                         "clearance < 0"}
    out["collision_samples"] = {"value": int(np.count_nonzero(hit)),
                                "unit": "", "note": "100 Hz truth samples"}
    out["collision_time"] = {"value": float(np.sum(dt[hit])), "unit": "s"}
    out["collision"] = {"value": int(contacts > 0), "thesis": 0, "unit": ""}
    out["obstacles"] = {"value": len(world.clutter), "unit": "",
                        "note": "clutter boxes and poles"}
    flying = t >= c.reference.start_time + c.reference.ramp_time
    given_up = flying & (e3 > c.give_up_error)
    out["reference_given_up_time"] = {
        "value": float(np.sum(dt[given_up])), "unit": "s",
        "note": f"true 3-D tracking error > give_up_error "
                f"{c.give_up_error:g} m"}
    if "governor/t" in log and len(log["governor/t"]):
        tg = np.asarray(log["governor/t"])
        pace = np.asarray(log["governor/pace"])
        dtg = np.diff(tg, append=tg[-1])
        slow = pace < c.slowed_pace
        out["reference_slowed_time"] = {
            "value": float(np.sum(dtg[slow])), "unit": "s",
            "note": f"the governor's pace < slowed_pace {c.slowed_pace:g} "
                    "of the nominal (no metric map, camera turned away, "
                    "obstacle near)"}
        out["reference_delay"] = {
            "value": float(tg[-1] - log["governor/phase"][-1]), "unit": "s",
            "note": "how far the governed reference is behind the nominal "
                    "one at the end"}
    f = repulsion_magnitude(c, log, t)
    sat = c.avoidance.repulsion_3d if c.avoidance_mode == "3d" \
        else c.avoidance.repulsion
    saturated = flying & (f >= 0.999 * sat.max_command * sat.command_unit)
    out["repulsion_saturated_time"] = {
        "value": float(np.sum(dt[saturated])), "unit": "s",
        "note": "|F_rep| at its saturation"}
    out["repulsion_active_fraction"] = {
        "value": float(np.mean(f[flying] >= c.away_repulsion))
        if flying.any() else 0.0, "unit": "",
        "note": f"|F_rep| >= away_repulsion {c.away_repulsion:g} rad"}
    away = flying & (body > c.away_clearance)
    out["tracking_rmse_away_from_obstacles"] = {
        "value": float(np.sqrt(np.mean(e3[away] ** 2))) if away.any()
        else math.nan, "unit": "m",
        "note": f"3-D error where body clearance > away_clearance "
                f"{c.away_clearance:g} m"}
    out["tracking_rmse"] = {
        "value": float(np.sqrt(np.mean(e3[flying] ** 2))) if flying.any()
        else math.nan, "unit": "m", "note": "3-D error"}
    out["max_tracking_error"] = {
        "value": float(np.max(e3[flying])) if flying.any() else math.nan,
        "unit": "m"}
    flown = float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)))
    asked = float(np.sum(np.linalg.norm(np.diff(ref[:, :2], axis=0),
                                        axis=1)))
    out["flown_path_ratio"] = {
        "value": flown / asked if asked > 0 else math.nan, "unit": "",
        "note": f"horizontal path flown {flown:.1f} m / the reference's "
                f"{asked:.1f} m (a drone held back flies less)"}
    est = np.asarray(log["obstacle/distance_estimate"])
    d_true = np.asarray(log["obstacle/distance_true"])
    valid = np.asarray(log["obstacle/valid"]) > 0.5
    safe = (c.avoidance.repulsion_3d if c.avoidance_mode == "3d"
            else c.avoidance.repulsion).safe_distance
    near = valid & (d_true <= safe)
    out["distance_estimate_error"] = {
        "value": float(np.sqrt(np.mean((est[near] - d_true[near]) ** 2)))
        if near.any() else math.nan, "unit": "m",
        "note": "estimate vs the exact distance along the velocity (3d) "
                "or the heading (frontal), within d_s"}
    out["distance_valid_fraction"] = {
        "value": float(np.mean(valid)) if valid.size else 0.0, "unit": ""}
    voxels = np.asarray(log.get("free_space/voxels", np.zeros((0, 3))))
    if voxels.size:
        out["free_space_false_free"] = {
            "value": float(np.mean(world.clearance(
                voxels, include_walls=True) < 0.0)), "unit": "",
            "note": "share of the voxels carved free whose centre lies "
                    "inside an obstacle or a wall"}
        out["free_space_voxels"] = {"value": int(len(voxels)), "unit": "",
                                    "note": "voxels carved free by the end"}
    return out


def wall_metrics(config: CollisionFreeConfig, log: dict) -> dict:
    out = {}
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    err = p - ref
    d_true = np.asarray(log["obstacle/distance_true"])
    wall = np.asarray(log["obstacle/wall_distance"])
    out["min_true_distance"] = {
        "value": float(np.min(d_true)) if d_true.size else math.nan,
        "unit": "m", "target": config.collision_distance}
    out["min_wall_distance"] = {
        "value": float(np.min(wall)) if wall.size else math.nan, "unit": "m"}
    out["collision"] = {
        "value": int(bool(d_true.size) and
                     float(np.min(d_true)) < config.collision_distance),
        "thesis": 0, "unit": ""}
    # Tracking where the repulsion is (almost) inactive, and overall.
    f_rep = interp_rows(log["avoidance/t"],
                        log["avoidance/repulsive_force"], t)
    flying = t >= config.reference.start_time + config.reference.ramp_time
    away = flying & (np.abs(f_rep) < config.away_repulsion)
    xy = np.linalg.norm(err[:, :2], axis=1)
    out["tracking_rmse_away_from_wall"] = {
        "value": float(np.sqrt(np.mean(xy[away] ** 2))) if away.any()
        else math.nan, "unit": "m"}
    out["tracking_rmse"] = {
        "value": float(np.sqrt(np.mean(xy[flying] ** 2))) if flying.any()
        else math.nan, "unit": "m"}
    out["repulsion_active_fraction"] = {
        "value": float(np.mean(~away[flying])) if flying.any() else 0.0,
        "unit": ""}
    # Wall-distance estimate within d_s.
    est = np.asarray(log["obstacle/distance_estimate"])
    valid = np.asarray(log["obstacle/valid"]) > 0.5
    near = valid & (d_true <= config.avoidance.repulsion.safe_distance)
    out["distance_estimate_error"] = {
        "value": float(np.sqrt(np.mean((est[near] - d_true[near]) ** 2)))
        if near.any() else math.nan, "unit": "m", "target": 0.3}
    out["distance_estimate_max_error"] = {
        "value": float(np.max(np.abs(est[near] - d_true[near])))
        if near.any() else math.nan, "unit": "m"}
    out["distance_valid_fraction"] = {
        "value": float(np.mean(valid)) if valid.size else 0.0, "unit": ""}
    return out


def localization_metrics(config: CollisionFreeConfig, log: dict) -> dict:
    out = {}
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    if "slam/t" in log and len(log["slam/t"]):
        ts = np.asarray(log["slam/t"])
        ps = np.asarray(log["slam/position"])
        truth_s = interp_rows(t, p, ts)
        ok = np.all(np.isfinite(ps), axis=1)
        e = np.linalg.norm(ps[ok] - truth_s[ok], axis=1)
        out["localization_rmse"] = {
            "value": float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan,
            "unit": "m", "target": 0.10}
        out["localization_max_error"] = {
            "value": float(np.max(e)) if e.size else math.nan, "unit": "m"}
        tracking = np.asarray(log["slam/tracking"]) > 0.5
        dt = np.diff(ts, append=ts[-1]) if ts.size else ts
        first = ts[np.argmax(tracking)] if tracking.any() else math.inf
        out["slam_initialised_at"] = {"value": float(first), "unit": "s"}
        out["tracking_lost_time"] = {
            "value": float(np.sum(dt[~tracking & (ts > first)])),
            "unit": "s", "note": "after the first map"}
        lam_true = true_map_scale(config, log)
        lam = np.asarray(log["slam/scale"])
        map_id = np.round(interp_rows(log["vision/t"], log["vision/map_id"],
                                      ts)) if "vision/t" in log else None
        rel, refused = [], 0
        plausible = np.array([config.slam.ekf.plausible_scale(float(x))
                              for x in lam], bool)
        if map_id is not None:
            for k, lt in lam_true.items():
                sel = (map_id == k) & np.isfinite(lam)
                refused += int(np.count_nonzero(sel & ~plausible))
                rel.extend(np.abs(lam[sel & plausible] / lt - 1.0))
        out["scale_error"] = {
            "value": float(np.sqrt(np.mean(np.square(rel)))) if rel
            else math.nan, "unit": "",
            "note": "RMS of |lambda_est / lambda_true - 1| once known, "
                    "over the scales the visual EKF accepts (scale_range)"}
        out["scale_refused_samples"] = {
            "value": refused, "unit": "",
            "note": "samples whose estimated scale the visual EKF refused "
                    "(outside scale_range: the map not used)"}
        out["maps"] = {"value": len(lam_true), "unit": ""}
    for name in ("visual_ekf",) + estimator_names():
        if f"{name}/t" in log and len(log[f"{name}/t"]):
            out[f"{name}_position_rmse"] = {
                "value": position_rmse(log, name), "unit": "m"}
    return out


def position_rmse(log: dict, group: str) -> float:
    """RMS of |``<group>/position`` - truth| where the estimate is valid."""
    te = np.asarray(log[f"{group}/t"])
    pe = np.asarray(log[f"{group}/position"])
    truth = interp_rows(log["truth/t"], log["truth/position"], te)
    ok = np.all(np.isfinite(pe), axis=1)
    if f"{group}/valid" in log:
        ok &= np.asarray(log[f"{group}/valid"]) > 0.5
    e = np.linalg.norm(pe[ok] - truth[ok], axis=1)
    return float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan


def true_map_scale(config, log) -> dict:
    """Metres per map unit of each SLAM map (map_id -> lambda), from the
    logged camera positions in the map (``vision/p_MC``) and the true camera
    positions: the median of |dp_W| / |dp_M| over tracked pairs 1 s apart
    that moved more than 0.2 m."""
    from systems.sensors.cameras import FORWARD_CAMERA

    if "vision/t" not in log or len(log["vision/t"]) < 2:
        return {}
    tv = np.asarray(log["vision/t"])
    frame_t = np.asarray(log["vision/frame_time"])
    p_M = np.asarray(log["vision/p_MC"])
    ids = np.asarray(log["vision/map_id"]).round().astype(int)
    ok = np.asarray(log["vision/tracking"]) > 0.5
    t = np.asarray(log["truth/t"])
    p = interp_rows(t, log["truth/position"], frame_t)
    rpy = interp_rows(t, log["truth/rpy"], frame_t)
    p_BC = np.asarray(FORWARD_CAMERA.p_BC)
    cy, sy = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    cp, sp = np.cos(rpy[:, 1]), np.sin(rpy[:, 1])
    # first column of R = Rz Ry Rx times p_BC (p_BC is along body x only)
    p_WC = p + p_BC[0] * np.column_stack([cy * cp, sy * cp, -sp])
    step = max(1, int(round(1.0 * config.slam.rate)))
    out = {}
    for k in np.unique(ids[ok]):
        if k < 1:
            continue
        ratios = []
        idx = np.nonzero(ok & (ids == k))[0]
        for i in idx:
            j = i + step
            if j >= len(tv) or not ok[j] or ids[j] != k:
                continue
            dw = np.linalg.norm(p_WC[j] - p_WC[i])
            dm = np.linalg.norm(p_M[j] - p_M[i])
            if dw > 0.2 and dm > 1e-9:
                ratios.append(dw / dm)
        if ratios:
            out[int(k)] = float(np.median(ratios))
    return out


# -- plots -----------------------------------------------------------------

def _wall_segment(config, half_width=4.5):
    yaw = long_axis_yaw(config.reference)
    c = np.asarray(config.reference.center, float)
    u = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-u[1], u[0]])
    face = c + config.world.wall_distance * u
    return face - half_width * left, face + half_width * left, u


def plots(config: CollisionFreeConfig, log: dict, folder) -> list:
    import matplotlib.pyplot as plt

    folder = str(folder)
    paths = []
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    tr = np.asarray(log["reference/t"])
    r = np.asarray(log["reference/position"])
    a, b, u = _wall_segment(config)
    has_slam = "slam/t" in log and len(log["slam/t"]) > 0

    def save(fig, name):
        path = f"{folder}/{name}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)

    # Fig. 4-3: 3D view.
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(r[:, 0], r[:, 1], r[:, 2], "k--", lw=1, label="reference")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "b", lw=1.5, label="UAV")
    h = 2.5
    xs = [a[0], b[0], b[0], a[0], a[0]]
    ys = [a[1], b[1], b[1], a[1], a[1]]
    zs = [0, 0, h, h, 0]
    ax.plot(xs, ys, zs, "r", lw=1.5, label="wall")
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.add_collection3d(Poly3DCollection(
        [list(zip(xs[:4], ys[:4], zs[:4]))], color="r", alpha=0.15))
    if "map/points" in log and len(log["map/points"]):
        mp = np.asarray(log["map/points"])
        ax.scatter(mp[:, 0], mp[:, 1], mp[:, 2], s=1, c="g", alpha=0.3,
                   label="sparse map")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Fig. 4-3: collision-free lemniscate tracking near a wall")
    ax.legend(loc="upper left", fontsize=8)
    save(fig, "fig4_3_3d")

    # Fig. 4-4: aerial view.
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(r[:, 0], r[:, 1], "k--", lw=1, label="reference")
    ax.plot(p[:, 0], p[:, 1], "b", lw=1.5, label="UAV")
    ax.plot([a[0], b[0]], [a[1], b[1]], "r", lw=4, label="wall")
    if has_slam:
        ps = np.asarray(log["slam/position"])
        ax.plot(ps[:, 0], ps[:, 1], "g", lw=0.8, alpha=0.8,
                label="SLAM + EKF estimate")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.axis("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 4-4: collision-free trajectory tracking (top view)")
    save(fig, "fig4_4_top")

    # Figs. 4-5 / 4-6: x and y responses.
    for k, name, fig_no in ((0, "x", "4_5"), (1, "y", "4_6")):
        fig, ax = plt.subplots(figsize=(8, 3.2))
        ax.plot(tr, r[:, k], "k--", lw=1, label=f"{name}_d")
        ax.plot(t, p[:, k], "b", lw=1.2, label=name)
        if has_slam:
            ax.plot(log["slam/t"], np.asarray(log["slam/position"])[:, k],
                    "g", lw=0.8, alpha=0.8, label=f"{name} estimate")
        if k == 1 or abs(u[k]) > 0.5:
            wall_coord = (config.reference.center[k]
                          + config.world.wall_distance * u[k])
            ax.axhline(wall_coord, color="r", lw=2, label="wall")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        ax.set_title(f"Fig. {fig_no.replace('_', '-')}: {name} position "
                     "response for a lemniscate trajectory")
        save(fig, f"fig{fig_no}_{name}")

    # Fig. 4-7: tracking error.
    ref_t = interp_rows(tr, r, t)
    err = p - ref_t
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for k, name in enumerate("xyz"):
        ax.plot(t, err[:, k], lw=1, label=f"e_{name}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 4-7: tracking error")
    save(fig, "fig4_7_error")

    # Fig. 4-8: control inputs and the repulsive term.
    tc = np.asarray(log["command/t"])
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(tc, np.degrees(log["command/phi_d"]), lw=1, label="phi_d")
    axes[0].plot(tc, np.degrees(log["command/theta_d"]), lw=1,
                 label="theta_d")
    if "avoidance/angle_offset" in log:  # the 3-D field's offsets
        off = np.degrees(np.asarray(log["avoidance/angle_offset"]))
        axes[0].plot(log["avoidance/t"], off[:, 0], "r", lw=1,
                     label="d phi_d (3-D field)")
        axes[0].plot(log["avoidance/t"], off[:, 1], "m", lw=1,
                     label="d theta_d (3-D field)")
        axes[1].plot(log["avoidance/t"], log["avoidance/climb_rate_offset"],
                     "r", lw=1, label="climb offset (3-D field)")
    else:
        axes[0].plot(log["avoidance/t"],
                     np.degrees(log["avoidance/repulsive_force"]), "r", lw=1,
                     label="F_rep (4.23)")
    axes[0].set_ylabel("angle [deg]")
    axes[0].legend(fontsize=8)
    axes[1].plot(tc, log["command/zdot_d"], lw=1, label="zdot_d")
    axes[1].set_ylabel("[m/s]")
    axes[1].legend(fontsize=8)
    axes[2].plot(tc, log["command/psidot_d"], lw=1, label="psidot_d")
    axes[2].set_ylabel("[rad/s]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Fig. 4-8: trajectory tracking control inputs")
    save(fig, "fig4_8_inputs")

    # Obstacle distance: estimate (4.22) vs truth.
    to = np.asarray(log["obstacle/t"])
    fig, ax = plt.subplots(figsize=(8, 3.2))
    three_d = config.avoidance_mode == "3d"
    ax.plot(to, log["obstacle/distance_true"], "k", lw=1,
            label="true distance along the velocity" if three_d
            else "true frontal distance")
    est = np.asarray(log["obstacle/distance_estimate"]).copy()
    est[np.asarray(log["obstacle/valid"]) < 0.5] = np.nan
    ax.plot(to, est, "b.", ms=2, label="3-D estimate (nearest map points "
            "in view)" if three_d else "estimate d (4.22)")
    field_params = (config.avoidance.repulsion_3d if three_d
                    else config.avoidance.repulsion)
    ax.axhline(field_params.safe_distance, color="orange", lw=1,
               ls="--", label="d_s")
    ax.axhline(config.collision_distance, color="r", lw=1, ls=":",
               label="0.3 m")
    ax.set_ylim(0, field_params.safe_distance + 1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("d [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("3-D obstacle distance from the sparse map" if three_d
                 else "Frontal obstacle distance from the sparse map")
    save(fig, "obstacle_distance")

    if config.world.layout == "cluttered":
        paths.extend(clutter_plots(config, log, folder))

    # Fig. 4-2 (bottom): horizontal projection of the sparse map.
    if "map/points" in log and len(log["map/points"]):
        mp = np.asarray(log["map/points"])
        fig, ax = plt.subplots(figsize=(6.5, 6))
        ax.plot(mp[:, 0], mp[:, 1], "g.", ms=2, label="sparse map points")
        ax.plot(p[:, 0], p[:, 1], "b", lw=1, label="UAV")
        ax.plot([a[0], b[0]], [a[1], b[1]], "r", lw=2, alpha=0.5,
                label="wall face (truth)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.axis("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title("Fig. 4-2: horizontal projection of the sparse map")
        save(fig, "fig4_2_sparse_map")
    if has_slam:
        ts = np.asarray(log["slam/t"])
        fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
        ps = np.asarray(log["slam/position"])
        truth_s = interp_rows(t, p, ts)
        axes[0].plot(ts, np.linalg.norm(ps - truth_s, axis=1), lw=1)
        axes[0].set_ylabel("|error| [m]")
        axes[0].set_title("Visual-inertial localization error")
        axes[1].plot(ts, log["slam/tracking"], lw=1, label="tracking")
        axes[1].set_ylabel("tracking (0/1)")
        axes[1].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        save(fig, "localization")
    return paths


CLUTTER_COLORS = {"pole": "tab:blue", "hanging": "tab:purple",
                  "crate": "tab:brown"}


def obstacle_footprints(world) -> list:
    """(name, kind, corners (4, 2) world, base, top) of every obstacle box
    (the room's columns/crates and the clutter)."""
    out = []
    for name, c, R, h in world.obstacle_boxes():
        corners = np.array([[sx * h[0], sy * h[1]] for sx, sy in
                            ((1, 1), (-1, 1), (-1, -1), (1, -1))])
        xy = c[:2] + corners @ R[:2, :2].T
        kind = name.split("_")[-1] if name.startswith("clutter") else "room"
        out.append((name, kind, xy, c[2] - h[2], c[2] + h[2]))
    return out


def clutter_plots(config: CollisionFreeConfig, log: dict, folder) -> list:
    """The cluttered world's top view (obstacles' footprints, labelled
    with their height span) and body clearance vs time."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    folder = str(folder)
    world = world_of(config)
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    r = np.asarray(log["reference/position"])
    paths = []
    fig, ax = plt.subplots(figsize=(7, 6.5))
    for name, kind, xy, lo, hi in obstacle_footprints(world):
        color = CLUTTER_COLORS.get(kind, "0.5")
        ax.add_patch(Polygon(xy, closed=True, fc=color, ec="k", lw=0.6,
                             alpha=0.35 if kind == "hanging" else 0.6,
                             ls="--" if kind == "hanging" else "-"))
        ax.text(*xy.mean(axis=0), f"{lo:.1f}-{hi:.1f}", fontsize=6,
                ha="center", va="center", clip_on=True)
    voxels = np.asarray(log.get("free_space/voxels", np.zeros((0, 3))))
    level = np.abs(voxels[:, 2] - config.reference.altitude) < 0.3 \
        if voxels.size else np.zeros(0, bool)
    if level.any():
        ax.scatter(voxels[level, 0], voxels[level, 1], s=2, marker="s",
                   color="0.75", alpha=0.5, lw=0,
                   label="carved free (flight level +-0.3 m)")
    ax.plot(r[:, 0], r[:, 1], "k--", lw=1, label="reference")
    sc = ax.scatter(p[::5, 0], p[::5, 1], c=p[::5, 2], s=3, cmap="viridis",
                    label="UAV (colour: z)")
    fig.colorbar(sc, ax=ax, label="z [m]", shrink=0.7)
    if "slam/position" in log and len(log["slam/position"]):
        ps = np.asarray(log["slam/position"])
        ax.plot(ps[:, 0], ps[:, 1], "g", lw=0.6, alpha=0.6,
                label="SLAM + EKF estimate")
    a, b, _ = _wall_segment(config)
    ax.plot([a[0], b[0]], [a[1], b[1]], "r", lw=4, label="front wall")
    for kind, color in CLUTTER_COLORS.items():
        ax.plot([], [], "s", color=color, label=kind)
    c = np.asarray(config.reference.center, float)
    span = 0.5 * config.reference.size + 1.5
    ax.set_xlim(c[0] - span, c[0] + span)
    ax.set_ylim(c[1] - span, c[1] + span)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Cluttered world, top view (labels: height span [m])")
    path = f"{folder}/clutter_top.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(path)

    body = world.clearance(p) - config.hull_radius
    governed = "governor/t" in log and len(log["governor/t"])
    fig, axes = plt.subplots(3 if governed else 2, 1,
                             figsize=(8, 7 if governed else 5), sharex=True)
    axes[0].plot(t, body, "b", lw=1, label="body clearance (obstacles)")
    axes[0].plot(t, world.clearance(p, include_walls=True)
                 - config.hull_radius, "c", lw=0.8, alpha=0.7,
                 label="... walls included")
    axes[0].axhline(0.0, color="r", lw=1.2, label="contact")
    axes[0].set_ylim(min(-0.2, float(np.min(body, initial=0.0)) - 0.05),
                     2.0)
    axes[0].set_ylabel("[m]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"True clearance (centre distance - hull radius "
                      f"{config.hull_radius:g} m)")
    axes[1].plot(log["avoidance/t"], np.degrees(repulsion_magnitude(
        config, log)), "r", lw=1, label="|F_rep| [deg]")
    axes[1].set_ylabel("[deg]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=8)
    if governed:
        tg = np.asarray(log["governor/t"])
        axes[2].plot(tg, log["governor/pace"], "k", lw=1.2,
                     label="pace (governed / nominal)")
        for name, color in (("map_factor", "g"), ("view_factor", "b"),
                            ("obstacle_factor", "r"), ("lag_factor", "m")):
            axes[2].plot(tg, log[f"governor/{name}"], color, lw=0.7,
                         alpha=0.7, label=name.replace("_", " "))
        axes[2].set_ylim(-0.05, 1.05)
        axes[2].set_xlabel("t [s]")
        axes[2].legend(fontsize=7, ncol=4, loc="lower left")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    path = f"{folder}/clearance.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(path)
    return paths


def replay(config: CollisionFreeConfig, log: dict, rep) -> None:
    yaw = long_axis_yaw(config.reference)
    world = world_of(config)
    clutter_rgba = {"pole": (0.25, 0.45, 0.85, 1.0),
                    "hanging": (0.6, 0.35, 0.75, 0.9),
                    "crate": (0.6, 0.45, 0.3, 1.0)}
    for name, size, X in world.boxes():
        if name == "floor":
            rep.add_box(f"world/{name}", size, X, (0.75, 0.72, 0.68, 1.0))
        elif name == "front_wall":
            rep.add_box(f"world/{name}", size, X, (0.85, 0.3, 0.25, 0.9))
        elif name.startswith("obstacle"):
            rep.add_box(f"world/{name}", size, X, (0.6, 0.5, 0.4, 1.0))
        elif name.startswith("clutter"):
            rep.add_box(f"world/{name}", size, X, clutter_rgba.get(
                name.split("_")[-1], (0.6, 0.5, 0.4, 1.0)))
        # side/back walls left out so the view stays open
    rep.add_trajectory_line("reference", log["reference/position"],
                            (0.2, 0.2, 0.2, 1.0), 1.5)
    rep.add_trajectory_line("flown", log["truth/position"],
                            (0.1, 0.35, 0.85, 1.0), 2.5)
    if "slam/position" in log and len(log["slam/position"]):
        rep.add_trajectory_line("estimate", log["slam/position"],
                                (0.1, 0.65, 0.2, 1.0), 1.5)
    if "map/points" in log and len(log["map/points"]):
        rep.add_points("sparse_map", log["map/points"],
                       (0.1, 0.7, 0.2, 1.0), 0.03)
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"], arm_length=0.18)
    c = np.array([*config.reference.center, 1.0])
    back = c - 5.0 * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    rep.set_camera(back + [0, 0, 3.0], c)


def phases_duration(config: CollisionFreeConfig) -> float:
    """The ramp into the lemniscate, then one lap of it (every leg flown:
    the wall's approach, every obstacle of the cluttered world)."""
    r = config.reference
    return r.start_time + r.ramp_time + r.period


def has_randomness(config: CollisionFreeConfig) -> bool:
    """The SLAM's RANSAC and the inertial sensors' noise (whenever the
    SLAM runs) and the cluttered world's obstacles are drawn from the seed;
    truth feedback and a truth map in the wall room are deterministic."""
    return config.slam.enabled or config.world.layout == "cluttered"


SCENARIO = Scenario(
    name="collision-free",
    description="Lemniscate near a wall: camera, monocular SLAM, sparse-map "
                "obstacle distance, repulsive field, 4.5.1 (Figs. 4-2..4-8)",
    config_type=CollisionFreeConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="4.2, 4.3, 4.5.1, Table 4.1, Figs. 4-2 to 4-8",
    min_duration=phases_duration,
    randomness=has_randomness,
)

main = SCENARIO.main

if __name__ == "__main__":
    main()
