"""The `tracking` diagram: reference -> PD position loop -> AR.Drone.

    ReferenceSource --reference--> PDPositionController --command--> ArDrone
                                         ^                             |
                                         +----------state--------------+

True state feedback (5.13)-(5.15), the AR.Drone's autopilot inside the plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from systems.controllers.pd import PDGains, PDPositionController
from systems.plants.ardrone import ArDrone, ArDroneParams
from systems.references import ReferenceConfig, ReferenceSource, make_reference


@dataclass
class TrackingHandles:
    builder: DiagramBuilder
    drone: ArDrone
    controller: PDPositionController
    reference: ReferenceSource


def initial_state_at(reference) -> np.ndarray:
    """Hovering at the reference's start point, level, at rest."""
    p, _, _ = reference.evaluate(0.0)
    x0 = np.zeros(12)
    x0[:3] = p
    return x0


def build_tracking(*, reference: ReferenceConfig, drone: ArDroneParams,
                   controller: PDGains) -> TrackingHandles:
    """Adds the three systems to a new builder and wires them."""
    builder = DiagramBuilder()
    ref = make_reference(reference)
    source = builder.AddNamedSystem("reference", ReferenceSource(ref))
    plant = builder.AddNamedSystem(
        "ardrone", ArDrone(drone, initial_state=initial_state_at(ref)))
    pd = builder.AddNamedSystem("pd_controller", PDPositionController(controller))
    builder.Connect(source.GetOutputPort("reference"),
                    pd.GetInputPort("reference"))
    builder.Connect(plant.GetOutputPort("state"), pd.GetInputPort("state"))
    builder.Connect(pd.GetOutputPort("command"), plant.GetInputPort("command"))
    return TrackingHandles(builder, plant, pd, source)
