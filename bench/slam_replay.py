"""Record a collision-free run's SLAM inputs once, replay them through the
SLAM with other settings in seconds.

The closed loop is slow (~2.5 min per 45 s cluttered seed) and chaotic; the
SLAM's own questions (where it loses its track, how many points a keyframe
adds) are open-loop on the same frames. ``record`` runs the scenario and
keeps every frame the SLAM processes (gray), its time and the IMU
orientation prior (``MonocularSlam.process`` is wrapped for the run) in an
``.npz``; ``replay`` feeds them to a fresh `MonocularSlam` with
``key=value`` overrides of `MonocularSlamParams` (``orb.<key>`` for
`OrbParams`; the rest the scenario's defaults) and prints the tracking
quality frame by frame (``G`` good, ``w`` weak, ``.`` lost; 5 s a row),
the time lost and weak after the first map, the maps started, the
milliseconds per frame (wall and CPU, and the three stages') and a digest
of every frame's outputs (the same recording replayed through another
checkout: the same digest means the SLAM's results are bit for bit the
same). From the
repository root:

    python bench/slam_replay.py record REC.npz [--seed 2] [--set key=value ...]
    python bench/slam_replay.py replay REC.npz [key=value ...]

e.g. ``record /tmp/s2.npz --seed 2 --set world.layout=cluttered --set
estimator=truth --set avoidance.source=truth --set yaw.mode=travel``
(true feedback, so that the flight does not depend on the SLAM), then
``replay /tmp/s2.npz kf_pairing=nearest orb.detection=response``. A
recording of 45 s at 15 Hz is ~150 MB.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np


def record(path: str, seed: int, overrides, keep_run: str | None = None
           ) -> None:
    """Run collision-free (seed, overrides) and save the frames the SLAM
    processed to ``path``; ``keep_run``: also keep the run's folder there
    (config, log), else it is a temporary one."""
    from uavlab.systems.vision import monocular_slam
    from uavlab.systems.vision.features import to_gray
    from uavlab.runner import run_scenario

    frames, times, priors = [], [], []
    process = monocular_slam.MonocularSlam.process

    def recording(self, state, image, t, R_WC_prior=None):
        frames.append(to_gray(image))
        times.append(float(t))
        priors.append(np.full((3, 3), np.nan) if R_WC_prior is None
                      else np.asarray(R_WC_prior, float))
        return process(self, state, image, t, R_WC_prior)

    monocular_slam.MonocularSlam.process = recording
    try:
        with tempfile.TemporaryDirectory() as out:
            run_scenario("collision-free", overrides=overrides, seed=seed,
                         out=keep_run or f"{out}/run", plots=False,
                         replay=False, quiet=True, overwrite=True)
    finally:
        monocular_slam.MonocularSlam.process = process
    np.savez(path, frames=np.array(frames), times=np.array(times),
             priors=np.array(priors))
    print(f"{len(frames)} frames to {path}")


def _value(text: str):
    """A ``key=value`` override's value: a Python literal, else the text."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def _params(overrides):
    from uavlab.scenarios.collision_free.config import SlamConfig

    base = SlamConfig().slam
    orb, top = {}, {}
    for item in overrides:
        key, _, text = item.partition("=")
        value = _value(text)
        if key.startswith("orb."):
            orb[key[4:]] = value
        else:
            top[key] = value
    return replace(base, orb=replace(base.orb, **orb), **top)


def replay(path: str, overrides) -> None:
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA
    from uavlab.systems.vision.monocular_slam import MonocularSlam

    rec = np.load(path)
    cam = FORWARD_CAMERA
    slam = MonocularSlam(cam.intrinsic_matrix(), (cam.width, cam.height),
                         _params(overrides))
    state = slam.new_state()
    digest = hashlib.sha1()
    quality, maps = [], []
    stages = {"extract": 0.0, "track": 0.0, "map": 0.0}
    stage_cpu = dict.fromkeys(stages, 0.0)
    for name, method in (("extract", "extract"), ("track", "track"),
                         ("map", "update_map")):
        def timed(*args, _f=getattr(slam, method), _name=name):
            c = time.process_time()
            try:
                return _f(*args)
            finally:
                stage_cpu[_name] += time.process_time() - c

        setattr(slam, method, timed)  # this instance only
    start, cpu = time.perf_counter(), time.process_time()
    for image, t, prior in zip(rec["frames"], rec["times"], rec["priors"]):
        r = slam.process(state, image, float(t),
                         None if np.isnan(prior).any() else prior)
        quality.append(int(r.tracking))
        maps.append(r.map_id)
        for a in (r.R_MC, r.p_MC, state.points, state.keypoints,
                  state.point_descriptors):
            digest.update(np.ascontiguousarray(a).tobytes())
        digest.update(bytes([int(r.tracking), int(r.new_keyframe)]))
        for name in stages:
            stages[name] += r.timings_ms[name]
    n = max(len(quality), 1)
    ms = 1e3 * (time.perf_counter() - start) / n
    cpu_ms = 1e3 * (time.process_time() - cpu) / n
    q, t = np.array(quality), rec["times"]
    per_row = int(round(5.0 / np.median(np.diff(t)))) if len(t) > 1 else 1
    line = "".join(".wG"[k] for k in q)
    for i in range(0, len(q), per_row):
        print(f"{t[i]:5.1f} {line[i:i + per_row]}")
    first = np.flatnonzero(q > 0)
    after = q[first[0]:] if len(first) else q
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    print(f"first map at {t[first[0]] if len(first) else float('nan'):.2f} s;"
          f" after it lost {np.sum(after == 0) * dt:.1f} s, weak "
          f"{np.sum(after == 1) * dt:.1f} s; maps {max(maps, default=0)};"
          f" {ms:.1f} ms/frame ({cpu_ms:.1f} CPU; extract / track / map "
          + " / ".join(f"{v / n:.1f}" for v in stages.values())
          + " ms wall, "
          + " / ".join(f"{1e3 * v / n:.2f}" for v in stage_cpu.values())
          + " ms CPU)")
    print(f"outputs digest {digest.hexdigest()} (poses, map, keypoints, "
          "tracking, keyframes of every frame)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("path")
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--set", dest="overrides", action="append", default=[])
    rep = sub.add_parser("replay")
    rep.add_argument("path")
    rep.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    if args.command == "record":
        record(args.path, args.seed, args.overrides)
    else:
        replay(args.path, args.overrides)
    return 0


if __name__ == "__main__":
    sys.exit(main())
