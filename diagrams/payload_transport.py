"""The `payload-transport` diagram (ch. 6): square path -> controller ->
quadrotor with a rod-suspended load (3D MultibodyPlant).

    ReferenceSource --reference--> controller --thrust_torque--> adapter
         (square)                     ^                            |
                                      +---- state (12, truth) -----+
                                 MultibodyPlant <--generalized_force--+

The controller sees the quadrotor's state and the reference only; the swing
is an output of the plant for the log, never a controller input.

``localization="slam"`` replaces the true state by the visual-inertial
estimate of ch. 4.3.2, as the thesis flew it: the textured room of
:mod:`systems.plants.world` around the square, the forward camera on the
drone, the monocular SLAM and the visual EKF fusing it with the IMU, optic
flow and ultrasonic altimeter (the `collision-free` scenario's chain, reused
through :func:`diagrams.collision_free.add_slam`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace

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
    feedback: object = None  # the port the controller's "state" reads
    slam: object = None  # the localization chain's handles, or None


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
                            time_step: float = 0.0, slam=None,
                            room_centre=(0.0, 0.0)
                            ) -> PayloadTransportHandles:
    """``reference``: an object with ``evaluate(t) -> (p, v, a)`` (the
    square of :mod:`systems.references.waypoints`). The drone starts
    hovering at the reference's start with the load hanging at rest.
    ``slam``: None (true-state feedback) or an object with the
    `collision-free` scenario's ``slam``, ``world``, ``camera`` and
    ``seed`` fields (visual-inertial feedback); ``room_centre``: the
    room's centre (the square's)."""
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("reference", ReferenceSource(reference))
    handles = AddCablePayloadQuadrotor(builder, plant, time_step=time_step,
                                       visuals=slam is None)
    law = builder.AddNamedSystem(
        "controller", make_controller(controller, plant=plant,
                                      ida_pbc=ida_pbc, baseline=baseline,
                                      swing_free_3d=swing_free_3d))
    x0 = np.zeros(12)
    x0[:3] = reference.evaluate(0.0)[0]
    feedback, chain = handles.state_output, None
    if slam is not None:
        chain = add_visual_localization(builder, handles, slam, x0,
                                        room_centre)
        feedback = chain.estimated_state
    builder.Connect(source.GetOutputPort("reference"),
                    law.GetInputPort("reference"))
    builder.Connect(feedback, law.GetInputPort("state"))
    builder.Connect(law.GetOutputPort("thrust_torque"),
                    handles.thrust_torque_input)
    return PayloadTransportHandles(builder, handles, law, source, x0,
                                   feedback, chain)


def add_visual_localization(builder, handles: CablePayloadHandles, config,
                            initial_state, room_centre):
    """Room, forward camera, SLAM and visual EKF on the payload plant's
    SceneGraph; returns the chain's handles (``estimated_state`` port,
    ``slam``, ``estimator``, ``camera``)."""
    from diagrams.collision_free import add_slam
    from systems.plants.drone_geometry import add_drone_geometry
    from systems.plants.world import World
    from systems.sensors.cameras import (
        FORWARD_CAMERA,
        add_color_camera,
        add_renderer,
    )

    scene_graph = handles.scene_graph
    centre = tuple(float(v) for v in room_centre)
    World(replace(config.world.params(), centre=centre)).register(scene_graph)
    drone = add_drone_geometry(builder, scene_graph, handles.state_output)
    camera_params = replace(FORWARD_CAMERA, rate=config.camera.rate)
    add_renderer(scene_graph)
    camera = add_color_camera(builder, scene_graph, drone.frame_id,
                              camera_params,
                              on_demand=config.camera.on_demand)
    chain = SimpleNamespace(builder=builder, camera=camera,
                            plant=handles.adapter,
                            plant_initial_state=initial_state, slam=None,
                            estimator=None, estimated_state=None,
                            sparse_map_port=None)
    add_slam(chain, config, camera_params)
    if chain.estimated_state is None:
        raise RuntimeError("localization=slam needs the visual EKF "
                           "(systems.estimators.visual_ekf)")
    return chain
