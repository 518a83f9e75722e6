"""The `tracking` diagram: reference -> PD position loop -> AR.Drone.

    ReferenceSource --reference--> PDPositionController --command--> ArDrone
                                         ^                             |
                                         +--- state or estimate -------+

``estimator="truth"``: the true state closes the loop (5.13)-(5.15), the
AR.Drone's autopilot inside the plant. Any registered estimator of
`uavlab.blocks.estimators` (``ekf``, ``bias_ekf``, ``pf``, ``pf_bias``, ...) can
close it instead, fed by the vehicle's inertial sensors (IMU, optic flow,
ultrasonic), the motion-capture stream of 2.3 as its position fix and the
autopilot's ``thrust_torque``. Each block reads its own section of
`TrackingDiagramConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavlab.blocks.block import Block, RunConfig
from uavlab.blocks.control import add_pd_position, add_reference
from uavlab.blocks.estimators import (
    RigidBody,
    estimator_choice,
    estimator_names,
)
from uavlab.blocks.fusion import FusionConfig, apply_fusion_estimators
from uavlab.blocks.sensors import (
    InertialSensorsConfig,
    MocapConfig,
    apply_motion_capture,
)
from uavlab.blocks.vehicles import ArDroneConfig, add_ardrone
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.pd import PDGains, PDPositionController
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.references import ReferenceConfig, ReferenceSource
from uavlab.systems.state import POSITION
from uavlab.systems.validation import require

# the estimator the PD flies on: truth or any registered one
EstimatorChoice = estimator_choice("truth")


def _lemniscate() -> ReferenceConfig:
    """Ch. 4.5.1: a lemniscate 3 m long at 1 m height, 20 s a lap."""
    return ReferenceConfig(shape="lemniscate", size=3.0, period=20.0,
                           altitude=1.0, radius=1.0, ramp_time=4.0)


@dataclass(frozen=True)
class TrackingLoopConfig(RunConfig):
    """The loop's own section.

    estimator: what closes the PD loop: ``truth`` or a registered
        estimator.
    reference: the path (``reference.shape=circle|lemniscate``, ...).
    controller: PD gains (5.13)-(5.15) (system ``pd_controller``).
    """

    estimator: EstimatorChoice = "truth"
    reference: ReferenceConfig = field(default_factory=_lemniscate)
    controller: PDGains = field(default_factory=PDGains)

    def check(self):
        allowed = ("truth",) + estimator_names()
        require(self.estimator in allowed, "estimator",
                f"must be one of {'|'.join(allowed)}")


@dataclass(frozen=True)
class TrackingDiagramConfig(FusionConfig, MocapConfig, InertialSensorsConfig,
                            ArDroneConfig, TrackingLoopConfig):
    """What the diagram reads: the run's and the loop's fields, then the
    AR.Drone's, its sensors', the motion capture's and the estimators'
    sections (`blocks`)."""


@dataclass
class TrackingHandles:
    builder: Builder
    drone: ArDrone
    controller: PDPositionController
    reference: ReferenceSource
    feedback: object = None  # the output port the controller reads
    estimator: Block | None = None  # the fusion estimator, or None
    sensors: Block | None = None


def initial_state_at(reference) -> np.ndarray:
    """Hovering at the reference's start point, level, at rest."""
    p, _, _ = reference.evaluate(0.0)
    x0 = np.zeros(12)
    x0[POSITION] = p
    return x0


def build_tracking(config: TrackingDiagramConfig) -> TrackingHandles:
    """Adds the systems to a new builder and wires them; the sensors and the
    estimator only when ``estimator`` names a registered one (not
    ``truth``)."""
    c, b = config, Builder()
    ref = add_reference(b, c.reference)
    x0 = ref.params["initial_state"]
    closed = c.estimator != "truth"
    drone = add_ardrone(b, c, initial_state=x0, run_seed=c.seed,
                        sensors=c if closed else None)
    h = TrackingHandles(b, drone.system("plant"), None,
                        ref.system("reference"), feedback=drone["state"])
    if closed:
        h.sensors = drone.merged(apply_motion_capture(
            b, c, drone["state"], run_seed=c.seed))
        h.estimator = apply_fusion_estimators(
            b, c, (c.estimator,), h.sensors, body=RigidBody.of(c.ardrone),
            initial_state=x0, run_seed=c.seed)[c.estimator]
        h.feedback = h.estimator["estimated_state"]
    pd = add_pd_position(b, c.controller, feedback=h.feedback,
                         reference=ref["reference"])
    b.Connect(pd["command"], drone.input("command"))
    h.controller = pd.system("controller")
    return h
