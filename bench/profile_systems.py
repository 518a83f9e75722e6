"""Where a scenario's simulation time goes: by system and by kernel.

    python bench/profile_systems.py gps-fusion [--duration 20] [--top 15]

A sampling profile (pyinstrument) of one `uavlab.runner.run_scenario`
(no plots, no replay), reduced to the time inside `uavlab.simulate`:

- by system: every sample is charged to the innermost Drake `LeafSystem`
  callback on its stack (a method of a LeafSystem subclass; a helper method
  of the same class counts with it, an upstream output computed through
  `Eval` goes to its own system); samples outside every Python callback
  are the simulator's own C++ work (events, C++ systems, state copies);
- by kernel: to the innermost function of the project (``uavlab/``) on
  the stack, so numpy and Drake's port calls count with the project
  function that made them.

`profile_scenario` is the importable part. pyinstrument is a bench-only
package (the ``bench`` extra: ``pip install -e ".[bench]"``);
``bench/speed.py`` gives the same split by module from cProfile.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PROJECT_DIRS = ("uavlab",)  # the package: systems, blocks, diagrams, ...
SIMULATOR = "(Drake C++: simulator, events, C++ systems)"


@dataclass
class SystemProfile:
    """Seconds (sampled) of one run's simulation, grouped two ways."""

    scenario: str
    duration: float
    simulate_s: float  # wall seconds inside uavlab.simulate (profiled)
    total_s: float  # the whole run_scenario (profiled)
    by_system: dict = field(default_factory=dict)  # name -> s
    by_kernel: dict = field(default_factory=dict)  # name -> s

    def report(self, top: int = 15) -> str:
        lines = [f"{self.scenario}: {self.duration:g} s simulated, "
                 f"{self.simulate_s:.2f} s in simulate "
                 f"(profiled; whole run {self.total_s:.2f} s)"]
        for title, table in (("by system", self.by_system),
                             ("by kernel", self.by_kernel)):
            lines.append(f"  top {title}:")
            rows = sorted(table.items(), key=lambda kv: -kv[1])[:top]
            for name, s in rows:
                share = 100.0 * s / self.simulate_s if self.simulate_s else 0
                lines.append(f"    {share:5.1f} %  {s:7.3f} s  {name}")
        return "\n".join(lines)


def _leaf_system_classes() -> set:
    """Qualified names of every LeafSystem subclass loaded (after a run)."""
    from pydrake.systems.framework import LeafSystem

    names, todo = set(), [LeafSystem]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            if sub.__qualname__ not in names:
                names.add(sub.__qualname__)
                todo.append(sub)
    return names


def _project_name(frame) -> str | None:
    """``module.Class.function`` of a project frame, else None."""
    path = Path(frame.file_path or "")
    try:
        rel = path.resolve().relative_to(ROOT)
    except ValueError:
        return None
    if not rel.parts or rel.parts[0] not in PROJECT_DIRS:
        return None
    module = ".".join(rel.with_suffix("").parts)
    cls = frame.class_name
    return f"{module}.{cls + '.' if cls else ''}{frame.function}"


def _find(frame, function: str, file_end: str):
    if frame.function == function and (frame.file_path or "").endswith(
            file_end):
        return frame
    for child in frame.children:
        hit = _find(child, function, file_end)
        if hit is not None:
            return hit
    return None


def _charge(frame, systems: set, system: str, kernel: str,
            by_system, by_kernel):
    """Charges each frame's self time to the innermost system callback and
    project function above it (iterative: deep stacks)."""
    stack = [(frame, system, kernel)]
    while stack:
        f, sys_name, ker = stack.pop()
        if f.class_name in systems:
            sys_name = f.class_name
        name = _project_name(f)
        if name is not None:
            ker = name
        if f.total_self_time:
            by_system[sys_name] += f.total_self_time
            by_kernel[ker] += f.total_self_time
        # synthetic children ([self], [await]) are in total_self_time
        stack.extend((c, sys_name, ker) for c in f.children
                     if not c.is_synthetic)


def profile_scenario(scenario: str, duration: float, *, overrides=(),
                     seed=None, interval: float = 0.0005) -> SystemProfile:
    """Runs ``scenario`` for ``duration`` simulated seconds under a
    sampling profiler; returns its costs by system and by kernel."""
    from pyinstrument import Profiler

    from uavlab.runner import run_scenario

    profiler = Profiler(interval=interval)
    with tempfile.TemporaryDirectory() as out:
        profiler.start()
        run_scenario(scenario, duration=duration, out=out, plots=False,
                     replay=False, quiet=True, overrides=tuple(overrides),
                     seed=seed, overwrite=True)
        session = profiler.stop()
    root = session.root_frame()
    sim = _find(root, "simulate", "uavlab/simulate.py")
    by_system, by_kernel = defaultdict(float), defaultdict(float)
    if sim is not None:
        _charge(sim, _leaf_system_classes(), SIMULATOR, SIMULATOR,
                by_system, by_kernel)
    return SystemProfile(scenario, duration,
                         sim.time if sim is not None else 0.0, root.time,
                         dict(by_system), dict(by_kernel))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--set", dest="overrides", action="append",
                        default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    print(profile_scenario(args.scenario, args.duration,
                           overrides=args.overrides).report(args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
