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
(`uavlab.systems.plants.world.cluttered_obstacles`; three stand on the path);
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
(`uavlab.systems.controllers.potential_field.yield_command`); the flown command
then passes the braking-distance filter
(`uavlab.systems.controllers.approach_limit.ApproachLimit`,
``avoidance.approach_limit``: the speed toward any map point within 2 m
kept low enough to stop 0.5 m from it, plus twice the estimate's std;
logged as ``approach/*``). The same filter brakes before the space the
SLAM has not seen (``avoidance.free_space``,
`uavlab.systems.vision.free_space.FreeSpaceMap`: voxels carved free along the
lines of sight from the camera to the map points it tracks; an obstacle
without map points hides what is behind it, so its voxels stay unknown),
and the SLAM runs with bucketed keypoints and parallax-paired keyframes
(`_turning_slam`). ``yaw.mode=travel`` (auto: in the cluttered world)
turns the camera toward the direction of travel
(`uavlab.systems.references.heading.TravelHeading`, rate-limited to 0.4 rad/s
and to 1.5 rad per metre flown, into the sliding mode's yaw channel) so
that the map is built where the drone goes; see `YawConfig`. Metric
``flown_path_ratio``: the path flown over the reference's (a drone held
before unknown space flies less). ``governor.mode=governed`` flies the lemniscate at a governed pace
(`uavlab.systems.references.governor.ReferenceGovernor`: slower while the
camera looks away from the path and near obstacles of the sparse map;
logged as ``governor/*``, metrics ``reference_slowed_time`` and
``reference_delay``); off by default, see `GovernorConfig`.
``weave.amplitude`` > 0 flies the lemniscate weaving across itself
(`uavlab.systems.references.weave.Weave`: the obstacle ahead, at the focus of
expansion, is seen from both sides and triangulated; the heading follows
the lemniscate itself); off by default. The heading is logged as
``heading/*``.
With the free space on the SLAM's map, a local planner flies the
lemniscate (``avoidance.planner``,
`uavlab.systems.planning.local_planner.LocalPlanner`): where the lemniscate
ahead runs through space that is not known free (unknown, or within
``clearance`` of it), it plans a path through the carved free voxels
(`uavlab.systems.planning.voxel_search`: Dijkstra on the 26-connected grid) to
the lemniscate's next reachable point, or as far toward it as is known,
and the sliding mode tracks a carrot along it; the travel heading looks
at the unknown space the drone is about to enter and scans when nothing
ahead is reachable (``look_target``). Logged as ``planner/*`` (detour,
status, goal, path, look_target, the flown reference), drawn in the top
view (orange) and the replay; metrics ``route_progress`` (the share of
the first lap followed in order), ``route_finish_time``, ``detour_time``.

``--set estimator=slam|truth|ekf|bias_ekf|pf|pf_bias`` selects the
controller's feedback: the fused visual-inertial estimate (the visual EKF),
the true state, or a registered chapter-3 filter (`uavlab.blocks.estimators`: EKF
(3.5)-(3.15), bias EKF, particle filter (3.16)-(3.23), bias PF) on the
IMU, optic flow, ultrasonic and the AR.Drone's thrust with the visual
EKF's metric position as its position fix (`uavlab.blocks.visual`,
`uavlab.blocks.estimators`); ``--set avoidance.source=map|truth`` where d comes
from (the sparse map, or the room's exact geometry); ``--set
avoidance.repulsion.enabled=false`` flies without avoidance.

Log groups: ``truth/*`` (position, rpy, velocity, angular_velocity; 100 Hz),
``reference/*`` (position, velocity, acceleration), ``command/*`` (phi_d,
theta_d, zdot_d, psidot_d, Fig. 4-8), ``avoidance/repulsive_force``,
``obstacle/*`` (distance_estimate, valid, distance_true,
wall_distance; 30 Hz), ``feedback/*`` (the estimate fed to the controller,
unless estimator=truth), ``<estimator>/*`` for every estimator
(`uavlab.blocks.logs.log_estimate`: ``visual_ekf`` with the SLAM, and the fusion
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

from uavlab.scenario import Scenario
from uavlab.scenarios.collision_free.config import CollisionFreeConfig
from uavlab.scenarios.collision_free.figures import plots, replay
from uavlab.scenarios.collision_free.report import metrics
from uavlab.scenarios.collision_free.wiring import build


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
