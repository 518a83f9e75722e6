"""How well the SLAM's sparse map shows the cluttered world's obstacles,
open loop, in about a minute per setting.

The cluttered world's contacts (``bench/cluttered.py``) mix the SLAM's
mapping, its losses and the closed loop's chaos. This separates the first:
``record`` flies one cluttered seed on true feedback and a perfect map
(``estimator=truth``, ``avoidance.source=truth``, the travel heading: the
flight does not depend on the SLAM) and keeps the frames the SLAM
processed (`bench/slam_replay.py`'s recording) with the run's config and
log; ``measure`` replays them through `MonocularSlam` with ``key=value``
overrides of its settings (``orb.<key>`` for `OrbParams`) and aligns every
map it builds to the world by a similarity fit of its camera centres to
the true ones (post hoc, over the whole map: an upper bound on the map's
usefulness). It prints

* per map: its points at its end and those on the clutter (within 10 cm
  of an obstacle box);
* every 0.2 s, the 3-D corridor distance
  (`uavlab.systems.vision.obstacle_distance.nearest_in_travel` at the true state,
  the scenario's ``avoidance.distance_3d`` with ``--distance key=value``
  overrides) on the aligned SLAM map against the same on the perfect map
  (`uavlab.diagrams.collision_free.surface_points`): **phantom** (the SLAM map's
  distance under 1.5 m and 0.25 m short of the true one), **miss** (an
  obstacle within 1.2 m, the SLAM's distance invalid or 0.3 m beyond it)
  and **hit** (the other frames with an obstacle within 1.2 m).

``--min-found K`` reads the map as ``MonocularSlamParams.map_min_found=K``
publishes it. From the repository root:

    python bench/slam_obstacles.py record DIR [--seed 5] [--set key=value ...]
    python bench/slam_obstacles.py measure DIR [key=value ...]
        [--min-found K] [--distance key=value ...]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slam_replay import _params, _value  # noqa: E402
from slam_replay import record as record_frames  # noqa: E402

# the flight that does not depend on the SLAM (see the module doc)
TRUTH_FLIGHT = ("world.layout=cluttered", "estimator=truth",
                "avoidance.source=truth", "yaw.mode=travel")
PHANTOM_SHORT, PHANTOM_WITHIN = 0.25, 1.5  # [m]
NEAR, MISS_LONG = 1.2, 0.3  # [m]
ON_SURFACE = 0.10  # [m]
EVERY_S = 0.2


def _similarity(A, B):
    """s, R, t with B ~ s R A + t (Umeyama)."""
    ma, mb = A.mean(0), B.mean(0)
    U, S, Vt = np.linalg.svd((B - mb).T @ (A - ma) / len(A))
    D = np.eye(3)
    if np.linalg.det(U @ Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / (A - ma).var(0).sum())
    return s, R, mb - s * R @ ma


def measure(folder: str, overrides, min_found: int, distance) -> None:
    from uavlab.diagrams.collision_free import surface_points
    from uavlab.scenarios.collision_free.config import (
        CollisionFreeConfig,
        world_of,
    )
    from uavlab.systems.plants.world import box_signed_distance
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA as cam
    from uavlab.systems.vision.monocular_slam import MonocularSlam, Tracking
    from uavlab.systems.vision.obstacle_distance import (
        body_rotation,
        nearest_in_travel,
    )
    from uavlab.config import load_config

    folder = Path(folder)
    config = load_config(CollisionFreeConfig, folder / "run" / "config.yaml")
    world = world_of(config)
    clutter = [b for b in world.obstacle_boxes()
               if b[0].startswith("clutter")]
    truth_points = surface_points(world)
    true_params = config.avoidance.distance_3d
    params = replace(true_params, **{
        key: _value(text)
        for key, _, text in (item.partition("=") for item in distance)})
    log = np.load(folder / "run" / "log.npz")
    rec = np.load(folder / "frames.npz")
    t_log = log["truth/t"]
    slam = MonocularSlam(cam.intrinsic_matrix(), (cam.width, cam.height),
                         _params(overrides))
    state = slam.new_state()
    p_BC = np.asarray(cam.p_BC, float)
    pairs: dict[int, list] = {}
    samples = []  # (map id, log index, map points in M)
    ends: dict[int, np.ndarray] = {}
    next_sample = 0.0
    for image, t, prior in zip(rec["frames"], rec["times"], rec["priors"]):
        r = slam.process(state, image, float(t),
                         None if np.isnan(prior).any() else prior)
        k = min(int(np.searchsorted(t_log, t)), len(t_log) - 1)
        if r.tracking != Tracking.LOST:
            centre = log["truth/position"][k] + body_rotation(
                log["truth/rpy"][k]) @ p_BC
            pairs.setdefault(r.map_id, []).append((np.asarray(r.p_MC),
                                                   centre))
        points = state.map_points(min_found)  # a fresh array (a mask)
        if r.map_id > 0:
            ends[r.map_id] = points  # the map's points when it ends
        if t >= next_sample:
            next_sample += EVERY_S
            samples.append((r.map_id, k, points))
    fits = {}
    for map_id, pp in pairs.items():
        if len(pp) >= 20:
            A = np.array([a for a, _ in pp])
            B = np.array([b for _, b in pp])
            fits[map_id] = _similarity(A, B)
            s, R, tr = fits[map_id]
            err = np.linalg.norm(s * A @ R.T + tr - B, axis=1)
            P = s * ends[map_id] @ R.T + tr
            on = np.min([np.abs(box_signed_distance(P, c, Rb, h))
                         for _, c, Rb, h in clutter], axis=0) < ON_SURFACE \
                if len(P) else np.zeros(0, bool)
            print(f"map {map_id}: {len(pp)} tracked frames, camera fit "
                  f"{err.mean():.3f} m; {len(P)} points at its end, "
                  f"{int(on.sum())} on the clutter")
    phantom = miss = hit = 0
    for map_id, k, P in samples:
        x = np.concatenate([log["truth/position"][k], log["truth/rpy"][k],
                            log["truth/velocity"][k], np.zeros(3)])
        d_true, _, _, seen = nearest_in_travel(truth_points, x, true_params)
        d_true = d_true if seen else np.inf
        if map_id in fits and len(P):
            s, R, tr = fits[map_id]
            d, _, _, valid = nearest_in_travel(s * P @ R.T + tr, x, params)
        else:
            d, valid = np.inf, False
        if valid and d < PHANTOM_WITHIN and d < d_true - PHANTOM_SHORT:
            phantom += 1
        elif d_true < NEAR:
            if not valid or d > d_true + MISS_LONG:
                miss += 1
            else:
                hit += 1
    print(f"{len(samples)} samples every {EVERY_S:g} s: phantom {phantom}, "
          f"obstacle within {NEAR:g} m: hit {hit}, miss {miss}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("folder")
    rec.add_argument("--seed", type=int, default=5)
    rec.add_argument("--set", dest="overrides", action="append", default=[])
    mea = sub.add_parser("measure")
    mea.add_argument("folder")
    mea.add_argument("overrides", nargs="*")
    mea.add_argument("--min-found", type=int, default=1)
    mea.add_argument("--distance", action="append", default=[])
    args = ap.parse_args(argv)
    if args.command == "record":
        Path(args.folder).mkdir(parents=True, exist_ok=True)
        record_frames(f"{args.folder}/frames.npz", args.seed,
                      [*TRUTH_FLIGHT, *args.overrides],
                      keep_run=f"{args.folder}/run")
    else:
        measure(args.folder, args.overrides, args.min_found, args.distance)
    return 0


if __name__ == "__main__":
    sys.exit(main())
