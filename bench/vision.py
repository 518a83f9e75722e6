"""Vision costs of chapter 4: rendering, SLAM stages, scenario real-time factor.

Prints milliseconds per frame for

* rendering the 640x360 forward camera in the textured room (VTK, EGL):
  colour only (``ColorCamera``) and colour + depth (``RgbdSensorDiscrete``),
  and colour with no room (the background alone: the part of every
  frame's cost that scales with its pixels, not with the scene);
* the monocular SLAM's stages (ORB extraction, tracking, mapping) on a
  rendered sequence flown along the 3 m lemniscate (true poses);

and the real-time factor (simulated / wall seconds, simulation alone) of
the ``collision-free`` scenario with rendering + SLAM + EKF, and on the
true-distance path without the camera. Run from the repository root:
``python bench/vision.py [--frames N] [--duration S]``.

``python bench/vision.py --kernels REC.pkl [--duration S]`` times the
cluttered world's per-update kernels instead, in CPU milliseconds
(``time.process_time``: less sensitive to a loaded machine): it records,
once, a ``collision-free --set world.layout=cluttered`` run's inputs of
the free-space map (`FreeSpaceMap`, every update) and of the approach
limit (`ApproachLimit`, every evaluation; each distinct cloud stored
once) into REC.pkl, then replays them through fresh systems (the carving
and the unknown voxels; the violations and the braked command). The same
recording replayed with another checkout on ``PYTHONPATH`` gives its
before/after figures.

``python bench/vision.py --floor [--duration S] [--set key=value ...]``
measures where a ``collision-free`` run's simulated second goes, by
both clocks (CPU: all threads, the renderer's too), beside the C++
yardstick timed in the same process: the camera's render (on demand,
inside the SLAM's update), the SLAM's stages (ORB extraction, tracking,
mapping and, within it, the bundle adjustment) per processed frame, and
the rest of the simulation; then the real-time factor each floor allows
(no SLAM and no rest: the render alone; no rest: render + SLAM) and the
share of the yardstick it would be.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time

import numpy as np


def _room_with_drone(camera_kind: str, room: bool = True):
    """A diagram: the room (unless not ``room``: the background alone), a
    drone whose state is an input, one camera."""
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from uavlab.systems.plants.drone_geometry import add_drone_geometry
    from uavlab.systems.plants.world import World, WorldParams
    from uavlab.systems.sensors.cameras import (
        FORWARD_CAMERA,
        add_camera,
        add_color_camera,
    )

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    if room:
        World(WorldParams(wall_yaw=math.pi / 2)).register(scene_graph)
    from pydrake.systems.primitives import PassThrough

    state = builder.AddSystem(PassThrough(12))
    builder.ExportInput(state.get_input_port(), "state")
    drone = add_drone_geometry(builder, scene_graph, state.get_output_port())
    if camera_kind == "color":
        camera = add_color_camera(builder, scene_graph, drone.frame_id,
                                  FORWARD_CAMERA)
        builder.ExportOutput(camera.GetOutputPort("color_image"), "color")
    else:
        camera = add_camera(builder, scene_graph, drone.frame_id,
                            FORWARD_CAMERA)
        builder.ExportOutput(camera.color_image_output_port(), "color")
    return builder.Build()


def _poses(n: int, rate: float = 30.0):
    """Drone states along the lemniscate, facing the wall (+y)."""
    from uavlab.systems.references import Lemniscate

    ref = Lemniscate(size=3.0, period=20.0, altitude=1.0)
    states = []
    for k in range(n):
        p, v, _ = ref.evaluate(k / rate)
        x = np.zeros(12)
        x[:3] = p
        x[5] = math.pi / 2
        x[6:9] = v
        states.append(x)
    return states


def render_ms(kind: str, n: int, room: bool = True) -> tuple[float, list]:
    """Mean ms per rendered frame and the frames (RGBA arrays)."""
    from pydrake.systems.analysis import Simulator

    diagram = _room_with_drone(kind, room)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    port = diagram.GetInputPort("state")
    out = diagram.GetOutputPort("color")
    states = _poses(n)
    port.FixValue(context, states[0])
    simulator.AdvanceTo(1e-4)  # warm-up: first render builds VTK pipelines
    frames = []
    start = time.perf_counter()
    for k, x in enumerate(states):
        port.FixValue(context, x)
        simulator.AdvanceTo((k + 1) / 30.0)
        frames.append(np.array(out.Eval(context).data, copy=True))
    return 1e3 * (time.perf_counter() - start) / n, frames


def slam_ms(frames) -> dict:
    """Median ms of the SLAM stages over the sequence, and tracking ratio."""
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA
    from uavlab.systems.vision.monocular_slam import MonocularSlam, Tracking

    slam = MonocularSlam(FORWARD_CAMERA.intrinsic_matrix(),
                         (FORWARD_CAMERA.width, FORWARD_CAMERA.height))
    state = slam.new_state()
    timings = {"extract": [], "track": [], "map": []}
    tracked = 0
    # The SLAM runs at 15 Hz by default in the scenario: every other frame.
    for k, image in enumerate(frames[::2]):
        result = slam.process(state, image, 2 * k / 30.0)
        for name in timings:
            timings[name].append(result.timings_ms[name])
        tracked += result.tracking != Tracking.LOST
    out = {name: float(np.median(v)) for name, v in timings.items()}
    out.update({f"{name}_mean": float(np.mean(v))
                for name, v in timings.items()})
    out["total_mean"] = float(np.mean(np.sum([timings[n] for n in timings],
                                             axis=0)))
    out["tracked_fraction"] = tracked / max(1, len(frames[::2]))
    return out


def scenario_rtf(duration: float, overrides) -> float:
    from uavlab.runner import run_scenario

    with tempfile.TemporaryDirectory() as out:
        r = run_scenario("collision-free", overrides=overrides,
                         duration=duration, out=out, plots=False,
                         replay=False, quiet=True)
        sim = getattr(r, "simulate_time", None) or r.wall_time
        return duration / sim


def record_kernel_inputs(path: str, duration: float, seed: int = 0) -> None:
    """Runs the cluttered world and pickles the inputs of every FreeSpaceMap
    update and every ApproachLimit evaluation (module doc)."""
    import pickle

    from uavlab.systems.controllers.approach_limit import ApproachLimit
    from uavlab.systems.vision.free_space import FreeSpaceMap
    from uavlab.runner import run_scenario

    clouds, index = [], {}

    def cloud(port, context):
        if not port.HasValue(context):
            return -1
        value = np.array(port.Eval(context), float).reshape(-1, 3)
        key = value.tobytes()
        if key not in index:
            index[key] = len(clouds)
            clouds.append(value)
        return index[key]

    rec = {"free_space": [], "approach": [], "clouds": clouds}
    update, violation = FreeSpaceMap._update, ApproachLimit._violation

    def free_space_update(self, context, state):
        g = self.grid  # bounds that give the same grid
        rec.setdefault("free_space_system", (
            self.params, g.lower, np.asarray(g.lower) + (np.asarray(
                g.shape) - 0.5) * g.voxel, self._camera))
        rec["free_space"].append((
            np.array(self._map_valid.Eval(context), float)
            if self._map_valid.HasValue(context) else None,
            cloud(self._view, context),
            np.array(self._state_in.Eval(context), float)))
        return update(self, context, state)

    def approach_violation(self, context):
        rec.setdefault("approach_params", self.params)
        rec["approach"].append((
            np.array(self._command.Eval(context), float),
            np.array(self._state.Eval(context), float),
            *(np.array(port.Eval(context), float)
              if port.HasValue(context) else None
              for port in (self._map_valid, self._position_std)),
            *(cloud(port, context) for port in (
                self._map, self._unknown, self._unobserved))))
        return violation(self, context)

    FreeSpaceMap._update = free_space_update
    ApproachLimit._violation = approach_violation
    try:
        with tempfile.TemporaryDirectory() as out:
            run_scenario("collision-free", overrides=[
                "world.layout=cluttered"], seed=seed, duration=duration,
                out=f"{out}/run", plots=False, replay=False, quiet=True)
    finally:
        FreeSpaceMap._update, ApproachLimit._violation = update, violation
    with open(path, "wb") as f:
        pickle.dump(rec, f)
    print(f"{len(rec['free_space'])} free-space updates, "
          f"{len(rec['approach'])} approach-limit evaluations, "
          f"{len(clouds)} distinct clouds to {path}")


def kernel_ms(path: str) -> dict:
    """CPU ms per free-space update and per approach-limit evaluation
    replayed from `record_kernel_inputs`' file, and their outputs'
    checksums (to compare two checkouts)."""
    import pickle

    from pydrake.common.value import AbstractValue

    from uavlab.systems.controllers.approach_limit import ApproachLimit
    from uavlab.systems.vision.free_space import FreeSpaceMap

    with open(path, "rb") as f:
        rec = pickle.load(f)
    clouds = [AbstractValue.Make(c) for c in rec["clouds"]]
    params, lower, upper, camera = rec["free_space_system"]
    fs = FreeSpaceMap(params, lower, upper, camera=camera)
    ctx, after = fs.CreateDefaultContext(), fs.CreateDefaultContext()
    sums = np.zeros(3)
    start = time.process_time()
    for valid, view, x in rec["free_space"]:
        if valid is not None:
            fs.GetInputPort("map_valid").FixValue(ctx, valid)
        fs.GetInputPort("view_points").FixValue(ctx, clouds[view])
        fs.GetInputPort("estimated_state").FixValue(ctx, x)
        fs.CalcForcedUnrestrictedUpdate(ctx, after.get_mutable_state())
        ctx.SetAbstractState(0, after.get_abstract_state(0).get_value())
        s = fs.space(ctx)
        sums += [s.free.sum(), s.unknown.sum(), s.unobserved.sum()]
    fs_ms = 1e3 * (time.process_time() - start) / len(rec["free_space"])
    al = ApproachLimit(rec["approach_params"])
    ctx = al.CreateDefaultContext()
    out = np.zeros(7)
    ports = [al.GetInputPort(n) for n in (
        "command", "estimated_state", "map_valid", "position_std",
        "sparse_map", "unknown_points", "unobserved_points")]
    start = time.process_time()
    for sample in rec["approach"]:
        for port, value in zip(ports, sample):
            if isinstance(value, int):
                value = None if value < 0 else clouds[value]
            if value is not None:
                port.FixValue(ctx, value)
        out += np.nan_to_num(np.concatenate((
            al.GetOutputPort("limit").Eval(ctx),
            al.GetOutputPort("command").Eval(ctx))))
    al_ms = 1e3 * (time.process_time() - start) / len(rec["approach"])
    return {"free_space_ms": fs_ms, "approach_ms": al_ms,
            "free_space_sum": sums, "approach_sum": out}


class _Clocks:
    """Wall and CPU seconds accumulated per label."""

    def __init__(self):
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.count: dict[str, int] = {}

    def wrap(self, owner, name: str, label: str):
        """Replaces ``owner.name`` by a timed call; returns an undo."""
        original = getattr(owner, name)
        clocks = self

        def timed(*args, **kwargs):
            w, c = time.perf_counter(), time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                clocks.add(label, time.perf_counter() - w,
                           time.process_time() - c)

        setattr(owner, name, timed)
        return lambda: setattr(owner, name, original)

    def add(self, label: str, wall: float, cpu: float) -> None:
        self.wall[label] = self.wall.get(label, 0.0) + wall
        self.cpu[label] = self.cpu.get(label, 0.0) + cpu
        self.count[label] = self.count.get(label, 0) + 1


def floor(duration: float, overrides) -> dict:
    """Times one collision-free run's render, SLAM stages and the rest
    (module doc); returns seconds per label and the yardstick."""
    import speed

    from uavlab.systems.vision import bundle_adjustment, monocular_slam
    from uavlab.runner import run_scenario

    clocks = _Clocks()
    slam_cls = monocular_slam.MonocularSlam
    undo = [clocks.wrap(slam_cls, "extract", "extract"),
            clocks.wrap(slam_cls, "track", "track"),
            clocks.wrap(slam_cls, "update_map", "map"),
            clocks.wrap(monocular_slam, "bundle_adjust", "bundle adjustment")]
    system_update = monocular_slam.MonocularSlamSystem._update

    def update(self, context, state):
        # the camera renders on demand when the SLAM reads its image
        w, c = time.perf_counter(), time.process_time()
        self._image.Eval(context)
        clocks.add("render", time.perf_counter() - w,
                   time.process_time() - c)
        return system_update(self, context, state)

    monocular_slam.MonocularSlamSystem._update = update
    sim = speed._SimulationClock()
    try:
        yard = [speed.yardstick_factor(), speed.yardstick_factor(
            clock=time.process_time)]
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            r = run_scenario("collision-free", overrides=list(overrides),
                             duration=duration, out=f"{out}/run",
                             plots=False, replay=False, quiet=True)
            whole = time.perf_counter() - start
        yard_after = [speed.yardstick_factor(), speed.yardstick_factor(
            clock=time.process_time)]
    finally:
        monocular_slam.MonocularSlamSystem._update = system_update
        for u in undo:
            u()
    return {"clocks": clocks, "sim_wall": r.simulate_time,
            "sim_cpu": sim.cpu, "whole": whole, "duration": duration,
            "yardstick": max(yard[0], yard_after[0]),
            "cpu_yardstick": max(yard[1], yard_after[1])}


def print_floor(f: dict) -> None:
    clocks, d = f["clocks"], f["duration"]
    frames = clocks.count.get("render", 0)
    print(f"collision-free {d:g} s: {frames} frames rendered and processed; "
          f"simulation {f['sim_wall']:.2f} s wall, {f['sim_cpu']:.2f} s "
          f"CPU; C++ yardstick {f['yardstick']:.0f}x wall, "
          f"{f['cpu_yardstick']:.0f}x CPU")
    slam = ("extract", "track", "map")
    print(f"{'per frame':28s} {'wall ms':>8s} {'CPU ms':>8s}  "
          f"{'per simulated s (wall)':>22s}")
    rows = ["render", *slam, "bundle adjustment"]
    for label in rows:
        n = max(frames, 1)
        w, c = clocks.wall.get(label, 0.0), clocks.cpu.get(label, 0.0)
        name = ("  of which " if label == "bundle adjustment" else
                "SLAM " if label in slam else "") + label
        print(f"{name:28s} {1e3 * w / n:8.2f} {1e3 * c / n:8.2f}  "
              f"{w / d:18.3f} s")
    render_w = clocks.wall.get("render", 0.0)
    slam_w = sum(clocks.wall.get(k, 0.0) for k in slam)
    render_c = clocks.cpu.get("render", 0.0)
    slam_c = sum(clocks.cpu.get(k, 0.0) for k in slam)
    rest_w = f["sim_wall"] - render_w - slam_w
    rest_c = f["sim_cpu"] - render_c - slam_c
    print(f"{'rest of the simulation':28s} {'':8s} {'':8s}  "
          f"{rest_w / d:18.3f} s wall, {rest_c / d:.3f} s CPU")
    print(f"{'whole simulation':28s} {'':8s} {'':8s}  "
          f"{f['sim_wall'] / d:18.3f} s wall, {f['sim_cpu'] / d:.3f} s CPU"
          f"  -> {d / f['sim_wall']:.2f}x ({100 * d / f['sim_wall'] / f['yardstick']:.3f} %"
          " of the yardstick)")
    for title, wall, cpu in (
            ("render alone (no SLAM, no rest)", render_w, render_c),
            ("render + SLAM (no rest)", render_w + slam_w,
             render_c + slam_c)):
        rtf, cpu_rtf = d / max(wall, 1e-9), d / max(cpu, 1e-9)
        print(f"ceiling, {title:34s} {rtf:6.2f}x wall "
              f"({100 * rtf / f['yardstick']:.3f} %), {cpu_rtf:6.2f}x CPU "
              f"({100 * cpu_rtf / f['cpu_yardstick']:.3f} %)")


def main() -> None:
    import os

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--kernels", metavar="REC.pkl", default=None)
    parser.add_argument("--floor", action="store_true",
                        help="where collision-free's time goes (module doc)")
    parser.add_argument("--set", dest="overrides", action="append",
                        default=[], help="key=value for --floor")
    args = parser.parse_args()
    if args.floor:
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} "
              "cores")
        print_floor(floor(args.duration, args.overrides))
        return
    if args.kernels:
        if not os.path.exists(args.kernels):
            record_kernel_inputs(args.kernels, args.duration)
        k = kernel_ms(args.kernels)
        print(f"free-space update (carve, observed, unknown voxels): "
              f"{k['free_space_ms']:6.2f} ms CPU; checksum "
              f"{k['free_space_sum'].tolist()}")
        print(f"approach-limit evaluation (violations, braked command): "
              f"{k['approach_ms']:6.3f} ms CPU; checksum "
              f"{k['approach_sum'].tolist()}")
        return
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(a shared machine makes every figure slower)")
    color_ms, frames = render_ms("color", args.frames)
    rgbd_ms, _ = render_ms("rgbd", min(args.frames, 60))
    empty_ms, _ = render_ms("color", min(args.frames, 60), room=False)
    print(f"render 640x360 colour only (ColorCamera):    {color_ms:6.1f} ms"
          "/frame")
    print(f"render 640x360 colour, no room (the renderer's fixed cost per "
          f"pixel): {empty_ms:6.1f} ms/frame")
    print(f"render 640x360 colour+depth (RgbdSensorDiscrete): {rgbd_ms:6.1f}"
          " ms/frame")
    s = slam_ms(frames)
    for name, label in (("extract", "extraction (ORB)"),
                        ("track", "tracking"), ("map", "mapping")):
        print(f"SLAM {label:17s} {s[name]:6.1f} ms/frame median, "
              f"{s[name + '_mean']:6.1f} mean")
    print(f"SLAM total:             {s['total_mean']:6.1f} ms/frame (mean); "
          f"tracked {100 * s['tracked_fraction']:.0f} % of frames")
    rtf = scenario_rtf(args.duration, [])
    print(f"collision-free, rendering + SLAM + EKF: {rtf:5.2f}x real time")
    rtf_truth = scenario_rtf(args.duration, [
        "estimator=truth", "avoidance.source=truth", "slam.enabled=false",
        "camera.render=false"])
    print(f"collision-free, true-distance path (no camera): {rtf_truth:5.1f}x"
          " real time")


if __name__ == "__main__":
    main()
