"""Face follower costs and detection quality (ch. 5).

    python bench/face.py [--duration 20] [--frames 60] [--skip-scenario]

Prints, on this machine:

1. milliseconds per 640x360 frame for rendering the room (wall and CPU
   time; CPU is steadier when other jobs share the cores), with and
   without the floor and back wall;
2. CPU milliseconds per detection pass and detection quality for the pipeline
   variants (full frame or ROI around the track; normalisation none /
   equalize / CLAHE; image noise; dim light) on frames rendered along a
   walking-like set of poses: target found (within a quarter diameter),
   other detections per frame, ms per pass;
3. microseconds per Kalman tracking step;
4. the scenario's real-time factor and accuracy at detection rates 6, 15
   and 30 Hz (the camera renders the frames the detector reads);

The marginal real-time factor beside Drake's C++ yardstick, full frames
and ``windowed_camera=true``: ``python bench/speed.py face-follower
face-windowed``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavlab.blocks.camera_rig import (  # noqa: E402
    build_camera_rig,
    drone_state_facing,
)
from uavlab.systems.estimators.kalman import (  # noqa: E402
    FaceTrackerParams,
    model_matrices,
    tracker_step,
)
from uavlab.systems.plants.walker import (  # noqa: E402
    WalkerParams,
    face_position,
)
from uavlab.systems.vision import face_detection as fd  # noqa: E402
from uavlab.systems.vision.relative_position import (  # noqa: E402
    RelativePositionParams,
    camera_to_thesis,
    face_circle,
)


def poses(n: int, seed: int = 0):
    """(drone state, time) pairs: the camera 1.2-3 m from the standing
    walker, offset laterally and vertically, tilted as when accelerating."""
    rng = np.random.default_rng(seed)
    face = face_position(0.0, WalkerParams())
    out = []
    for _ in range(n):
        s = drone_state_facing(face, rng.uniform(1.2, 3.0))
        s[1] += rng.uniform(-0.5, 0.5)
        s[2] += rng.uniform(-0.3, 0.3)
        s[3], s[4] = rng.uniform(-0.12, 0.12, 2)
        s[5] = rng.uniform(-0.15, 0.15)
        out.append(s)
    return out


def true_circle(state, camera):
    from pydrake.math import RigidTransform, RollPitchYaw

    from uavlab.systems.sensors.cameras import world_to_camera
    from uavlab.systems.vision.relative_position import Intrinsics

    face = face_position(0.0, WalkerParams())
    X_WB = RigidTransform(RollPitchYaw(*state[3:6]), state[0:3])
    rel = camera_to_thesis(world_to_camera(X_WB, camera, [face])[0])
    return np.array(face_circle(*rel, RelativePositionParams(
        intrinsics=Intrinsics.from_camera(camera))))


def render_costs(frames: int):
    print("1. rendering, 640x360 (ms per frame)")
    for walls in (False, True):
        rig = build_camera_rig(replace(WalkerParams(), walls=walls))
        s = drone_state_facing(face_position(0, WalkerParams()), 2.0)
        rig.render(s, 0.0)
        t, c = time.perf_counter(), time.process_time()
        for k in range(frames):
            rig.render(s, k / 30.0)
        wall = (time.perf_counter() - t) / frames * 1e3
        cpu = (time.process_time() - c) / frames * 1e3
        print(f"   walls={walls!s:5}  wall {wall:6.1f}  cpu {cpu:6.1f}")


def detection_quality(frames: int):
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA

    print("2. detection (target found within d/4; other detections per "
          "frame; CPU ms per pass)")
    sets = {}
    for lighting in (1.0, 0.5):
        rig = build_camera_rig(lighting=lighting)
        sets[lighting] = [(rig.render(s, 0.0), true_circle(s, FORWARD_CAMERA))
                          for s in poses(frames)]
    variants = [
        ("full  none", dict(), False, 1.0),
        ("full  equalize", dict(normalization="equalize"), False, 1.0),
        ("full  clahe", dict(normalization="clahe"), False, 1.0),
        ("roi   none", dict(), True, 1.0),
        ("roi   equalize", dict(normalization="equalize"), True, 1.0),
        ("roi   clahe", dict(normalization="clahe"), True, 1.0),
        ("roi   none, noise 12", dict(noise_std=12.0), True, 1.0),
        ("roi   none, no blur, noise 12", dict(noise_std=12.0, blur=0),
         True, 1.0),
        ("roi   none, light x0.5", dict(), True, 0.5),
        ("roi   clahe, light x0.5", dict(normalization="clahe"), True, 0.5),
        ("roi   none, bounds 0.6-1.6", dict(size_bounds=(0.6, 1.6)), True,
         1.0),
    ]
    rng = np.random.default_rng(1)
    for name, kw, roi, lighting in variants:
        p = fd.FaceDetectionParams(**kw)
        hits, others, cost = 0, 0, 0.0
        for k, (rgb, c) in enumerate(sets[lighting]):
            gray = fd.to_gray(rgb)
            r = fd.frame_rng(p, k / 30.0) if p.noise_std else None
            t = time.process_time()
            if roi:
                # A track predicted with ~2 px / 3 % error, as at 15 Hz.
                hint = c + np.r_[rng.normal(0, 2, 2), c[2] * rng.normal(0,
                                                                      0.03)]
                found = fd.detect_in_roi(gray, *hint, p, r)
            else:
                found = fd.detect_full_frame(gray, p, r)
            cost += time.process_time() - t
            near = np.hypot(*(found[:, :2] - c[:2]).T) < 0.25 * c[2] \
                if len(found) else np.zeros(0, bool)
            hits += bool(np.any(near))
            others += int(np.sum(~near))
        n = len(sets[lighting])
        print(f"   {name:32} found {hits / n:5.2f}  others "
              f"{others / n:4.2f}  {cost / n * 1e3:6.1f} ms")


def tracker_cost():
    p = FaceTrackerParams()
    m = model_matrices(p)
    x = np.r_[p.chi_init, 0, 0, 0]
    P = np.eye(6)
    det = np.array([[320.0, 180.0, 28.0], [400.0, 150.0, 30.0]])
    t = time.perf_counter()
    n = 2000
    lost = 0
    for _ in range(n):
        x, P, lost, _, _ = tracker_step(x, P, lost, True, det, p, m)
    print(f"3. Kalman tracking step: {(time.perf_counter() - t) / n * 1e6:.0f}"
          " us")


def scenario_rates(duration: float):
    import tempfile

    from uavlab.scenarios.face_follower import SCENARIO
    from uavlab.runner import run_scenario

    print(f"4. scenario, {duration:g} s simulated (30 Hz camera, the frames "
          "read rendered)")
    for rate in (6.0, 15.0, 30.0):
        with tempfile.TemporaryDirectory() as out:
            t, c = time.perf_counter(), time.process_time()
            r = run_scenario(SCENARIO, overrides=[
                f"duration={duration}", f"detection.rate={rate}"],
                out=out, plots=False, replay=False, quiet=True)
            wall = time.perf_counter() - t
            cpu = time.process_time() - c
        m = r.metrics
        print(f"   detection {rate:4.0f} Hz: real-time x{duration / wall:.2f}"
              f" (cpu-only x{duration / cpu:.2f})  rmse x/y/z "
              f"{m['rmse_x']['value']:.3f}/{m['rmse_y']['value']:.3f}/"
              f"{m['rmse_z']['value']:.3f} m  detection rate "
              f"{m['detection_rate']['value']:.2f}  wrong-face frames "
              f"{m['wrong_face_frames']['value']}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--skip-scenario", action="store_true")
    args = ap.parse_args(argv)
    render_costs(args.frames)
    detection_quality(args.frames)
    tracker_cost()
    if not args.skip_scenario:
        scenario_rates(args.duration)


if __name__ == "__main__":
    main()
