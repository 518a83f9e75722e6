"""collision-free's `build`: the diagram (`diagrams.collision_free`) and
its log groups."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from blocks.logs import (
    ARDRONE_COMMAND,
    STATE_SIGNALS,
    log_command,
    log_estimate,
    log_reference,
    log_truth,
)
from blocks.visual import log_visual_localization
from diagrams.collision_free import build_collision_free
from scenarios.collision_free.config import CollisionFreeConfig
from systems.controllers.potential_field import Repulsion3dParams
from systems.vision.map_memory import MapMemoryParams
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun
from uavlab.simulate import truth_check


def build(config: CollisionFreeConfig, session) -> BuiltRun:
    from pydrake.systems.primitives import Multiplexer

    c = config
    frames_dir = None
    if session is not None and session.out_dir is not None:
        frames_dir = session.out_dir / "frames"
    h = build_collision_free(
        reference=c.reference, world=c.world, ardrone=c.ardrone,
        controller=c.controller, localization=c.localization,
        camera=c.camera, visual=c.slam if c.slam.enabled else None,
        imu=c.imu, optic_flow=c.optic_flow, ultrasonic=c.ultrasonic,
        fusion=c.fusion, pf=c.pf, avoidance_source=c.avoidance.source,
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
        if c.avoidance.free_space.enabled else None,
        planner=c.avoidance.planner if (
            c.avoidance.planner.enabled and not c.governed
            and c.weave.amplitude == 0) else None)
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
    if c.localization != "truth":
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

    from systems.planning.local_planner import MAX_VERTICES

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
