"""The `payload-transport` diagram (ch. 6): square path -> controller ->
quadrotor with a rod-suspended load (3D MultibodyPlant).

    ReferenceSource --reference--> controller --thrust_torque--> adapter
         (square)                     ^                            |
                                      +---- feedback (12) ---------+ state
                                 MultibodyPlant <--generalized_force--+

The controller sees the quadrotor's state (true or estimated) and the
reference only; the swing is an output of the plant for the log, never a
controller input.

``estimator`` other than ``truth`` puts the visual chain of ch. 4.3.2
around the flight, as the thesis flew it (`uavlab.blocks.visual`): the textured
room of :mod:`uavlab.systems.plants.world` around the square, the forward camera
on the drone, the monocular SLAM and the visual EKF fusing it with the
inertial block (IMU, optic flow, ultrasonic; `uavlab.blocks.sensors`). ``slam``
feeds the visual EKF's estimate back; ``ekf``, ``pf`` and ``bias_ekf`` a
chapter-3 fusion filter (`uavlab.blocks.estimators`) on the inertial block, the
visual EKF's metric position as its position fix and the controller's
``thrust_torque`` (its process model (3.13) lumps the load into the mass:
the swing's pull is the unmodelled disturbance).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from uavlab.blocks import Block
from uavlab.blocks.estimators import RigidBody, check_estimator
from uavlab.blocks.fusion import FusionConfig, apply_fusion_estimators
from uavlab.blocks.sensors import InertialSensorsConfig, apply_inertial_sensors
from uavlab.blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
    add_room,
    add_visual_localization,
)
from uavlab.blocks.wiring import Builder
from uavlab.systems.controllers.ida_pbc import IdaPbcController, IdaPbcParams
from uavlab.systems.controllers.payload_baseline import (
    PayloadBaselineController,
    PayloadBaselineParams,
)
from uavlab.systems.controllers.swing_free_3d import (
    SwingFree3dController,
    SwingFree3dParams,
)
from uavlab.systems.plants.cable_payload import (
    AddCablePayloadQuadrotor,
    CablePayloadHandles,
    CablePayloadParams,
)
from uavlab.systems.plants.drone_geometry import add_drone_geometry
from uavlab.systems.references import ReferenceSource
from uavlab.systems.state import POSITION

CONTROLLERS = ("ida_pbc", "baseline", "swing_free_3d")
SOURCES = ("truth", "slam")  # the feedback choices beside the estimators


@dataclass
class PayloadTransportHandles:
    builder: DiagramBuilder
    plant: CablePayloadHandles
    controller: object
    reference: ReferenceSource
    initial_state: np.ndarray
    feedback: object = None  # the port the controller's "state" reads
    inertial: Block | None = None  # IMU, optic flow, ultrasonic
    visual: Block | None = None  # camera, SLAM, visual EKF (uavlab.blocks.visual)
    estimators: dict = field(default_factory=dict)  # name -> Block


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
    raise ValueError(f"controller must be one of {'|'.join(CONTROLLERS)}, "
                     f"got {kind!r}")


def build_payload_transport(
        *, reference, plant: CablePayloadParams, controller: str,
        ida_pbc: IdaPbcParams, baseline: PayloadBaselineParams,
        swing_free_3d: SwingFree3dParams, time_step: float = 0.0,
        estimator: str = "truth", room: RoomParams = RoomParams(),
        room_centre=(0.0, 0.0),
        camera: ForwardCameraParams = ForwardCameraParams(),
        visual: VisualLocalizationParams = VisualLocalizationParams(),
        sensors: InertialSensorsConfig = InertialSensorsConfig(),
        estimators: FusionConfig = FusionConfig(), seed: int = 0
) -> PayloadTransportHandles:
    """``reference``: an object with ``evaluate(t) -> (p, v, a)`` (the
    square of :mod:`uavlab.systems.references.waypoints`). The drone starts
    hovering at the reference's start with the load hanging at rest.
    ``estimator``: truth | slam | a registered estimator (see the module
    doc); ``room`` (centred on ``room_centre``, front wall along +x),
    ``camera``, ``visual``, ``sensors`` (the inertial sensors' section)
    and ``estimators`` (the fusion estimators' section) are the
    localization chain's, unused with ``truth``. Every noise source is
    seeded from ``seed``."""
    check_estimator(estimator, *SOURCES)
    builder = Builder()
    source = builder.AddNamedSystem("reference", ReferenceSource(reference))
    handles = AddCablePayloadQuadrotor(builder, plant, time_step=time_step,
                                       visuals=estimator == "truth")
    law = builder.AddNamedSystem(
        "controller", make_controller(controller, plant=plant,
                                      ida_pbc=ida_pbc, baseline=baseline,
                                      swing_free_3d=swing_free_3d))
    x0 = np.zeros(12)
    x0[POSITION] = reference.evaluate(0.0)[0]
    h = PayloadTransportHandles(builder, handles, law, source, x0,
                                feedback=handles.state_output)
    if estimator != "truth":
        state = handles.state_output
        add_room(handles.scene_graph, room, centre=room_centre)
        drone = add_drone_geometry(builder, handles.scene_graph, state)
        h.inertial = apply_inertial_sensors(builder, sensors, state,
                                            run_seed=seed)
        h.visual = add_visual_localization(
            builder, handles.scene_graph, drone_frame_id=drone.frame_id,
            inertial=h.inertial, initial_state=x0, run_seed=seed,
            camera=camera, visual=visual)
        h.estimators["visual_ekf"] = h.visual
        h.feedback = h.visual["estimated_state"]
    if estimator not in SOURCES:
        sources = h.inertial.merged(h.visual)
        sources.outputs["thrust_torque"] = law.GetOutputPort("thrust_torque")
        body = RigidBody(mass=plant.total_mass, gravity=plant.gravity,
                         inertia=tuple(plant.inertia))
        h.estimators.update(apply_fusion_estimators(
            builder, estimators, (estimator,), sources, body=body,
            initial_state=x0, run_seed=seed))
        h.feedback = h.estimators[estimator]["estimated_state"]
    builder.Connect(source.GetOutputPort("reference"),
                    law.GetInputPort("reference"))
    builder.Connect(h.feedback, law.GetInputPort("state"))
    builder.Connect(law.GetOutputPort("thrust_torque"),
                    handles.thrust_torque_input)
    return h
