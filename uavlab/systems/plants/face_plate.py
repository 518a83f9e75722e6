"""A face image carried by a drone: the leader's face plate of formation
flight (future work 7.4: "attach the image of a face to another quadrotor
and use the developed system for formation flight").

The plate is the walker's face (``uavlab/systems/plants/walker.py``: the same
texture, at the same scale, so the Haar box around it is ``face_diameter``
wide, d_f of (5.5)) on a thin box fixed to the carrier's body frame B at
``p_BF``, looking along body -x: out of the drone's back, towards a
follower flying behind with the same heading. A fronto-parallel plate
images without foreshortening at any lateral offset (pinhole), so a
follower beside the path (a V) sees the same face size at the same depth.

`FacePlate` registers the visual on the carrier's SceneGraph frame (it
adds no source or frame of its own) and outputs the face centre in the
world, the ground truth that (5.5)-(5.6) estimate::

    p_WF = p_WB + R_WB(phi, theta, psi) p_BF                    (1.5)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import LeafSystem

from uavlab.systems.plants.visuals import visual_instance
from uavlab.systems.plants.walker import FACE_BOX_FRACTION, face_texture
from uavlab.systems.state import PITCH, POSITION, ROLL, YAW
from uavlab.systems.validation import require

FACE_PLATE_LABEL = 6  # render label of every face plate


@dataclass(frozen=True)
class FacePlateParams:
    """face_diameter: the Haar box width of the face on the plate, d_f of
    (5.5) [m] (the walker's 0.16 m); p_BF: the face centre in the carrier's
    body frame [m] (behind the rear rotors, at the hull's height);
    texture: a ``face_texture`` kind (``target``: the walker's face)."""

    face_diameter: float = 0.16
    p_BF: tuple[float, float, float] = (-0.25, 0.0, 0.0)
    texture: str = "target"

    def __post_init__(self):
        require(self.face_diameter > 0, "face_diameter", "must be > 0 m")
        require(len(self.p_BF) == 3 and all(math.isfinite(v)
                                            for v in self.p_BF),
                "p_BF", "must be 3 finite numbers [m]")
        require(self.texture in ("target", "bystander", "poster", "smiley"),
                "texture", "must be target|bystander|poster|smiley")

    @property
    def side(self) -> float:
        """The textured square's side [m] (the face box is a fraction of
        the texture, ``FACE_BOX_FRACTION``)."""
        return self.face_diameter / FACE_BOX_FRACTION


def face_plate_position(state, p_BF) -> np.ndarray:
    """p_WF (3) of the face centre for a carrier 12-state, (1.5)."""
    x = np.asarray(state, dtype=float)
    R = RollPitchYaw(x[ROLL], x[PITCH], x[YAW]).ToRotationMatrix().matrix()
    return x[POSITION] + R @ np.asarray(p_BF, dtype=float)


def face_plate_pose(params: FacePlateParams) -> RigidTransform:
    """X_BF of the plate: at p_BF, its textured +x face turned to body -x
    (a yaw of pi, as the walker's face looks along world -x)."""
    return RigidTransform(RollPitchYaw(0.0, 0.0, math.pi), list(params.p_BF))


class FacePlate(LeafSystem):
    """The face plate on a drone, and where its face is.

    .. pydrake_system::
        name: FacePlate
        input_ports:
        - state
        output_ports:
        - face_position

    ``state`` (12): the carrier's true state; ``face_position`` (3): p_WF
    [m], for the true relative position of (5.5)-(5.6). The visual is
    registered at construction on ``frame_id`` of ``source_id`` (the
    carrier's `DroneGeometrySystem`), so it moves with the drone.
    """

    def __init__(self, scene_graph, source_id, frame_id, *,
                 params: FacePlateParams = FacePlateParams(),
                 name: str = "face_plate"):
        super().__init__()
        self._params = params
        scene_graph.RegisterGeometry(source_id, frame_id, visual_instance(
            face_plate_pose(params), Box(0.004, params.side, params.side),
            name, label=FACE_PLATE_LABEL,
            texture=face_texture(params.texture),
            illustration_rgba=(0.9, 0.8, 0.7, 1.0)))
        self._state = self.DeclareVectorInputPort("state", 12)
        self.DeclareVectorOutputPort(
            "face_position", 3, lambda c, o: o.SetFromVector(
                face_plate_position(self._state.Eval(c), params.p_BF)))

    @property
    def params(self) -> FacePlateParams:
        return self._params


def add_face_plate(builder, scene_graph, geometry, state_port, *,
                   params: FacePlateParams = FacePlateParams(),
                   name: str = "face_plate") -> FacePlate:
    """A `FacePlate` on the drone whose `DroneGeometrySystem` is
    ``geometry`` (``add_drone_geometry(...).system``, or a camera block's
    ``system("geometry")``), fed by that drone's ``state_port``."""
    plate = builder.AddNamedSystem(name, FacePlate(
        scene_graph, geometry.source_id, geometry.frame_id, params=params,
        name=name))
    builder.Connect(state_port, plate.GetInputPort("state"))
    return plate
