"""The thesis's PD (5.13)-(5.15) as a Gymnasium policy on ``uavlab/Tracking-v0``.

The policy reads only the observation (the EKF's estimate and the
reference), computes `uavlab.systems.controllers.pd.pd_position_command` with the
tracking scenario's gains and returns it normalised by the firmware
limits; a zero policy (hover command) is the baseline. Prints the return,
the true tracking RMSE after the settle time and the wall time per
episode. Not a `Scenario` (``uavlab run`` does not take it):

    .venv/bin/python examples/gym_pd_policy.py --episodes 2 --duration 20
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import uavlab.envs  # noqa: F401 - registers the environments
from uavlab.envs.base import normalise_command
from uavlab.systems.controllers.pd import PDGains, pd_position_command


def pd_policy(gains: PDGains = PDGains(), drone=None):
    """observation -> action: (5.13)-(5.15) on the estimate and the
    reference, normalised to [-1, 1]."""
    from uavlab.systems.plants.ardrone import ArDroneParams

    drone = drone or ArDroneParams()

    def policy(observation):
        state, reference = observation[:12], observation[12:21]
        return normalise_command(
            pd_position_command(state.tolist(), reference.tolist(), gains),
            drone)

    return policy


def zero_policy(observation):
    return np.zeros(4, np.float32)


def evaluate(env, policy, seed: int, settle_time: float = 5.0) -> dict:
    """One episode from ``reset(seed=seed)``: return, true tracking RMSE
    after ``settle_time``, steps, wall seconds."""
    start = time.perf_counter()
    observation, info = env.reset(seed=seed)
    total, errors, steps = 0.0, [], 0
    while True:
        observation, reward, terminated, truncated, info = env.step(
            policy(observation))
        total += reward
        steps += 1
        if info["time"] >= settle_time:
            errors.append(info["error"])
        if terminated or truncated:
            break
    errors = np.asarray(errors).reshape(-1, 3)
    rmse = float(np.sqrt(np.mean(np.sum(errors ** 2, axis=1)))) \
        if len(errors) else float("nan")
    return {"return": total, "rmse": rmse, "steps": steps,
            "terminated": bool(terminated),
            "wall": time.perf_counter() - start}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--estimator", default="ekf")
    args = p.parse_args(argv)
    env = gymnasium.make("uavlab/Tracking-v0", duration=args.duration,
                         estimator=args.estimator)
    for name, policy in (("pd", pd_policy()), ("zero", zero_policy)):
        for seed in range(args.episodes):
            r = evaluate(env, policy, seed)
            print(f"{name:5s} seed {seed}: return {r['return']:9.2f}  "
                  f"tracking RMSE {r['rmse']:.3f} m  steps {r['steps']}"
                  f"{'  (terminated)' if r['terminated'] else ''}  "
                  f"{r['wall']:.1f} s wall")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
