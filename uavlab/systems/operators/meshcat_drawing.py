"""Drawing a drone in a live Meshcat scene.

`LiveDrone` shows a primitive quadrotor (body, four rotors, a red nose) at
a 12-state, for live sessions whose diagram has no SceneGraph visualizer
(`uavlab.live`'s ground station, `uavlab.systems.operators.meshcat_handle`).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box, Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import LeafSystem

from uavlab.systems.state import PITCH, POSITION, ROLL, YAW


class LiveDrone(LeafSystem):
    """Shows a primitive quadrotor at a 12-state in the live scene (30 Hz),
    for scenarios without a SceneGraph visualizer.

    .. pydrake_system::
        name: LiveDrone
        input_ports:
        - state (12)
    """

    def __init__(self, meshcat, *, path: str = "/live_drone",
                 arm_length: float = 0.18, period: float = 1.0 / 30.0):
        super().__init__()
        self._meshcat = meshcat
        self.path = path
        self._state = self.DeclareVectorInputPort("state", 12)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        L = arm_length
        meshcat.SetObject(f"{path}/model/body", Box(0.6 * L, 0.6 * L, 0.2 * L),
                          Rgba(0.25, 0.25, 0.28, 1.0))
        for i, angle in enumerate((45.0, 135.0, 225.0, 315.0)):
            a = math.radians(angle)
            color = (Rgba(0.85, 0.15, 0.1, 0.7) if i in (0, 3)
                     else Rgba(0.1, 0.35, 0.85, 0.7))
            meshcat.SetObject(f"{path}/model/rotor{i}", Cylinder(0.5 * L, 0.03 * L),
                              color)
            meshcat.SetTransform(f"{path}/model/rotor{i}", RigidTransform(
                [L * math.cos(a), L * math.sin(a), 0.1 * L]))
        meshcat.SetObject(f"{path}/model/nose", Sphere(0.12 * L),
                          Rgba(0.85, 0.15, 0.1, 1.0))
        meshcat.SetTransform(f"{path}/model/nose", RigidTransform([0.4 * L, 0, 0]))

    def set_scale(self, scale: float) -> None:
        """Draws the drone `scale` times its size (to be seen in a large
        scene; its pose is unchanged). Build time."""
        self._meshcat.SetProperty(f"{self.path}/model", "scale",
                                  [float(scale)] * 3)

    def _publish(self, context):
        x = self._state.Eval(context)
        if np.all(np.isfinite(x[:6])):
            self._meshcat.SetTransform(self.path, RigidTransform(
                RollPitchYaw(x[ROLL], x[PITCH], x[YAW]), x[POSITION]))
