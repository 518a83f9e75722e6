"""Real-time factor of the `tracking` scenario, beside Drake's C++ quadrotor.

Prints simulated seconds per wall second for 60 simulated seconds of
`tracking` (AR.Drone + autopilot + PD + reference, logging on) without and
with the HTML replay, and for `pydrake.examples.QuadrotorPlant` stabilised
by LQR (the C++ yardstick). Run: ``python bench/realtime.py [--duration S]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np


def drake_lqr_hover(duration: float) -> float:
    """Wall seconds to simulate Drake's QuadrotorPlant under LQR."""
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
    context = simulator.get_mutable_context()
    x0 = np.zeros(12)
    x0[:3] = [0.5, -0.5, 0.5]
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant_context.SetContinuousState(x0)
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


def tracking(duration: float, replay: bool) -> tuple[float, float]:
    """Wall seconds of one `tracking` run: (simulation alone, whole run
    with build, log files and, if asked, the replay)."""
    from uavlab.runner import run_scenario

    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        r = run_scenario("tracking", duration=duration, out=out, plots=False,
                         replay=replay, quiet=True)
        return r.simulate_time, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    d = args.duration
    rows = []
    runs = [tracking(d, replay=False) for _ in range(3)]  # best of three
    rows.append(("tracking: simulation alone", min(r[0] for r in runs)))
    rows.append(("tracking: whole run, no replay", min(r[1] for r in runs)))
    rows.append(("tracking: whole run, with replay",
                 min(tracking(d, replay=True)[1] for _ in range(3))))
    rows.append(("drake QuadrotorPlant + LQR (C++)", drake_lqr_hover(d)))
    print(f"{'system':36s} {'sim s':>7s} {'wall s':>8s} {'realtime x':>11s}")
    for name, wall in rows:
        print(f"{name:36s} {d:7.1f} {wall:8.3f} {d / wall:11.1f}")


if __name__ == "__main__":
    main()
