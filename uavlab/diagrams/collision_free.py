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

Built from `blocks`. ``estimator`` picks the controller's feedback: the
visual EKF (``slam``), the true state (``truth``) or a registered chapter-3
fusion filter (`uavlab.blocks.estimators`: ``ekf``, ``bias_ekf``, ``pf``,
``pf_bias``) fed by the inertial block with the
visual chain as its position source. The visual chain runs whenever
``visual`` is given (with ``truth`` too, for its log). The obstacle
distance comes from the sparse map (``avoidance_source="map"``) or from the
room's exact geometry (``"truth"``).

``world.layout="cluttered"`` adds seeded boxes and poles around and
across the lemniscate (`uavlab.blocks.visual.RoomParams`, seeded from ``seed`` by
`uavlab.blocks.visual.room_clutter_seed`). ``avoidance_mode``:
"frontal" (4.22)-(4.25) or "3d"; the 3-D pair reads the sparse map
(``avoidance_source="map"``) or, with ``"truth"``, a perfect map: points
every 5 cm on every obstacle box's faces and every 20 cm on the walls'
(`surface_points`, the same filters applied), and a `WorldClearance`
gives the log its truth twin (exact distance along the velocity, true
3-D clearance).

The room's front wall is perpendicular to the lemniscate's long axis, on
the side it reaches first; the drone holds the yaw that points its forward
camera at that wall (`uavlab.systems.references.long_axis_yaw`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.geometry import SceneGraph
from uavlab.blocks import Block
from uavlab.blocks.estimators import RigidBody, check_estimator
from uavlab.blocks.fusion import FusionConfig, apply_fusion_estimators
from uavlab.blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
    add_forward_camera,
    add_room,
    add_visual_estimator,
    room_clutter_seed,
)
from uavlab.blocks.wiring import Builder, CompositionError
from uavlab.systems.controllers.approach_limit import (
    ApproachLimit,
    ApproachLimitParams,
)
from uavlab.systems.controllers.potential_field import (
    CollisionAvoidance,
    CollisionAvoidance3d,
    PotentialFieldParams,
    Repulsion3dParams,
)
from uavlab.systems.controllers.sliding_mode import SlidingModeController
from uavlab.systems.planning.local_planner import (
    LocalPlanner,
    LocalPlannerParams,
)
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.plants.world import World, WorldClearance, WorldDistance
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    long_axis_yaw,
)
from uavlab.systems.references.governor import GovernorParams, ReferenceGovernor
from uavlab.systems.references.heading import TravelHeading, TravelHeadingParams
from uavlab.systems.references.weave import Weave, WeaveParams
from uavlab.systems.sensors.cameras import ImageSnapshots
from uavlab.systems.vision.free_space import FreeSpaceMap, FreeSpaceParams
from uavlab.systems.vision.map_memory import MapMemoryParams, SparseMapMemory
from uavlab.systems.vision.obstacle_distance import (
    ObstacleDistance,
    ObstacleDistance3d,
    ObstacleDistance3dParams,
    ObstacleDistanceParams,
)

SOURCES = ("slam", "truth")  # the feedback choices beside the estimators
AVOIDANCE_SOURCES = ("map", "truth")
AVOIDANCE_MODES = ("frontal", "3d")


@dataclass
class CollisionFreeHandles:
    builder: Builder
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
    visual: Block | None = None  # SLAM + visual EKF (uavlab.blocks.visual)
    estimators: dict = field(default_factory=dict)  # name -> Block
    snapshots: Any = None
    clearance: WorldClearance | None = None  # avoidance_mode=3d only
    drone_command: Any = None  # the 3-D mode's AR.Drone command as flown
    heading: Any = None  # TravelHeading (yaw reference), when given
    reference_port: Any = None  # the flown (p, v, a): source or governor
    approach_limit: Any = None  # ApproachLimit, when given (3-D mode)
    free_space: Any = None  # FreeSpaceMap, when given (3-D mode, SLAM map)
    planner: Any = None  # LocalPlanner, when given (with the free space)


def add_scene(builder, world: RoomParams, reference: ReferenceConfig,
              seed: int):
    """The SceneGraph and the textured room (cluttered: boxes seeded from
    ``seed``) with its front wall across the path's long axis; returns
    ``(scene_graph, room, yaw)``, ``yaw`` the heading that points the
    forward camera at that wall."""
    scene_graph = builder.AddSystem(SceneGraph())
    yaw = long_axis_yaw(reference)
    room = add_room(scene_graph, world, centre=reference.center,
                    wall_yaw=yaw, clutter_seed=room_clutter_seed(seed),
                    path_size=reference.size,
                    path_altitude=reference.altitude)
    return scene_graph, room, yaw


def add_flown_reference(builder, path, *,
                        governor: GovernorParams | None = None,
                        weave: WeaveParams | None = None) -> Block:
    """The reference flown along ``path`` (an ``evaluate(t)`` path): as it
    is (system ``reference``), woven across it (``weave``, system
    ``weave``) or at a governed pace (``governor``, `ReferenceGovernor`).

    Signals: ``reference`` (9, flown), ``path`` (9, the path itself at the
    flown phase, for the travel heading). Systems: ``reference`` (the
    last source added: the weave's, or the governor).
    """
    weaving = weave is not None and weave.amplitude > 0
    if weaving and governor is not None:
        raise CompositionError("weave needs the nominal pace "
                               "(governor.mode=nominal)")
    if governor is None:
        source = builder.AddNamedSystem("reference", ReferenceSource(path))
        flown = path_port = source.get_output_port()
        if weaving:
            source = builder.AddNamedSystem(
                "weave", ReferenceSource(Weave(path, weave)))
            flown = source.get_output_port()
    else:
        source = builder.AddNamedSystem(
            "reference", ReferenceGovernor(path, governor))
        flown = source.GetOutputPort("reference")
        path_port = source.GetOutputPort("path")
    return Block(systems={"reference": source},
                 outputs={"reference": flown, "path": path_port})


def add_travel_heading(builder, params: TravelHeadingParams, *, path,
                       yaw: float, controller) -> TravelHeading:
    """`TravelHeading` (system ``travel_heading``) on ``path`` (None: the
    planner's reference, `add_planner`) into the sliding mode's
    ``yaw_reference``; connect its ``estimated_state`` once the feedback
    exists."""
    heading = builder.AddNamedSystem("travel_heading",
                                     TravelHeading(params, initial_yaw=yaw))
    if path is not None:
        builder.Connect(path, heading.GetInputPort("reference"))
    builder.Connect(heading.GetOutputPort("yaw_reference"),
                    controller.GetInputPort("yaw_reference"))
    return heading


def add_localization(builder, h: CollisionFreeHandles, vehicle, *,
                     camera: ForwardCameraParams,
                     visual: VisualLocalizationParams | None,
                     estimators: FusionConfig, estimator: str,
                     seed: int) -> None:
    """The forward camera (when rendered), the visual chain (SLAM + visual
    EKF, when ``visual``) on the vehicle's inertial sensors and, for a
    registered ``estimator``, that estimator with the visual chain as its
    position source; sets the handles' ``camera``, ``inertial``,
    ``visual``, ``estimators`` and ``feedback`` (the port the controller
    reads: the visual EKF's for ``slam``, the truth for ``truth``)."""
    try:
        check_estimator(estimator, *SOURCES)
    except ValueError as e:
        raise CompositionError(str(e)) from None
    if visual is None and estimator != "truth":
        raise CompositionError("estimator other than truth needs the "
                               "visual chain (slam.enabled)")
    if camera.render:
        h.camera = add_forward_camera(builder, h.scene_graph,
                                      h.drone.frame_id, camera)
    if visual is not None:
        if h.camera is None:
            raise CompositionError("the visual chain needs the rendered "
                                   "camera (camera.render=true)")
        h.inertial = vehicle
        h.visual = add_visual_estimator(
            builder, h.camera["color_image"], h.camera.params["camera"],
            inertial=vehicle, initial_state=h.plant_initial_state,
            run_seed=seed, visual=visual)
        h.estimators["visual_ekf"] = h.visual
    if estimator not in SOURCES:
        h.estimators.update(apply_fusion_estimators(
            builder, estimators, (estimator,), vehicle.merged(h.visual),
            body=RigidBody.of(h.plant.params),
            initial_state=h.plant_initial_state, run_seed=seed))
    if estimator == "slam":
        h.feedback = h.visual["estimated_state"]
    elif estimator != "truth":
        h.feedback = h.estimators[estimator]["estimated_state"]


def add_avoidance_frontal(builder, h: CollisionFreeHandles, *,
                          distance: ObstacleDistanceParams,
                          repulsion: PotentialFieldParams, rate: float,
                          map_source: str = "map") -> None:
    """The frontal pair (4.22)-(4.25): the obstacle distance on the sparse
    map and the feedback (``map_source="map"``) or the room's exact one
    (``"truth"``), the potential field's roll/pitch offsets into the
    sliding mode's ``angle_offset``, its AR.Drone command to the plant."""
    if map_source == "map":
        h.obstacle = builder.AddNamedSystem(
            "obstacle_distance", ObstacleDistance(replace(distance,
                                                          rate=rate)))
        builder.Connect(h.visual["map_points_world"],
                        h.obstacle.GetInputPort("sparse_map"))
        builder.Connect(h.feedback,
                        h.obstacle.GetInputPort("estimated_state"))
    else:
        h.obstacle = h.true_distance
    h.avoidance = builder.AddNamedSystem("collision_avoidance",
                                         CollisionAvoidance(repulsion))
    for name in ("distance", "valid"):
        builder.Connect(h.obstacle.GetOutputPort(name),
                        h.avoidance.GetInputPort(name))
    builder.Connect(h.avoidance.GetOutputPort("angle_offset"),
                    h.controller.GetInputPort("angle_offset"))
    builder.Connect(h.controller.GetOutputPort("ardrone_command"),
                    h.plant.GetInputPort("command"))


def connect_governor(builder, h: CollisionFreeHandles, *,
                     three_d: bool, map_source: str) -> None:
    """The governor's inputs: the feedback, the 3-D distance (``three_d``)
    and the SLAM's tracking flag and scale (on the SLAM's map)."""
    governor = h.reference
    builder.Connect(h.feedback, governor.GetInputPort("estimated_state"))
    if three_d:
        for name in ("distance", "valid"):
            builder.Connect(h.obstacle.GetOutputPort(name),
                            governor.GetInputPort(name))
    if h.visual is not None and map_source == "map":
        builder.Connect(h.visual["tracking"],
                        governor.GetInputPort("map_tracking"))
        builder.Connect(h.visual["scale"], governor.GetInputPort("map_scale"))


def add_avoidance_3d(builder, h: CollisionFreeHandles,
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


def planned(*, planner: LocalPlannerParams | None, governed: bool,
            weaving: bool, avoidance_mode: str, map_source: str,
            approach_limit: bool, free_space: bool) -> bool:
    """True when `add_planner` is wired: ``planner`` given, with the free
    space and the braking filter of the 3-D pair on the SLAM's map;
    CompositionError with the governed pace or the weave."""
    wired = (planner is not None and free_space and avoidance_mode == "3d"
             and map_source == "map" and approach_limit)
    if wired and (governed or weaving):
        raise CompositionError("the local planner needs the nominal pace "
                               "(governor.mode=nominal) and no weave")
    return wired


def add_planner(builder, h: CollisionFreeHandles, path,
                params: LocalPlannerParams) -> None:
    """The `LocalPlanner` (system ``local_planner``) on the free-space
    map's carved voxels and the feedback; its reference into the sliding
    mode (and the travel heading), its look target into the travel
    heading (built with their ``reference`` left unconnected)."""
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
