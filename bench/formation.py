"""Formation costs: renders, Haar detection, tracking, and the real-time factor.

    python bench/formation.py [--duration 10] [--frames 30] [--compare]

Prints, on this machine (with the load average it ran under: the machine
is shared, so quote medians and the load):

1. milliseconds per rendered frame of a follower's camera in the formation
   scene (the leader's face plate 1.5 m ahead; wall and CPU time, min /
   median / max over ``--frames`` renders): the full 640x360 frame (what a
   full-frame search, i.e. acquisition, needs) and the window the default
   renders while tracking (the detector's ROI around the prediction,
   `uavlab.systems.sensors.cameras.WindowedColorCamera`);
2. milliseconds per detection pass on that frame: the ROI pass (while
   tracking) and the full-frame pass (while lost), min / median / max;
3. microseconds per Kalman tracking step (5.1)-(5.3);
4. one formation run (2 followers, ``--duration`` simulated seconds, no
   plots or replay) under cProfile: seconds per simulated second spent in
   the renders, the detectors, the trackers, the drones' plants, their
   sensors, the controllers (PD, formation slot, separations, repulsion,
   feed-forward), and the rest (Drake's C++ event loop, the multiplexers
   and the log sinks, which cProfile cannot split), then the same run
   without the profiler: its real-time factor (simulated / wall seconds)
   and CPU-only factor;
5. with ``--compare``, the real-time factor of the renders as they were
   before (full frames at 15 Hz, ``windowed_camera=false``; the
   feed-forward stays on).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

BEFORE = ["camera_rate=15", "detection.rate=15", "tracker.lost_trigger=8",
          "windowed_camera=false"]


def _spread(values) -> str:
    v = sorted(values)
    return (f"{v[0]:7.2f} {statistics.median(v):7.2f} {v[-1]:7.2f}")


def _timed(fn, n: int):
    """(wall ms list, cpu ms list) of n calls of fn (one warm-up)."""
    fn()
    wall, cpu = [], []
    for _ in range(n):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.process_time() - c) * 1e3)
    return wall, cpu


def _scene():
    """The default formation's diagram, a context at t = 0 and follower 1's
    camera and detector parameters."""
    from uavlab.scenarios.formation import FormationConfig, build

    config = FormationConfig()
    built = build(config)
    context = built.diagram.CreateDefaultContext()
    return config, built, context


def render_and_detection_costs(frames: int):
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        RenderCameraCore,
    )
    from pydrake.math import RigidTransform

    from uavlab.systems.sensors.cameras import render_window, window_camera_info
    from uavlab.systems.vision import face_detection as fd
    from uavlab.systems.vision.relative_position import face_circle

    config, built, context = _scene()
    h = built.handles
    f = h.followers[0]
    camera = f.camera.params["camera"]
    frame_id = f.camera.params["frame_id"]
    sg = h.scene_graph
    sg_context = sg.GetMyContextFromRoot(context)
    leader_context = h.leader.GetMyMutableContextFromRoot(context)
    x0 = np.array(leader_context.get_discrete_state_vector().value())
    k = [0]

    def query():
        # Move the leader by a millimetre so that nothing is cached.
        k[0] += 1
        x = x0.copy()
        x[1] += 1e-3 * (k[0] % 40)
        leader_context.SetDiscreteState(x)
        return sg.get_query_output_port().Eval(sg_context)

    def camera_for(window):
        core = RenderCameraCore("vtk", window_camera_info(camera, window),
                                ClippingRange(camera.near, camera.far),
                                RigidTransform())
        return ColorRenderCamera(core, False)

    face = face_circle(*f.slot.set_point, f.face.params["relative_position"])
    params = f.face.params["detection"]
    roi = fd.roi_window(*face, params, camera.width, camera.height)
    windows = {"full frame 640x360": render_window(camera, None),
               "tracking window": render_window(camera, roi)}
    print(f"1. render of a follower camera (ms per frame; min median max; "
          f"face d = {face[2]:.1f} px at {f.slot.distance} m)")
    images = {}
    for name, window in windows.items():
        cam = camera_for(window)
        wall, cpu = _timed(lambda: query().RenderColorImage(
            cam, frame_id, camera.X_BC), frames)
        w, hh = window[2] - window[0], window[3] - window[1]
        print(f"   {name:20s} {w:3d}x{hh:3d}  wall {_spread(wall)}  "
              f"cpu {_spread(cpu)}")
        images[name] = np.array(query().RenderColorImage(
            cam, frame_id, camera.X_BC).data)
    print("2. Haar detection on it (ms per pass; min median max)")
    full = images["full frame 640x360"]
    window = windows["tracking window"]
    crop = images["tracking window"]
    found = fd.detect_in_roi(crop, face[0] - window[0], face[1] - window[1],
                             face[2], params)
    wall, cpu = _timed(lambda: fd.detect_in_roi(
        crop, face[0] - window[0], face[1] - window[1], face[2], params),
        frames)
    print(f"   ROI pass (tracking)   found {len(found)}  wall "
          f"{_spread(wall)}  cpu {_spread(cpu)}")
    found = fd.detect_full_frame(full, params)
    wall, cpu = _timed(lambda: fd.detect_full_frame(full, params),
                       max(3, frames // 5))
    print(f"   full frame (lost)     found {len(found)}  wall "
          f"{_spread(wall)}  cpu {_spread(cpu)}")


def tracker_cost():
    from uavlab.systems.estimators.kalman import (
        FaceTrackerParams,
        model_matrices,
        tracker_step,
    )

    p = FaceTrackerParams(period=1 / 6.0)
    m = model_matrices(p)
    x = np.r_[p.chi_init, 0, 0, 0]
    P = np.eye(6)
    det = np.array([[320.0, 180.0, 38.0]])
    n = 2000
    t = time.perf_counter()
    lost = 0
    for _ in range(n):
        x, P, lost, _, _ = tracker_step(x, P, lost, True, det, p, m)
    print(f"3. Kalman tracking step: "
          f"{(time.perf_counter() - t) / n * 1e6:.0f} us")


# Where each profiled function's cumulative time goes (module path, name).
GROUPS = [
    ("renders (WindowedColorCamera)", "uavlab/systems/sensors/cameras.py",
     "_render"),
    ("Haar detection (FaceDetection)", "uavlab/systems/vision/face_detection.py",
     "_update"),
    ("Kalman tracker (FaceTracker)", "uavlab/systems/estimators/kalman.py",
     "_update"),
    ("drones' plants (ArDrone, 100 Hz)", "uavlab/systems/plants/ardrone.py",
     "_update"),
    ("IMUs (200 Hz)", "uavlab/systems/sensors/imu.py", "_update"),
    ("optic flow", "uavlab/systems/sensors/optic_flow.py", "_update"),
    ("ultrasonic", "uavlab/systems/sensors/altimeter.py", "_update"),
    ("altitude rate (Luenberger)", "uavlab/systems/estimators/luenberger.py",
     "_update"),
    ("altitude rate (Chebyshev)", "uavlab/systems/estimators/lowpass.py",
     "_update"),
    ("face-following PD (5.13)-(5.15)",
     "uavlab/systems/controllers/face_following.py", "_update"),
    ("leader PD", "uavlab/systems/controllers/pd.py", "_update"),
    ("separations (update)", "uavlab/systems/controllers/formation.py", "_update"),
    ("separations (outputs)", "uavlab/systems/controllers/formation.py",
     "_calc_tree"),
    ("repulsion (4.23)-(4.25)", "uavlab/systems/controllers/formation.py",
     "_calc_command"),
    ("feed-forward (face velocity)", "uavlab/systems/vision/relative_position.py",
     "_update"),
    ("true relative position (log)", "uavlab/systems/vision/relative_position.py",
     "_relative"),
]


def _run(duration: float, overrides):
    from uavlab.runner import run_scenario

    with tempfile.TemporaryDirectory() as out:
        c = time.process_time()
        r = run_scenario("formation", overrides=[f"duration={duration}",
                                                 *overrides],
                         out=out, plots=False, replay=False, quiet=True)
        return r, time.process_time() - c


def profiled_run(duration: float):
    import cProfile
    import pstats

    print(f"4. formation, 2 followers, {duration:g} s simulated, cProfile "
          "(s per simulated s)")
    profile = cProfile.Profile()
    profile.enable()
    r, _ = _run(duration, [])
    profile.disable()
    stats = pstats.Stats(profile).stats
    sim = r.simulate_time
    total = 0.0
    advance = next((v for k, v in stats.items()
                    if "AdvanceTo" in k[2]), None)
    for label, path, name in GROUPS:
        cum = sum(v[3] for k, v in stats.items()
                  if k[0].endswith(path) and k[2] == name)
        total += cum
        print(f"   {label:36s} {cum / duration:6.3f}")
    if advance is not None:
        rest = advance[3] - total
        print(f"   {'rest (C++ loop, muxes, logs, ...)':36s} "
              f"{rest / duration:6.3f}")
    print(f"   {'simulation (profiled)':36s} {sim / duration:6.3f}")


def realtime(duration: float, overrides, label: str):
    r, cpu = _run(duration, overrides)
    m = r.metrics
    rmse = " ".join(
        f"{m[f'follower{i}_offset_rmse_{a}']['value']:.3f}"
        for i in (1, 2) for a in "xyz")
    print(f"   {label:32s} real-time x{duration / r.simulate_time:.2f} "
          f"(whole run x{duration / r.wall_time:.2f}; cpu-only "
          f"x{duration / cpu:.2f})  offset rmse f1 x/y/z f2 x/y/z {rmse}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--compare", action="store_true")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) on "
          f"{os.cpu_count()} cores")
    render_and_detection_costs(args.frames)
    tracker_cost()
    profiled_run(args.duration)
    print(f"5. real-time factor, {args.duration:g} s simulated, no profiler")
    realtime(args.duration, [], "default (6 Hz, windowed)")
    if args.compare:
        realtime(args.duration, BEFORE, "15 Hz, full-frame renders")
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end")


if __name__ == "__main__":
    main()
