"""Penalty contact between the drone's hull and a frontal wall.

The thesis's teleoperation experiment (4.5.2) flies the AR.Drone toward a
wall; without the force feedback (4.27) it crashes into it. The wall is a
`uavlab.systems.sensors.wall_distance.FrontalWall` (face at x = ``face_x``, facing
-x). A spring-damper pushes back a hull (a sphere of ``hull_radius`` about
the body's centre) that reaches the face:

    F_x = min(0, -k (r - (x_f - x)) - c max(v_x, 0))   when r > x_f - x,

0 otherwise: the damping acts on the approach velocity only, so the wall
never pulls. `wall_contact_force` is the math; `WallContact` the
LeafSystem for a plant's ``external_force`` input.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.sensors.wall_distance import FrontalWall
from uavlab.systems.validation import require_nonnegative


@dataclass(frozen=True)
class WallContactParams:
    """Penalty contact between the drone's hull and the wall's face."""

    hull_radius: float = 0.265  # indoor hull, 53 cm long (ch. 2.2.1) [m]
    stiffness: float = 200.0  # k [N/m]
    damping: float = 4.0  # c, on the approach velocity only [N s/m]

    def __post_init__(self):
        require_nonnegative(self, ("hull_radius", "stiffness", "damping"),
                            finite=True)


def wall_contact_force(x: float, vx: float, wall: FrontalWall,
                       params: WallContactParams) -> float:
    """World-x force of the wall on the drone [N] (<= 0, pushes it back)
    for the body's x [m] and x velocity [m/s]."""
    penetration = params.hull_radius - (wall.face_x - x)
    if penetration <= 0.0:
        return 0.0
    f = -params.stiffness * penetration - params.damping * max(vx, 0.0)
    return min(f, 0.0)


class WallContact(LeafSystem):
    """The wall pushing back on a drone whose hull reaches its face.

    .. pydrake_system::
        name: WallContact
        input_ports:
        - state
        output_ports:
        - force

    Input ``state`` (12, plant order: x is entry 0, v_x entry 6); output
    ``force`` (3, world frame [N]) for the plant's ``external_force``.
    """

    def __init__(self, wall: FrontalWall = FrontalWall(),
                 params: WallContactParams = WallContactParams()):
        super().__init__()
        self.wall, self.params = wall, params
        self._state = self.DeclareVectorInputPort("state", 12)
        self.DeclareVectorOutputPort("force", 3, self._calc)

    def _calc(self, context, output: BasicVector):
        s = self._state.Eval(context)
        output.SetFromVector(
            [wall_contact_force(s[0], s[6], self.wall, self.params),
             0.0, 0.0])
