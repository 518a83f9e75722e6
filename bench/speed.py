"""Speed of every scenario beside Drake's C++ quadrotor, with a profile.

For each scenario (or the ones named on the command line) a fresh process
runs it twice, short and long (no plots, no replay), and prints

- the *marginal* real-time factor: (long - short) simulated seconds over
  the difference of the two simulations' wall times, so that the build,
  the first frames and the output writing do not count;
- the same in CPU seconds of the simulation (all threads: the software
  renderer runs on both cores), the figure a loaded machine moves least;
- the C++ yardstick timed in the same process, before and after the
  scenario, by both clocks: `pydrake.examples.QuadrotorPlant` stabilised
  by LQR (best of the timings), and the scenario's share of it (its
  real-time factor over the yardstick's);
- the long run's whole real-time factor (build and outputs included);
- the process's peak memory (RSS);
- the top costs of a third run's simulation under cProfile (unless
  ``--no-profile``), by module (one module holds one system and its
  kernels) and by function (the kernels), as shares of the profiled time.

Then the start-up of a 1 s `tracking` run with its default outputs: the
time from the process's start to the first simulated step and the whole
process, best of ``--startup-runs`` fresh processes, beside the C++
yardstick (``--bytecode-cache``: with the modules' bytecode cached, as a
user's Python keeps it; this machine's ``PYTHONDONTWRITEBYTECODE`` makes
every start compile the project's modules).

Run: ``python bench/speed.py [SCENARIO ...] [--scale F] [--no-profile]``;
``SCENARIO`` is one of the keys of `SCENARIOS` (``python bench/speed.py
--list``). ``--scale`` multiplies the durations (0.3 for a quick look).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import pstats
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Case:
    """One timed scenario: its spec, overrides and the two durations."""

    scenario: str
    overrides: tuple[str, ...]
    short: float  # simulated seconds of the short run
    long: float  # ... of the long one
    profile: float  # ... of the profiled run


SCENARIOS = {
    "tracking": Case("tracking", (), 5.0, 65.0, 30.0),
    "gps-fusion": Case("gps-fusion", (), 5.0, 35.0, 15.0),
    "collision-free": Case("collision-free", (), 3.0, 15.0, 8.0),
    "face-follower": Case("face-follower", (), 3.0, 15.0, 8.0),
    "formation": Case("formation", (), 3.0, 15.0, 8.0),
    "cluttered": Case("collision-free", ("world.layout=cluttered",),
                      3.0, 15.0, 8.0),
    # not a default: the detector's window rendered (its pixels differ)
    "face-windowed": Case("face-follower", ("windowed_camera=true",),
                          3.0, 15.0, 8.0),
}
DEFAULT = ("tracking", "gps-fusion", "collision-free", "face-follower",
           "formation", "cluttered")


# ---------------------------------------------------------------- yardstick
def yardstick_seconds(duration: float = 10.0, clock=time.perf_counter
                      ) -> float:
    """Seconds (of `clock`: wall by default, `time.process_time` for CPU)
    to simulate Drake's C++ QuadrotorPlant under LQR."""
    import numpy as np
    from pydrake.examples import QuadrotorPlant, StabilizingLQRController
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant())
    controller = builder.AddSystem(
        StabilizingLQRController(plant, [0.0, 0.0, 1.0]))
    builder.Connect(controller.get_output_port(0), plant.get_input_port(0))
    builder.Connect(plant.get_output_port(0), controller.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    x0 = np.zeros(12)
    x0[:3] = [0.5, -0.5, 0.5]
    plant.GetMyMutableContextFromRoot(
        simulator.get_mutable_context()).SetContinuousState(x0)
    start = clock()
    simulator.AdvanceTo(duration)
    return clock() - start


def yardstick_factor(repeats: int = 3, duration: float = 10.0,
                     clock=time.perf_counter) -> float:
    """The yardstick's real-time factor by `clock`, best of `repeats`."""
    return duration / min(yardstick_seconds(duration, clock)
                          for _ in range(repeats))


# ------------------------------------------------------------------ profile
def _module_of(filename: str) -> str:
    """A profile entry's file as a short label: the repository path, a
    package name, or the kind of built-in."""
    if filename == "~":
        return "(built-in: C++/numpy/cv2 calls)"
    path = Path(filename)
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        pass
    parts = path.parts
    if "site-packages" in parts:
        i = parts.index("site-packages")
        return parts[i + 1] if i + 1 < len(parts) else filename
    return "(python stdlib)"


def top_costs(stats: pstats.Stats, count: int = 8) -> dict:
    """Own time grouped by module and by function, largest first, as
    shares of the profile's total own time."""
    by_module: dict[str, float] = {}
    by_function: dict[str, float] = {}
    total = 0.0
    for (filename, line, name), (_, _, tottime, _, _) in \
            stats.stats.items():  # type: ignore[attr-defined]
        total += tottime
        module = _module_of(filename)
        by_module[module] = by_module.get(module, 0.0) + tottime
        label = (f"{name}" if filename == "~"
                 else f"{module}:{name}")
        by_function[label] = by_function.get(label, 0.0) + tottime

    def top(d):
        rows = sorted(d.items(), key=lambda kv: -kv[1])[:count]
        return [(k, v / total if total else 0.0) for k, v in rows]

    return {"total_s": total, "by_module": top(by_module),
            "by_function": top(by_function)}


# ------------------------------------------------------------------- worker
class _SimulationClock:
    """Makes `uavlab.simulate`'s simulators count the CPU seconds their
    `AdvanceTo` calls take (all threads: the renderer's too) and, while
    `profiler` is set, run them under it, so that a profile holds the
    simulation and not the build or the outputs."""

    def __init__(self):
        import uavlab.simulate as sim_module

        self.cpu = 0.0
        self.profiler: cProfile.Profile | None = None
        clock = self

        class _Timed(sim_module.Simulator):
            def AdvanceTo(self, t):  # noqa: N802 - Drake's name
                start = time.process_time()
                if clock.profiler is not None:
                    clock.profiler.enable()
                try:
                    return super().AdvanceTo(t)
                finally:
                    if clock.profiler is not None:
                        clock.profiler.disable()
                    clock.cpu += time.process_time() - start

        sim_module.Simulator = _Timed


def _run(case: Case, duration: float, out: str,
         clock: _SimulationClock) -> tuple[float, float, float]:
    """One run (no plots, no replay): wall seconds of the simulation
    alone, CPU seconds of the simulation, wall seconds of the whole run
    with build and outputs."""
    from uavlab.runner import run_scenario

    start, cpu0 = time.perf_counter(), clock.cpu
    r = run_scenario(case.scenario, overrides=list(case.overrides),
                     duration=duration, out=out, plots=False, replay=False,
                     quiet=True, overwrite=True)
    if r.status != "complete":
        raise RuntimeError(f"{case.scenario} {case.overrides}: {r.status}")
    return r.simulate_time, clock.cpu - cpu0, time.perf_counter() - start


def worker(key: str, scale: float, profile: bool) -> dict:
    """Times one case in this process; returns its figures."""
    case = SCENARIOS[key]
    short, long_ = case.short * scale, case.long * scale
    clock = _SimulationClock()
    with tempfile.TemporaryDirectory() as tmp:
        yard = [yardstick_factor()]
        cpu_yard = [yardstick_factor(clock=time.process_time)]
        wall_short, cpu_short, _ = _run(case, short, f"{tmp}/short", clock)
        wall_long, cpu_long, whole_long = _run(case, long_, f"{tmp}/long",
                                               clock)
        yard.append(yardstick_factor())
        cpu_yard.append(yardstick_factor(clock=time.process_time))
        costs = None
        if profile:
            clock.profiler = cProfile.Profile()
            _run(case, case.profile * scale, f"{tmp}/profile", clock)
            costs = top_costs(pstats.Stats(clock.profiler))
    marginal = (long_ - short) / max(wall_long - wall_short, 1e-9)
    cpu_marginal = (long_ - short) / max(cpu_long - cpu_short, 1e-9)
    best_yard = max(yard)
    return {
        "scenario": key,
        "marginal_rtf": marginal,
        "long_run_rtf": long_ / wall_long,
        "whole_run_rtf": long_ / whole_long,
        "yardstick_rtf": best_yard,
        "share": marginal / best_yard,
        "cpu_marginal_rtf": cpu_marginal,
        "cpu_yardstick_rtf": max(cpu_yard),
        "cpu_share": cpu_marginal / max(cpu_yard),
        "peak_rss_mib": resource.getrusage(
            resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "costs": costs,
    }


# ------------------------------------------------------------------- parent
def _child(args: list[str]) -> dict:
    proc = subprocess.run([sys.executable, __file__, *args],
                          env=_child_env(),
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{args}: exit {proc.returncode}\n"
                           f"{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# The child of `startup`: `uavlab run tracking` noting the clocks at the
# AR.Drone's first update, the first simulated step.
_STARTUP_CHILD = r"""
import json, sys, time
first = {}
import uavlab.systems.plants.ardrone as ardrone
_update = ardrone.ArDrone._update
def timed_update(self, context, state):
    if not first:
        first.update(cpu=time.process_time(), wall=time.time())
    return _update(self, context, state)
ardrone.ArDrone._update = timed_update
from uavlab.discovery import resolve_scenario
from uavlab.runner import main
try:
    main(resolve_scenario("tracking"), sys.argv[1:])
except SystemExit:
    pass
print("FIRST-STEP " + json.dumps(first), file=sys.stderr)
"""


def _child_env() -> dict:
    """This checkout first on the children's path (a ``PYTHONPATH`` given
    to the bench stays behind it)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def startup(extra=(), repeat: int = 3, bytecode: bool = False
            ) -> dict[str, float]:
    """Best of `repeat` fresh processes running ``uavlab run tracking
    --duration 1`` (+ `extra` options): CPU and wall seconds from process
    start to the first simulated step (``first_cpu``, ``first_wall``), and
    of the whole process (``cpu``, ``wall``: the figure-drawing child
    included). With `bytecode`, the children keep their compiled modules
    in a cache (``PYTHONPYCACHEPREFIX``, filled by one run first), as a
    user's Python does: a ``PYTHONDONTWRITEBYTECODE`` environment
    otherwise compiles every project module at every start."""
    rows = []
    env = _child_env()
    with tempfile.TemporaryDirectory() as out:
        if bytecode:
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            env["PYTHONPYCACHEPREFIX"] = str(Path(out) / "pycache")
        for i in range(repeat + bytecode):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.time()
            p = subprocess.run(
                [sys.executable, "-c", _STARTUP_CHILD, "--duration", "1",
                 "--out", str(Path(out) / "run"), "--overwrite", "--quiet",
                 *extra], capture_output=True, text=True, env=env)
            wall = time.time() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime + after.ru_stime
                   - before.ru_utime - before.ru_stime)
            line = [x for x in p.stderr.splitlines()
                    if x.startswith("FIRST-STEP ")]
            first = json.loads(line[-1].split(" ", 1)[1]) if line else {}
            if bytecode and i == 0:
                continue  # the run that fills the cache
            rows.append((first.get("cpu", math.nan),
                         first.get("wall", math.nan) - start, cpu, wall))
    best = [min((r[i] for r in rows if not math.isnan(r[i])),
                default=math.nan) for i in range(4)]
    return dict(zip(("first_cpu", "first_wall", "cpu", "wall"), best))


def _print_table(rows: list[dict]) -> None:
    print(f"{'':16s} {'-------------- wall clock --------------':>40s} "
          f"{'------- CPU time -------':>26s}")
    print(f"{'scenario':16s} {'marginal x':>10s} {'whole x':>8s} "
          f"{'C++ x':>8s} {'share':>9s} {'marginal x':>10s} {'C++ x':>6s} "
          f"{'share':>8s} {'peak RSS':>9s}")
    for r in rows:
        print(f"{r['scenario']:16s} {r['marginal_rtf']:10.2f} "
              f"{r['whole_run_rtf']:8.2f} {r['yardstick_rtf']:8.0f} "
              f"{100 * r['share']:8.3f}% {r['cpu_marginal_rtf']:10.2f} "
              f"{r['cpu_yardstick_rtf']:6.0f} {100 * r['cpu_share']:7.3f}% "
              f"{r['peak_rss_mib']:5.0f} MiB")


def _print_costs(row: dict) -> None:
    costs = row["costs"]
    if not costs:
        return
    print(f"\n{row['scenario']}: top costs of the simulation, "
          f"{costs['total_s']:.1f} s profiled (own time)")
    for title, key in (("by module", "by_module"),
                       ("by function", "by_function")):
        print(f"  {title}:")
        for label, share in costs[key]:
            print(f"    {100 * share:5.1f} %  {label}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(DEFAULT))
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--no-profile", action="store_true")
    parser.add_argument("--startup-runs", type=int, default=3)
    parser.add_argument("--startup-only", action="store_true",
                        help="only the start-up figures")
    parser.add_argument("--bytecode-cache", action="store_true",
                        help="start-up with compiled modules cached")
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--json", help="also write the figures here")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.scale,
                                not args.no_profile)))
        return
    if args.list:
        print("\n".join(SCENARIOS))
        return
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario {unknown[0]!r}; one of "
                     f"{', '.join(SCENARIOS)}")
    if not args.scale > 0:
        parser.error("--scale must be > 0")
    print(f"load average at start: {os.getloadavg()[0]:.2f} "
          f"({os.cpu_count()} cores)")
    rows = []
    for key in [] if args.startup_only else args.scenarios:
        extra = ["--scale", str(args.scale)]
        if args.no_profile:
            extra.append("--no-profile")
        rows.append(_child(["--worker", key, *extra]))
        print(f"  {key}: {rows[-1]['marginal_rtf']:.2f}x real time",
              file=sys.stderr)
    if rows:
        print()
        _print_table(rows)
    for row in rows:
        _print_costs(row)
    result = {"scenarios": rows}
    if args.startup_runs > 0:
        yard = yardstick_factor(clock=time.process_time)
        s = startup(repeat=args.startup_runs, bytecode=args.bytecode_cache)
        yard = max(yard, yardstick_factor(clock=time.process_time))
        result["startup"] = dict(s, yardstick_cpu_x=yard)
        cache = ", bytecode cached" if args.bytecode_cache else ""
        print(f"\nstart-up, 1 s tracking run (best of {args.startup_runs}"
              f"{cache}): first simulated step after "
              f"{s['first_wall']:.2f} s ({s['first_cpu']:.2f} s CPU), whole "
              f"process {s['wall']:.2f} s ({s['cpu']:.2f} s CPU); C++ "
              f"yardstick {yard:.0f}x real time (CPU) beside it")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
