"""collision-free's `build`: the diagram as a sequence of block calls
(`uavlab.diagrams.collision_free`, `blocks`) and its log groups."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from uavlab.blocks.control import add_sliding_mode
from uavlab.blocks.logs import (
    ARDRONE_COMMAND,
    STATE_SIGNALS,
    log_command,
    log_estimate,
    log_reference,
    log_truth,
)
from uavlab.blocks.vehicles import add_ardrone
from uavlab.blocks.visual import log_visual_localization
from uavlab.blocks.wiring import Builder
from uavlab.diagrams.collision_free import (
    CollisionFreeHandles,
    add_avoidance_3d,
    add_avoidance_frontal,
    add_flown_reference,
    add_localization,
    add_scene,
    add_snapshots,
    add_planner,
    add_travel_heading,
    connect_governor,
    planned,
)
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun
from uavlab.scenarios.collision_free.config import CollisionFreeConfig
from uavlab.simulate import truth_check
from uavlab.systems.controllers.potential_field import Repulsion3dParams
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.plants.world import WorldClearance, WorldDistance
from uavlab.systems.references import make_reference
from uavlab.systems.vision.map_memory import MapMemoryParams


def build_diagram(c: CollisionFreeConfig, frames_dir=None) -> CollisionFreeHandles:
    """The diagram of `uavlab.diagrams.collision_free`, one block per line of its
    picture, each reading its section of ``c``."""
    b = Builder()
    scene_graph, room, yaw = add_scene(b, c.world, c.reference, c.seed)
    path = make_reference(c.reference)  # evaluate(t) -> (p, v, a)
    x0 = np.zeros(12)
    x0[:3], x0[5] = path.evaluate(0.0)[0], yaw
    visual = c.slam if c.slam.enabled else None
    drone = add_ardrone(b, c, initial_state=x0, run_seed=c.seed,
                        sensors=c if visual is not None else None)
    ref = add_flown_reference(
        b, path, governor=c.governor.params if c.governed else None,
        weave=c.weave)
    a = c.avoidance
    planner = a.planner if (a.planner.enabled and not c.governed
                            and c.weave.amplitude == 0) else None
    plan = planned(planner=planner, governed=c.governed,
                   weaving=c.weave.amplitude > 0,
                   avoidance_mode=c.avoidance_mode, map_source=a.source,
                   approach_limit=a.approach_limit.enabled,
                   free_space=a.free_space.enabled)
    smc = add_sliding_mode(b, replace(
        c.controller, mass=c.ardrone.mass, yaw_d=yaw,
        max_tilt=min(c.controller.max_tilt, c.ardrone.euler_angle_max)),
        feedback=None, reference=None if plan else ref["reference"]
    ).system("controller")
    heading = (add_travel_heading(b, c.yaw.travel,
                                  path=None if plan else ref["path"],
                                  yaw=yaw, controller=smc)
               if c.yaw_mode == "travel" else None)
    geometry = add_drone_geometry(b, scene_graph, drone["state"])
    true_distance = b.AddNamedSystem("true_distance", WorldDistance(
        room, rate=c.camera.rate, initial_state=x0))
    b.Connect(drone["state"], true_distance.GetInputPort("state"))
    h = CollisionFreeHandles(
        builder=b, scene_graph=scene_graph, world=room,
        plant=drone.system("plant"), reference=ref.system("reference"),
        controller=smc, avoidance=None, true_distance=true_distance,
        obstacle=None, drone=geometry, plant_initial_state=x0,
        feedback=drone["state"], heading=heading,
        reference_port=ref["reference"])
    add_localization(b, h, drone, camera=c.camera, visual=visual,
                     estimators=c, estimator=c.estimator, seed=c.seed)
    b.Connect(h.feedback, smc.GetInputPort("estimated_state"))
    if heading is not None:  # its speed (turn_per_metre)
        b.Connect(h.feedback, heading.GetInputPort("estimated_state"))
    if c.avoidance_mode == "3d":
        h.clearance = b.AddNamedSystem("true_clearance", WorldClearance(
            room, rate=c.camera.rate))
        b.Connect(drone["state"], h.clearance.GetInputPort("state"))
        add_avoidance_3d(
            b, h, a.distance_3d, Repulsion3dParams(
                repulsion=a.repulsion_3d, climb_unit=a.climb_unit,
                command_offsets="climb", yield_distance=a.yield_distance),
            rate=c.camera.rate, map_source=a.source,
            memory=MapMemoryParams() if a.memory else None,
            approach_limit=replace(
                a.approach_limit, max_tilt=min(a.approach_limit.max_tilt,
                                               c.ardrone.euler_angle_max),
                gravity=c.ardrone.gravity)
            if a.approach_limit.enabled else None,
            free_space=a.free_space if a.free_space.enabled else None,
            feedback_std=(h.visual["position_std"]
                          if c.estimator == "slam" else None))
        if plan:
            add_planner(b, h, path, planner)
    else:
        add_avoidance_frontal(b, h, distance=a.distance,
                              repulsion=a.repulsion, rate=c.camera.rate,
                              map_source=a.source)
    if c.governed:
        connect_governor(b, h, three_d=c.avoidance_mode == "3d",
                         map_source=a.source)
    if frames_dir is not None and h.camera is not None and c.frames:
        h.snapshots = add_snapshots(b, h.camera, h.visual, c.frames,
                                    frames_dir)
    return h


def build(config: CollisionFreeConfig, session) -> BuiltRun:
    from pydrake.systems.primitives import Multiplexer

    c = config
    frames_dir = None
    if session is not None and session.out_dir is not None:
        frames_dir = session.out_dir / "frames"
    h = build_diagram(c, frames_dir)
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
    if h.planner is not None:
        log_planner(b, rec, h.planner, period)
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




def log_planner(b, rec, planner, period: float) -> None:
    """``planner/*``: detour (0/1), status (0 the reference, 1 a detour
    to a reference point, 2 to the edge of the known space, 3 holding),
    goal (3), path_length, carrot [m], route_time (the route clock's
    tau [s]), the flown reference (position,
    velocity), look_target (x, y, z, mode) and path (1 + 3
    `MAX_VERTICES`: the active path's vertex count, then its vertices)."""
    from pydrake.systems.primitives import Multiplexer

    from uavlab.systems.planning.local_planner import MAX_VERTICES

    n_path = 1 + 3 * MAX_VERTICES
    mux = b.AddNamedSystem("planner_log", Multiplexer([8, 9, 4, n_path]))
    for i, name in enumerate(("status", "reference", "look_target",
                              "path")):
        b.Connect(planner.GetOutputPort(name), mux.get_input_port(i))
    rec.add("planner", mux.get_output_port(),
            {"detour": 0, "status": 1, "goal": slice(2, 5),
             "path_length": 5, "carrot": 6, "route_time": 7,
             "position": slice(8, 11), "velocity": slice(11, 14),
             "look_target": slice(17, 21),
             "path": slice(21, 21 + n_path)}, period=period)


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
