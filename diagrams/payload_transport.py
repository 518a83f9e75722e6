"""The `payload-transport` diagram (ch. 6): square path -> controller ->
quadrotor with a rod-suspended load (3D MultibodyPlant).

    ReferenceSource --reference--> controller --thrust_torque--> adapter
         (square)                     ^                            |
                                      +---- state (12, truth) -----+
                                 MultibodyPlant <--generalized_force--+

The controller sees the quadrotor's state and the reference only; the swing
is an output of the plant for the log, never a controller input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from systems.controllers.ida_pbc import IdaPbcController, IdaPbcParams
from systems.controllers.payload_baseline import (
    PayloadBaselineController,
    PayloadBaselineParams,
)
from systems.controllers.swing_free_3d import (
    SwingFree3dController,
    SwingFree3dParams,
)
from systems.plants.cable_payload import (
    AddCablePayloadQuadrotor,
    CablePayloadHandles,
    CablePayloadParams,
)
from systems.references import ReferenceSource


@dataclass
class PayloadTransportHandles:
    builder: DiagramBuilder
    plant: CablePayloadHandles
    controller: object
    reference: ReferenceSource
    initial_state: np.ndarray


def make_controller(kind: str, *, plant: CablePayloadParams,
                    ida_pbc: IdaPbcParams, baseline: PayloadBaselineParams,
                    swing_free_3d: SwingFree3dParams):
    """The selected law (``ida_pbc`` | ``baseline`` | ``swing_free_3d``)."""
    if kind == "ida_pbc":
        return IdaPbcController(ida_pbc)
    if kind == "baseline":
        return PayloadBaselineController(baseline)
    if kind == "swing_free_3d":
        return SwingFree3dController(swing_free_3d, plant)
    raise ValueError(f"unknown controller {kind!r}")


def build_payload_transport(*, reference, plant: CablePayloadParams,
                            controller: str, ida_pbc: IdaPbcParams,
                            baseline: PayloadBaselineParams,
                            swing_free_3d: SwingFree3dParams,
                            time_step: float = 0.0
                            ) -> PayloadTransportHandles:
    """``reference``: an object with ``evaluate(t) -> (p, v, a)`` (the
    square of :mod:`systems.references.waypoints`). The drone starts
    hovering at the reference's start with the load hanging at rest."""
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("reference", ReferenceSource(reference))
    handles = AddCablePayloadQuadrotor(builder, plant, time_step=time_step)
    law = builder.AddNamedSystem(
        "controller", make_controller(controller, plant=plant, ida_pbc=ida_pbc,
                                      baseline=baseline,
                                      swing_free_3d=swing_free_3d))
    builder.Connect(source.GetOutputPort("reference"),
                    law.GetInputPort("reference"))
    builder.Connect(handles.state_output, law.GetInputPort("state"))
    builder.Connect(law.GetOutputPort("thrust_torque"),
                    handles.thrust_torque_input)
    x0 = np.zeros(12)
    x0[:3] = reference.evaluate(0.0)[0]
    return PayloadTransportHandles(builder, handles, law, source, x0)
