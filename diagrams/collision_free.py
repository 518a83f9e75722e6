"""Diagram of collision-free lemniscate tracking near a wall, 4.5.1.

::

    lemniscate --reference--> sliding mode (4.4)-(4.21) --ardrone_command-->
        AR.Drone --state--> drone geometry --> SceneGraph (textured room)
        inertial block (IMU, optic flow, ultrasonic) --+
        visual block: forward camera (30 Hz, VTK EGL) --> monocular SLAM
            --> visual EKF --metric state, sparse map (world)-->
        [fusion filter ekf | pf | bias_ekf: inertial + the visual EKF's
            position_fix + the AR.Drone's thrust_torque]
        feedback --> sliding mode; sparse map + feedback --> obstacle
        distance (4.22) --distance, valid--> potential field (4.23)
        --angle_offset--> (4.24)

    avoidance_mode="3d" (the cluttered world, future work 7.3):
        sparse map + feedback --> 3-D distance (ObstacleDistance3d: nearest
        map points in the camera's view along the travel direction)
        --distance, direction, valid--> 3-D repulsion (CollisionAvoidance3d)
        --angle_offset--> sliding mode; --climb_rate_offset--> added to the
        sliding mode's zdot_d before the AR.Drone
        [approach limit given: that command --> ApproachLimit (the speed
            toward the same map's points kept within its braking
            distance) --> AR.Drone]
        [free space given: SLAM lines of sight --> FreeSpaceMap --unknown
            voxels--> ApproachLimit (brakes before unseen space too)]
        [heading given: lemniscate --> travel heading --yaw_reference-->
        sliding mode: the camera turned toward the direction of travel]
        [planner given, with the free space: FreeSpaceMap --free_voxels-->
            LocalPlanner --reference (the lemniscate, or a detour through
            known free space)--> sliding mode and travel heading;
            --look_target--> travel heading (look before you go)]

Built from `blocks`. ``localization`` picks the controller's feedback: the
visual EKF (``slam``), the true state (``truth``) or a chapter-3 fusion
filter (``ekf``, ``pf``, ``bias_ekf``) fed by the inertial block with the
visual chain as its position source. The visual chain runs whenever
``visual`` is given (with ``truth`` too, for its log). The obstacle
distance comes from the sparse map (``avoidance_source="map"``) or from the
room's exact geometry (``"truth"``).

``world.layout="cluttered"`` adds seeded boxes and poles around and
across the lemniscate (`blocks.visual.RoomParams`, seeded from ``seed`` by
`blocks.visual.room_clutter_seed`). ``avoidance_mode``:
"frontal" (4.22)-(4.25) or "3d"; the 3-D pair reads the sparse map
(``avoidance_source="map"``) or, with ``"truth"``, a perfect map: points
every 5 cm on every obstacle box's faces and every 20 cm on the walls'
(`surface_points`, the same filters applied), and a `WorldClearance`
gives the log its truth twin (exact distance along the velocity, true
3-D clearance).

The room's front wall is perpendicular to the lemniscate's long axis, on
the side it reaches first; the drone holds the yaw that points its forward
camera at that wall (`systems.references.long_axis_yaw`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder

from blocks import Block
from blocks.estimators import (
    FUSION_ESTIMATORS,
    RigidBody,
    add_fusion_estimator,
)
from blocks.sensors import add_inertial_sensors
from blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
    add_forward_camera,
    add_room,
    add_visual_estimator,
    room_clutter_seed,
)
from systems.controllers.approach_limit import (
    ApproachLimit,
    ApproachLimitParams,
)
from systems.controllers.potential_field import (
    CollisionAvoidance,
    CollisionAvoidance3d,
    PotentialFieldParams,
    Repulsion3dParams,
)
from systems.controllers.sliding_mode import (
    SlidingModeController,
    SlidingModeParams,
)
from systems.estimators.fusion_system import FusionParams
from systems.estimators.particle_filter import ParticleFilterParams
from systems.planning.local_planner import LocalPlanner, LocalPlannerParams
from systems.plants.ardrone import ArDrone, ArDroneParams
from systems.plants.drone_geometry import add_drone_geometry
from systems.plants.world import World, WorldClearance, WorldDistance
from systems.references import (
    ReferenceConfig,
    ReferenceSource,
    long_axis_yaw,
    make_reference,
)
from systems.references.governor import GovernorParams, ReferenceGovernor
from systems.references.heading import TravelHeading, TravelHeadingParams
from systems.references.weave import Weave, WeaveParams
from systems.sensors.altimeter import UltrasonicParams
from systems.sensors.cameras import ImageSnapshots
from systems.sensors.imu import ImuParams
from systems.sensors.optic_flow import OpticFlowParams
from systems.vision.free_space import FreeSpaceMap, FreeSpaceParams
from systems.vision.map_memory import MapMemoryParams, SparseMapMemory
from systems.vision.obstacle_distance import (
    ObstacleDistance,
    ObstacleDistance3d,
    ObstacleDistance3dParams,
    ObstacleDistanceParams,
)

LOCALIZATIONS = ("slam", "truth") + FUSION_ESTIMATORS
AVOIDANCE_SOURCES = ("map", "truth")
AVOIDANCE_MODES = ("frontal", "3d")


@dataclass
class CollisionFreeHandles:
    builder: DiagramBuilder
    scene_graph: SceneGraph
    world: World
    plant: ArDrone
    reference: Any  # ReferenceSource, or ReferenceGovernor when governed
    controller: SlidingModeController
    avoidance: Any  # CollisionAvoidance (frontal) | CollisionAvoidance3d
    true_distance: WorldDistance
    obstacle: Any  # ObstacleDistance (map) or WorldDistance (truth)
    drone: Any  # DroneGeometry
    plant_initial_state: np.ndarray  # (12,) the take-off state
    feedback: Any  # the output port the controller reads
    camera: Block | None = None  # the forward camera, when rendered
    inertial: Block | None = None  # IMU, optic flow, ultrasonic
    visual: Block | None = None  # SLAM + visual EKF (blocks.visual)
    estimators: dict = field(default_factory=dict)  # name -> Block
    snapshots: Any = None
    clearance: WorldClearance | None = None  # avoidance_mode=3d only
    drone_command: Any = None  # the 3-D mode's AR.Drone command as flown
    heading: Any = None  # TravelHeading (yaw reference), when given
    reference_port: Any = None  # the flown (p, v, a): source or governor
    approach_limit: Any = None  # ApproachLimit, when given (3-D mode)
    free_space: Any = None  # FreeSpaceMap, when given (3-D mode, SLAM map)
    planner: Any = None  # LocalPlanner, when given (with the free space)


def build_collision_free(
        *, reference: ReferenceConfig, world: RoomParams,
        ardrone: ArDroneParams, controller: SlidingModeParams,
        localization: str, camera: ForwardCameraParams,
        visual: VisualLocalizationParams | None, imu: ImuParams,
        optic_flow: OpticFlowParams, ultrasonic: UltrasonicParams,
        fusion: FusionParams, pf: ParticleFilterParams,
        avoidance_source: str, repulsion: PotentialFieldParams,
        distance: ObstacleDistanceParams, seed: int,
        frames: tuple[float, ...] = (), frames_dir=None,
        avoidance_mode: str = "frontal",
        distance3d: ObstacleDistance3dParams = ObstacleDistance3dParams(),
        repulsion3d: Repulsion3dParams | None = None,
        heading: TravelHeadingParams | None = None,
        governor: GovernorParams | None = None,
        map_memory: MapMemoryParams | None = None,
        weave: WeaveParams | None = None,
        approach_limit: ApproachLimitParams | None = None,
        free_space: FreeSpaceParams | None = None,
        planner: LocalPlannerParams | None = None,
) -> CollisionFreeHandles:
    """Builds the diagram (unbuilt ``builder`` returned in the handles).

    ``visual=None`` leaves out the SLAM, the visual EKF and the inertial
    sensors (then ``localization`` must be ``truth`` and
    ``avoidance_source`` ``truth``); ``camera.render=False`` leaves out the
    camera too. ``frames``: times [s] of the camera frames saved to
    ``frames_dir`` with the tracked features drawn. Every noise source
    (and the cluttered layout) is seeded from ``seed``. ``avoidance_mode="3d"``:
    `ObstacleDistance3d` (``distance3d``) and `CollisionAvoidance3d`
    (``repulsion3d``; by default ``repulsion`` with the climb rate added
    to zdot_d) replace the frontal pair. ``heading``: the yaw reference
    toward the direction of travel (`TravelHeading` on the reference, into
    the sliding mode's ``yaw_reference``); None holds the front wall's yaw.
    ``governor``: the lemniscate flown at a governed pace
    (`ReferenceGovernor`: slower without a metric map, while the camera
    looks away from the path, near obstacles of the sparse map); the
    travel heading then follows the path at the governed phase.
    ``map_memory``: the 3-D distance also reads the earlier SLAM maps
    (`SparseMapMemory`, kept across map resets). ``weave``: the controller
    flies the lemniscate weaving across it (`Weave`, with the nominal pace
    only); the travel heading follows the lemniscate itself.
    ``approach_limit``: the 3-D pair's command passes through the
    braking-distance filter (`ApproachLimit`, on the same map) before the
    AR.Drone. ``free_space`` (with ``approach_limit`` on the SLAM's map):
    the filter also brakes before the space no line of sight of the SLAM
    has crossed (`FreeSpaceMap` in the room's bounding box). ``planner``
    (with ``free_space``, the nominal pace, no weave): the sliding mode
    and the travel heading fly the `LocalPlanner`'s reference (the
    lemniscate, or a detour through the known free space) and the heading
    looks at its ``look_target``.
    """
    if localization not in LOCALIZATIONS:
        raise ValueError(f"localization must be one of "
                         f"{'|'.join(LOCALIZATIONS)}, got {localization!r}")
    if avoidance_source not in AVOIDANCE_SOURCES:
        raise ValueError(f"avoidance.source must be one of "
                         f"{'|'.join(AVOIDANCE_SOURCES)}, "
                         f"got {avoidance_source!r}")
    if avoidance_mode not in AVOIDANCE_MODES:
        raise ValueError(f"avoidance.mode must be one of "
                         f"{'|'.join(AVOIDANCE_MODES)}, "
                         f"got {avoidance_mode!r}")
    if visual is None and (localization != "truth"
                           or avoidance_source == "map"):
        raise ValueError("localization and avoidance.source other than "
                         "truth need the visual chain (slam.enabled)")
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    yaw = long_axis_yaw(reference)
    room = add_room(scene_graph, world, centre=reference.center,
                    wall_yaw=yaw, clutter_seed=room_clutter_seed(seed),
                    path_size=reference.size,
                    path_altitude=reference.altitude)

    x0 = np.zeros(12)
    path = make_reference(reference)  # evaluate(t) -> (p, v, a), stateless
    x0[:3] = path.evaluate(0.0)[0]
    x0[5] = yaw
    plant = builder.AddNamedSystem("ardrone", ArDrone(ardrone,
                                                      initial_state=x0))
    state = plant.GetOutputPort("state")
    weaving = weave is not None and weave.amplitude > 0
    if weaving and governor is not None:
        raise ValueError("weave needs the nominal pace (governor.mode="
                         "nominal)")
    if governor is None:
        source = builder.AddNamedSystem("reference", ReferenceSource(path))
        reference_port = path_port = source.get_output_port()
        if weaving:
            source = builder.AddNamedSystem(
                "weave", ReferenceSource(Weave(path, weave)))
            reference_port = source.get_output_port()
    else:
        source = builder.AddNamedSystem(
            "reference", ReferenceGovernor(path, governor))
        reference_port = source.GetOutputPort("reference")
        path_port = source.GetOutputPort("path")
    smc = builder.AddNamedSystem("sliding_mode", SlidingModeController(
        replace(controller, mass=ardrone.mass, yaw_d=yaw,
                max_tilt=min(controller.max_tilt, ardrone.euler_angle_max))))
    planned = (planner is not None and free_space is not None
               and avoidance_mode == "3d" and avoidance_source == "map"
               and approach_limit is not None)
    if planned and (governor is not None or weaving):
        raise ValueError("the local planner needs the nominal pace "
                         "(governor.mode=nominal) and no weave")
    if not planned:  # else the planner's reference, once it is built
        builder.Connect(reference_port, smc.GetInputPort("reference"))
    heading_system = None
    if heading is not None:
        heading_system = builder.AddNamedSystem(
            "travel_heading", TravelHeading(heading, initial_yaw=yaw))
        builder.Connect(heading_system.GetOutputPort("yaw_reference"),
                        smc.GetInputPort("yaw_reference"))
    if heading is not None and not planned:
        builder.Connect(path_port, heading_system.GetInputPort("reference"))

    drone = add_drone_geometry(builder, scene_graph, state)
    true_distance = builder.AddNamedSystem(
        "true_distance", WorldDistance(room, rate=camera.rate,
                                       initial_state=x0))
    builder.Connect(state, true_distance.GetInputPort("state"))
    h = CollisionFreeHandles(
        builder=builder, scene_graph=scene_graph, world=room, plant=plant,
        reference=source, controller=smc, avoidance=None,
        true_distance=true_distance, obstacle=None, drone=drone,
        plant_initial_state=x0, feedback=state, heading=heading_system,
        reference_port=reference_port)

    if camera.render:
        h.camera = add_forward_camera(builder, scene_graph, drone.frame_id,
                                      camera)
    if visual is not None:
        if h.camera is None:
            raise ValueError("the visual chain needs the rendered camera "
                             "(camera.render=true)")
        h.inertial = add_inertial_sensors(
            builder, state, run_seed=seed, imu=imu, optic_flow=optic_flow,
            ultrasonic=ultrasonic)
        h.visual = add_visual_estimator(
            builder, h.camera["color_image"], h.camera.params["camera"],
            inertial=h.inertial, initial_state=x0, run_seed=seed,
            visual=visual)
        h.estimators["visual_ekf"] = h.visual
    if localization in FUSION_ESTIMATORS:
        sources = h.inertial.merged(h.visual)
        sources.outputs["thrust_torque"] = plant.GetOutputPort(
            "thrust_torque")
        h.estimators[localization] = add_fusion_estimator(
            builder, localization, sources, body=RigidBody.of(ardrone),
            initial_state=x0, run_seed=seed, fusion=fusion, pf=pf)
    if localization == "slam":
        h.feedback = h.visual["estimated_state"]
    elif localization != "truth":
        h.feedback = h.estimators[localization]["estimated_state"]
    builder.Connect(h.feedback, smc.GetInputPort("estimated_state"))
    if heading_system is not None:  # its speed (turn_per_metre)
        builder.Connect(h.feedback,
                        heading_system.GetInputPort("estimated_state"))

    if avoidance_mode == "3d":  # the 3-D distance's truth twin, for the log
        h.clearance = builder.AddNamedSystem(
            "true_clearance", WorldClearance(room, rate=camera.rate))
        builder.Connect(state, h.clearance.GetInputPort("state"))
    if avoidance_mode == "3d":
        _add_avoidance_3d(builder, h, distance3d, repulsion3d or
                          Repulsion3dParams(repulsion=repulsion,
                                            command_offsets="climb"),
                          rate=camera.rate, map_source=avoidance_source,
                          memory=map_memory, approach_limit=approach_limit,
                          free_space=free_space,
                          feedback_std=(h.visual["position_std"]
                                        if localization == "slam" else None))
        if planned:
            _add_planner(builder, h, path, planner)
    elif avoidance_source == "map":
        h.obstacle = builder.AddNamedSystem(
            "obstacle_distance", ObstacleDistance(replace(
                distance, rate=camera.rate)))
        builder.Connect(h.visual["map_points_world"],
                        h.obstacle.GetInputPort("sparse_map"))
        builder.Connect(h.feedback,
                        h.obstacle.GetInputPort("estimated_state"))
    else:
        h.obstacle = true_distance
    if avoidance_mode == "frontal":
        h.avoidance = builder.AddNamedSystem(
            "collision_avoidance", CollisionAvoidance(repulsion))
        for name in ("distance", "valid"):
            builder.Connect(h.obstacle.GetOutputPort(name),
                            h.avoidance.GetInputPort(name))
        builder.Connect(h.avoidance.GetOutputPort("angle_offset"),
                        smc.GetInputPort("angle_offset"))
        builder.Connect(smc.GetOutputPort("ardrone_command"),
                        plant.GetInputPort("command"))

    if governor is not None:
        builder.Connect(h.feedback, source.GetInputPort("estimated_state"))
        if avoidance_mode == "3d":
            for name in ("distance", "valid"):
                builder.Connect(h.obstacle.GetOutputPort(name),
                                source.GetInputPort(name))
        if h.visual is not None and avoidance_source == "map":
            builder.Connect(h.visual["tracking"],
                            source.GetInputPort("map_tracking"))
            builder.Connect(h.visual["scale"],
                            source.GetInputPort("map_scale"))

    if frames_dir is not None and h.camera is not None and frames:
        h.snapshots = add_snapshots(builder, h.camera, h.visual, frames,
                                    frames_dir)
    return h


def _add_avoidance_3d(builder, h: CollisionFreeHandles,
                      distance3d: ObstacleDistance3dParams,
                      repulsion3d: Repulsion3dParams, *, rate: float,
                      map_source: str = "map",
                      memory: MapMemoryParams | None = None,
                      approach_limit: ApproachLimitParams | None = None,
                      free_space: FreeSpaceParams | None = None,
                      feedback_std=None):
    """The 3-D pair on the sparse map and the feedback: its roll/pitch
    offsets into the sliding mode's ``angle_offset`` (4.24)-(4.25); the
    sliding mode's AR.Drone command passes through the pair's ``command``,
    which adds the climb rate and yields within ``yield_distance`` (no
    algebraic loop: the sliding mode's command is its discrete state),
    then, with ``approach_limit``, through the braking-distance filter
    (``feedback_std``: the feedback's position std, for its margin), which
    with ``free_space`` on the SLAM's map also brakes before the unknown
    space of a `FreeSpaceMap` over the room's interior."""

    smc, plant = h.controller, h.plant
    h.obstacle = builder.AddNamedSystem(
        "obstacle_distance_3d", ObstacleDistance3d(replace(
            distance3d, rate=rate)))
    if map_source == "map":
        sparse_map = h.visual["map_points_world"]
        if memory is not None:  # earlier maps kept across resets
            keeper = builder.AddNamedSystem("map_memory",
                                            SparseMapMemory(memory))
            builder.Connect(sparse_map, keeper.GetInputPort("sparse_map"))
            builder.Connect(h.visual["visual_valid"],
                            keeper.GetInputPort("map_valid"))
            builder.Connect(
                h.visual.systems["slam"].GetOutputPort("map_info"),
                keeper.GetInputPort("map_info"))
            sparse_map = keeper.GetOutputPort("sparse_map")
    else:  # a perfect map of the room's boxes
        from pydrake.common.value import AbstractValue
        from pydrake.systems.primitives import ConstantValueSource

        sparse_map = builder.AddNamedSystem(
            "true_map", ConstantValueSource(AbstractValue.Make(
                surface_points(h.world)))).get_output_port()
    builder.Connect(sparse_map, h.obstacle.GetInputPort("sparse_map"))
    builder.Connect(h.feedback, h.obstacle.GetInputPort("estimated_state"))
    h.avoidance = builder.AddNamedSystem(
        "collision_avoidance_3d", CollisionAvoidance3d(repulsion3d))
    for name in ("distance", "direction", "valid"):
        builder.Connect(h.obstacle.GetOutputPort(name),
                        h.avoidance.GetInputPort(name))
    builder.Connect(h.feedback, h.avoidance.GetInputPort("estimated_state"))
    builder.Connect(h.avoidance.GetOutputPort("angle_offset"),
                    smc.GetInputPort("angle_offset"))
    # the sliding mode's command (angles already offset) through the
    # avoidance: it adds the climb rate and, within yield_distance, takes
    # out the approach (CollisionAvoidance3d)
    builder.Connect(smc.GetOutputPort("ardrone_command"),
                    h.avoidance.GetInputPort("command"))
    h.drone_command = h.avoidance.GetOutputPort("command")
    if approach_limit is not None:
        h.approach_limit = builder.AddNamedSystem(
            "approach_limit", ApproachLimit(approach_limit))
        builder.Connect(h.drone_command,
                        h.approach_limit.GetInputPort("command"))
        builder.Connect(sparse_map,
                        h.approach_limit.GetInputPort("sparse_map"))
        builder.Connect(h.feedback,
                        h.approach_limit.GetInputPort("estimated_state"))
        if map_source == "map":  # the SLAM's map: current while it tracks
            builder.Connect(h.visual["visual_valid"],
                            h.approach_limit.GetInputPort("map_valid"))
        if feedback_std is not None:  # the feedback's own uncertainty
            builder.Connect(feedback_std,
                            h.approach_limit.GetInputPort("position_std"))
        if free_space is not None and map_source == "map":
            h.free_space = builder.AddNamedSystem(
                "free_space", FreeSpaceMap(
                    free_space, *h.world.interior_bounds(),
                    camera=h.visual.params["camera"]))
            builder.Connect(h.visual["view_points_world"],
                            h.free_space.GetInputPort("view_points"))
            builder.Connect(h.feedback,
                            h.free_space.GetInputPort("estimated_state"))
            builder.Connect(h.visual["visual_valid"],
                            h.free_space.GetInputPort("map_valid"))
            for name in ("unknown_points", "unobserved_points"):
                builder.Connect(h.free_space.GetOutputPort(name),
                                h.approach_limit.GetInputPort(name))
        h.drone_command = h.approach_limit.GetOutputPort("command")
    builder.Connect(h.drone_command, plant.GetInputPort("command"))


def _add_planner(builder, h: CollisionFreeHandles, path,
                 params: LocalPlannerParams) -> None:
    """The `LocalPlanner` on the free-space map's carved voxels and the
    feedback; its reference into the sliding mode (and the travel
    heading), its look target into the travel heading."""
    h.planner = builder.AddNamedSystem(
        "local_planner", LocalPlanner(path, h.free_space.grid, params))
    builder.Connect(h.free_space.GetOutputPort("free_voxels"),
                    h.planner.GetInputPort("free_voxels"))
    builder.Connect(h.feedback, h.planner.GetInputPort("estimated_state"))
    builder.Connect(h.planner.GetOutputPort("reference"),
                    h.controller.GetInputPort("reference"))
    if h.heading is not None:
        builder.Connect(h.planner.GetOutputPort("reference"),
                        h.heading.GetInputPort("reference"))
        builder.Connect(h.planner.GetOutputPort("look_target"),
                        h.heading.GetInputPort("look_target"))


def surface_points(world: World, obstacle_spacing: float = 0.05,
                   wall_spacing: float = 0.2) -> np.ndarray:
    """Points (N, 3, world) on the six faces of every obstacle box
    (``obstacle_spacing`` apart) and of the four walls (``wall_spacing``):
    the perfect sparse map of ``avoidance.source=truth`` in 3-D."""
    out = []
    walls = {b[0] for b in world.obstacle_boxes(include_walls=True)} - {
        b[0] for b in world.obstacle_boxes()}
    for name, c, R, h in world.obstacle_boxes(include_walls=True):
        step = wall_spacing if name in walls else obstacle_spacing
        for axis in range(3):
            a, b = [k for k in range(3) if k != axis]
            ua = np.linspace(-h[a], h[a], max(2, int(2 * h[a] / step) + 1))
            ub = np.linspace(-h[b], h[b], max(2, int(2 * h[b] / step) + 1))
            ga, gb = np.meshgrid(ua, ub, indexing="ij")
            for sign in (-1.0, 1.0):
                q = np.zeros((ga.size, 3))
                q[:, axis] = sign * h[axis]
                q[:, a], q[:, b] = ga.ravel(), gb.ravel()
                out.append(c + q @ R.T)
    pts = np.concatenate(out) if out else np.zeros((0, 3))
    return pts[pts[:, 2] >= 0.0]


def add_snapshots(builder, camera: Block, visual: Block | None, frames,
                  frames_dir) -> ImageSnapshots:
    """Saves the camera's frames at times ``frames`` to ``frames_dir``, with
    the SLAM's keypoints (tracked ones marked) drawn when ``visual``."""
    snaps = builder.AddNamedSystem("snapshots",
                                   ImageSnapshots(frames_dir, frames))
    builder.Connect(camera["color_image"], snaps.GetInputPort("color_image"))
    if visual is not None:
        for name in ("keypoints", "keypoint_tracked"):
            builder.Connect(visual[name], snaps.GetInputPort(name))
    return snaps
