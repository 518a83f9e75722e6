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
stopped early (diverged, failed); exit code 1 if any seed collides or
stops early. Long (the renders and
the SLAM: ~0.35x real time on 2 cores, ~2.5 min per 45 s seed; several
times that on a shared machine). From the repository root:

    python bench/cluttered.py [--seeds 0,1,2,3,4] [--held-out 5,6,7]
        [--duration 45] [--out DIR] [--set key=value ...]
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
)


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
    head = "seed  set      " + " ".join(title for _, title, _ in COLUMNS) \
        + "  nearest (at min clearance)"
    lines = [head]
    for seed, label, m, stopped in rows:
        cells = " ".join(_cell(m.get(key, {}).get("value"), fmt, len(title))
                         for key, title, fmt in COLUMNS)
        at = m.get("min_clearance_at", {})
        nearest = f"{at.get('note', '')} at {at.get('value', float('nan')):.1f} s"
        lines.append(f"{seed:4d}  {label:<8} {cells}  {nearest}"
                     + (f"  {stopped}" if stopped else ""))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--held-out", default="",
                    help="seeds reported as held out (e.g. 5,6,7)")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    from uavlab.runner import run_scenario

    out = Path(args.out or tempfile.mkdtemp(prefix="cluttered-"))
    plan = [(int(s), "tuned") for s in args.seeds.split(",") if s] + [
        (int(s), "held-out") for s in args.held_out.split(",") if s]
    rows = []
    for seed, label in plan:
        r = run_scenario("collision-free", overrides=[
            "world.layout=cluttered", *args.overrides], seed=seed,
            duration=args.duration, out=out / f"seed{seed}", plots=True,
            replay=True, quiet=True)
        stopped = None if r.status == "complete" else \
            f"{r.status.upper()}: {r.reason or r.diverged}"
        rows.append((seed, label, r.metrics, stopped))
        print(table(rows[-1:]).splitlines()[-1], flush=True)
    print(table(rows))
    print(f"runs in {out}")
    bad = any(stopped or (m.get("collisions", {}).get("value") or 0) > 0
              for _, _, m, stopped in rows)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
