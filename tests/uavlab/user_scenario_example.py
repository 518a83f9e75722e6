"""A scenario written outside ``uavlab/scenarios/``: the AR.Drone on a circle.

Only public pieces: a `ReferenceSource`, the `ArDrone` and the
`PDPositionController`, wired here, plus the framework's recorder. Run it
with ``uavlab run tests/uavlab/user_scenario_example.py`` or ``uavlab run
tests.uavlab.user_scenario_example:SCENARIO``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check
from uavlab.systems.controllers.pd import PDGains, PDPositionController
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)


@dataclass(frozen=True)
class CircleConfig:
    duration: float = 2.0
    seed: int = 0
    reference: ReferenceConfig = field(default_factory=lambda: ReferenceConfig(
        shape="circle", radius=0.5, period=10.0, altitude=1.0))
    controller: PDGains = field(default_factory=PDGains)


def build(config: CircleConfig, session) -> BuiltRun:
    builder = DiagramBuilder()
    ref = make_reference(config.reference)
    x0 = np.zeros(12)
    x0[:3] = ref.evaluate(0.0)[0]
    source = builder.AddNamedSystem("reference", ReferenceSource(ref))
    drone = builder.AddNamedSystem("ardrone", ArDrone(initial_state=x0))
    pd = builder.AddNamedSystem("pd", PDPositionController(config.controller))
    builder.Connect(source.GetOutputPort("reference"),
                    pd.GetInputPort("reference"))
    builder.Connect(drone.GetOutputPort("state"), pd.GetInputPort("state"))
    builder.Connect(pd.GetOutputPort("command"),
                    drone.GetInputPort("command"))
    rec = SignalRecorder(builder)
    rec.add("truth", drone.GetOutputPort("state"),
            {"position": slice(0, 3), "rpy": slice(3, 6),
             "velocity": slice(6, 9)}, period=0.02)
    rec.add("reference", source.GetOutputPort("reference"),
            {"position": slice(0, 3)}, period=0.02)
    return BuiltRun(builder.Build(), rec, check=truth_check(drone))


def metrics(config: CircleConfig, log: dict) -> dict:
    error = log["truth/position"] - log["reference/position"]
    rmse = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
    return {"tracking_rmse": {"value": rmse, "thesis": None, "unit": "m"}}


def plots(config, log, folder):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot(log["truth/position"][:, 0], log["truth/position"][:, 1])
    path = folder / "xy.png"
    fig.savefig(path)
    plt.close(fig)
    return [path]


def replay(config, log, rep):
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"])
    rep.add_trajectory_line("path", log["truth/position"])


SCENARIO = Scenario("user-circle", "a user's scenario: AR.Drone on a circle",
                    CircleConfig, build, metrics, plots, replay,
                    thesis_reference="none (a test's example)")
