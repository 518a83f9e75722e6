"""Monte Carlo sweep throughput: runs per minute with 1 and 2 Dask workers.

Runs the same seeded sweep (default: 20 runs of 60 simulated seconds of
``gps-fusion`` when that scenario exists, else ``tracking``) once per
worker count with `uavlab.sweep.run_sweep` (LocalCluster, processes,
``threads_per_worker=1``) and prints runs/minute and the scaling ratio.
The clock starts after the cluster is up and every worker has imported the
scenario (both are reported apart); each run writes its folder as in a real
sweep (no plots, no replay). The machine's load average is printed before
and after, and the cores the workers actually obtained (their CPU seconds
per wall second): on a shared machine other processes take cores too, so
the ratio is a measurement of that moment, not a property of the code.

    python bench/sweep.py [--scenario NAME] [--runs N] [--duration S]
                          [--workers 1,2] [--repeat K] [--json FILE]

``--repeat K`` measures K rounds, alternating the order of the worker
counts, and reports the median ratio: other processes' load changes from
minute to minute, and alternating spreads it over both sides.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavlab.runner import discover  # noqa: E402
from uavlab.scenario import Scenario  # noqa: E402
from uavlab.sweep import run_sweep  # noqa: E402


def default_scenario() -> str:
    """``gps-fusion`` if it has landed and imports, else ``tracking``."""
    found = discover()
    if isinstance(found.get("gps-fusion"), Scenario):
        return "gps-fusion"
    return "tracking"


def measure(scenario: str, runs: int, duration: float, workers: int,
            out: Path) -> dict:
    result = run_sweep(scenario, seeds=list(range(1, runs + 1)),
                       duration=duration, workers=workers, out=out,
                       quiet=True, box_plots=False)
    counts = result.info["counts"]
    return {"workers": workers, "runs": runs,
            "elapsed_s": result.elapsed,
            "runs_per_minute": result.runs_per_minute,
            "cluster_start_s": result.info.get("cluster_start_s"),
            "worker_warm_up_s": result.info.get("worker_warm_up_s"),
            "mean_run_s": sum(r["wall_time"] or 0.0 for r in result.records)
            / max(1, len(result.records)),
            "mean_cpu_s": sum(r.get("cpu_time") or 0.0
                              for r in result.records)
            / max(1, len(result.records)),
            "ok": counts["ok"], "diverged": counts["diverged"],
            "failed": counts["failed"]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args(argv)
    scenario = args.scenario or default_scenario()
    worker_counts = [int(w) for w in args.workers.split(",")]
    print(f"scenario {scenario}, {args.runs} runs of {args.duration:g} s, "
          f"{os.cpu_count()} cores, load average before "
          f"{os.getloadavg()[0]:.2f}")
    rows = []
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            order = worker_counts if k % 2 == 0 else worker_counts[::-1]
            round_rows = {}
            for w in order:
                row = measure(scenario, args.runs, args.duration, w,
                              Path(tmp) / f"r{k}w{w}")
                row["round"] = k
                row["load_after"] = os.getloadavg()[0]
                # CPU seconds the workers got per wall second: == workers
                # when each had a core; lower when others took the cores.
                row["cores_obtained"] = (row["mean_cpu_s"] * row["runs"]
                                         / row["elapsed_s"])
                rows.append(row)
                round_rows[w] = row
                print(f"  round {k} {w} worker(s): "
                      f"{row['runs_per_minute']:7.1f} runs/min "
                      f"({row['elapsed_s']:.1f} s for {args.runs} runs, "
                      f"{row['mean_run_s']:.2f} s wall and "
                      f"{row['mean_cpu_s']:.2f} s CPU a run; cores obtained "
                      f"{row['cores_obtained']:.2f}; cluster "
                      f"{row['cluster_start_s']:.1f} s + warm-up "
                      f"{row['worker_warm_up_s']:.1f} s; ok {row['ok']}, "
                      f"failed {row['failed']}; load {row['load_after']:.2f})",
                      flush=True)
            first = round_rows[worker_counts[0]]["runs_per_minute"]
            ratios.append({w: round_rows[w]["runs_per_minute"] / first
                           for w in worker_counts[1:]})
    for w in worker_counts[1:]:
        values = sorted(r[w] for r in ratios)
        median = values[len(values) // 2] if len(values) % 2 else \
            0.5 * (values[len(values) // 2 - 1] + values[len(values) // 2])
        print(f"scaling {w} vs {worker_counts[0]} worker(s): median "
              f"{median:.2f}x over {len(values)} round(s) "
              f"({', '.join(f'{v:.2f}' for v in values)})")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"scenario": scenario, "duration": args.duration,
             "rows": rows, "ratios": ratios}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
