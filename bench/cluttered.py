"""The cluttered world's seeds: collision-free on SLAM localization.

Runs ``collision-free --set world.layout=cluttered`` (SLAM localization,
the SLAM's own sparse map and its carved free space for the 3-D distance,
repulsion and braking filter; the travel heading and nominal pace by
default, ``--set governor.mode=governed`` for the governed pace) for every
seed given and prints one row per seed: contacts, the minimum true body
clearance (centre distance to the nearest obstacle box - hull_radius) and
where, the time the reference was given up (true error > give_up_error)
and the time it was slowed (governed pace < slowed_pace), the tracking
RMSE away from the obstacles, the path flown over the reference's, the
SLAM's position RMSE and how long the SLAM was lost, and why a run
stopped early (diverged, failed), and the route: the share of the
reference's first lap followed in order (``route_progress``), when its
end was reached (``route_finish_time``), and the time on a detour of the
local planner (``detour_time``). ``--maps slam,truth`` runs every seed on
the SLAM's own map and on the perfect map (``avoidance.source=truth``)
and prints both (``--jobs N`` runs N at once; each run is one process);
exit code 1 if any seed collides or
stops early. Long (the renders and
the SLAM: ~0.35x real time on 2 cores, ~2.5 min per 45 s seed; several
times that on a shared machine). From the repository root:

    python bench/cluttered.py [--seeds 0,1,2,3,4] [--held-out 5,6,7]
        [--duration 45] [--out DIR] [--maps slam,truth] [--jobs 1]
        [--set key=value ...]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

# (metric key, column title, format)
COLUMNS = (
    ("collisions", "contacts", "{:>8d}"),
    ("min_clearance", "min_clear[m]", "{:>12.3f}"),
    ("reference_given_up_time", "given_up[s]", "{:>11.2f}"),
    ("reference_slowed_time", "slowed[s]", "{:>9.2f}"),
    ("tracking_rmse_away_from_obstacles", "rmse_away[m]", "{:>12.3f}"),
    ("flown_path_ratio", "flown/ref", "{:>9.2f}"),
    ("localization_rmse", "slam_rmse[m]", "{:>12.3f}"),
    ("tracking_lost_time", "slam_lost[s]", "{:>12.2f}"),
    ("route_progress", "route", "{:>5.2f}"),
    ("route_finish_time", "finish[s]", "{:>9.1f}"),
    ("detour_time", "detour[s]", "{:>9.1f}"),
)
# --maps: the map the avoidance reads (label, overrides)
MAPS = {"slam": (), "truth": ("avoidance.source=truth",)}


def _cell(value, fmt, width):
    if value is None:
        return f"{'-':>{width}}"
    try:
        return fmt.format(int(value) if "d}" in fmt else float(value))
    except (TypeError, ValueError):
        return f"{value!s:>{width}}"


def table(rows) -> str:
    """The per-seed table (rows: (seed, label, metrics dict, why the run
    stopped early or None))."""
    head = "seed  set      map   " + " ".join(
        title for _, title, _ in COLUMNS) + "  nearest (at min clearance)"
    lines = [head]
    for seed, label, map_name, m, stopped in rows:
        cells = " ".join(_cell(m.get(key, {}).get("value"), fmt, len(title))
                         for key, title, fmt in COLUMNS)
        at = m.get("min_clearance_at", {})
        nearest = f"{at.get('note', '')} at {at.get('value', float('nan')):.1f} s"
        lines.append(f"{seed:4d}  {label:<8} {map_name:<5} {cells}  {nearest}"
                     + (f"  {stopped}" if stopped else ""))
    return "\n".join(lines)


def run_one(job):
    """One run (seed, label, map name, overrides, duration, folder) ->
    its table row."""
    from uavlab.runner import run_scenario

    seed, label, map_name, overrides, duration, folder = job
    r = run_scenario("collision-free", overrides=[
        "world.layout=cluttered", *MAPS[map_name], *overrides], seed=seed,
        duration=duration, out=folder, plots=True, replay=True, quiet=True)
    stopped = None if r.status == "complete" else \
        f"{r.status.upper()}: {r.reason or r.diverged}"
    return seed, label, map_name, r.metrics, stopped


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--held-out", default="",
                    help="seeds reported as held out (e.g. 5,6,7)")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--maps", default="slam",
                    help="comma list of slam (the SLAM's own map) and "
                         "truth (the perfect map)")
    ap.add_argument("--jobs", type=int, default=1,
                    help="runs at once (processes)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    maps = [m for m in args.maps.split(",") if m]
    bad_maps = sorted(set(maps) - set(MAPS))
    if bad_maps or not maps:
        ap.error(f"--maps: {','.join(bad_maps) or '(none)'}: allowed "
                 f"{'|'.join(MAPS)}")
    if args.jobs < 1:
        ap.error("--jobs: must be >= 1")

    out = Path(args.out or tempfile.mkdtemp(prefix="cluttered-"))
    plan = [(int(s), "tuned") for s in args.seeds.split(",") if s] + [
        (int(s), "held-out") for s in args.held_out.split(",") if s]
    jobs = [(seed, label, m, tuple(args.overrides), args.duration,
             out / (f"seed{seed}" if maps == ["slam"] else f"{m}_seed{seed}"))
            for seed, label in plan for m in maps]
    rows = []
    if args.jobs == 1:
        for job in jobs:
            rows.append(run_one(job))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
    else:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            for row in pool.imap_unordered(run_one, jobs):
                rows.append(row)
                print(table(rows[-1:]).splitlines()[-1], flush=True)
        order = {(j[0], j[2]): i for i, j in enumerate(jobs)}
        rows.sort(key=lambda r: order[(r[0], r[2])])
    print(table(rows))
    print(f"runs in {out}")
    bad = any(stopped or (m.get("collisions", {}).get("value") or 0) > 0
              for _, _, _, m, stopped in rows)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
