"""Speed of the Gymnasium tracking env against the tracking scenario.

Times, for 10 s of simulated time on seed 0:

- env: ``gymnasium.make("uavlab/Tracking-v0")`` + ``reset(seed=0)`` (the
  diagram's build) + 1000 ``step``s of the thesis's PD as a policy;
- env, reused: a second ``reset(seed=0)`` (no rebuild) + the 1000 steps;
- scenario: the tracking scenario with ``estimator=ekf`` (the same sensors
  and estimator): its build + simulate + log collection (what the env's
  figure compares with) and the whole ``run_scenario`` (also writing
  log.npz/mat/mcap, diagram.svg, metrics), without plots and replay.

Wall and CPU seconds (process time: on a shared machine the CPU figure is
the fair one), beside Drake's C++ yardstick timed in the same process
(`speed.yardstick_factor`: QuadrotorPlant under LQR, its CPU real-time
factor) and the env's share of it (the reused episode's simulated
seconds per CPU second over the yardstick's). Targets: the env's
make+reset+steps at most the scenario's build+simulate+log (issue 14);
issue 23: ms CPU per step.

    .venv/bin/python bench/gym.py [--repeat 2] [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _clocks():
    return time.perf_counter(), time.process_time()


def _since(start):
    wall, cpu = _clocks()
    return wall - start[0], cpu - start[1]


def env_episode(duration: float, env=None):
    """(env, (wall, cpu) of make + reset + steps, (wall, cpu) of the reset
    alone, steps)."""
    import gymnasium

    import uavlab.envs  # noqa: F401
    from gym_pd_policy import pd_policy

    policy = pd_policy()
    start = _clocks()
    if env is None:
        env = gymnasium.make("uavlab/Tracking-v0", duration=duration)
    observation, _ = env.reset(seed=0)
    built = _since(start)
    steps = 0
    while True:
        observation, _, terminated, truncated, _ = env.step(
            policy(observation))
        steps += 1
        if terminated or truncated:
            break
    return env, _since(start), built, steps


def scenario_core(duration: float):
    """(wall, cpu) of the tracking scenario's build + simulate + log, no
    files (what `RunResult.wall_time` counts, without the drawing)."""
    from uavlab.discovery import resolve_scenario
    from uavlab.runner import resolve_config
    from uavlab.scenario import Session
    from uavlab.simulate import simulate

    scenario = resolve_scenario("tracking")
    config = resolve_config(scenario, None, ["estimator=ekf"], 0, duration)
    start = _clocks()
    built = scenario.build(config, Session(quiet=True))
    simulator = simulate(built.diagram, duration, check=built.check)
    built.recorder.collect(simulator.get_context())
    return _since(start)


def scenario_run(duration: float):
    """(wall, cpu) of the whole ``run_scenario`` (files written too)."""
    from uavlab.runner import run_scenario

    with tempfile.TemporaryDirectory() as out:
        start = _clocks()
        run_scenario("tracking", duration=duration, out=out,
                     overrides=["estimator=ekf"], plots=False,
                     replay=False, quiet=True)
        return _since(start)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.1f} "
          f"({os.cpu_count()} CPUs)")
    scenario_run(1.0)  # imports and caches out of the figures
    from speed import yardstick_factor

    ratios = []
    for i in range(args.repeat):
        yard = yardstick_factor(clock=time.process_time)
        env, (wall, cpu), (rwall, _), steps = env_episode(args.duration)
        _, (again, again_cpu), _, _ = env_episode(args.duration, env)
        env.close()
        swall, scpu = scenario_core(args.duration)
        rwall_all, rcpu_all = scenario_run(args.duration)
        ratios.append(cpu / scpu)
        print(f"[{i}] env make+reset+{steps} steps: {wall:5.2f} s wall "
              f"{cpu:5.2f} s CPU (reset {rwall:.2f} s, "
              f"{1e3 * cpu / steps:.2f} ms CPU/step); reused "
              f"{again:5.2f} s wall {again_cpu:5.2f} s CPU "
              f"({1e3 * again_cpu / steps:.3f} ms CPU/step)")
        env_factor = steps * env.unwrapped.params.time_step / again_cpu
        print(f"    C++ yardstick {yard:6.0f}x real time (CPU); the env "
              f"reused {env_factor:5.1f}x, share "
              f"{100 * env_factor / yard:.2f} %")
        print(f"    scenario build+simulate+log: {swall:5.2f} s wall "
              f"{scpu:5.2f} s CPU; whole run_scenario {rwall_all:5.2f} s "
              f"wall {rcpu_all:5.2f} s CPU; env/scenario CPU "
              f"{cpu / scpu:.2f}, wall {wall / swall:.2f}")
    print(f"env/scenario CPU ratio, best {min(ratios):.2f} "
          f"(target <= 1)")
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
