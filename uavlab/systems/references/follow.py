"""A reference that follows another vehicle: leader-follower formation.

The follower's reference is the leader's position plus an offset, the
offset given in the world frame or in the leader's heading frame (rotated
by its yaw psi, (1.5) restricted to the yaw):

    p_ref = p_L + R_z(psi_L) d      (``frame = "heading"``)
    p_ref = p_L + d                 (``frame = "world"``)
    v_ref = v_L (+ psi_dot_L e_z x R_z(psi_L) d),   a_ref = 0

so the follower's PD (5.13)-(5.15) sees the leader's velocity as feed-
forward. The leader's state may be its true state (motion capture) or an
estimate (the relative-position chain of ch. 5 in formation flight, 7.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems.state import POSITION, VELOCITY, YAW, YAW_RATE
from uavlab.systems.validation import require


@dataclass(frozen=True)
class FollowParams:
    """Where the follower keeps itself relative to the leader."""

    offset: tuple[float, float, float] = (-1.5, 0.0, 0.0)  # [m]
    frame: Literal["world", "heading"] = "heading"

    def __post_init__(self):
        require(len(self.offset) == 3 and all(
            math.isfinite(v) for v in self.offset), "offset",
            "must be 3 finite numbers [m]")


def follow_reference(leader_state, params: FollowParams) -> np.ndarray:
    """The 9-vector reference (p, v, a) of the follower."""
    x = np.asarray(leader_state, dtype=float)
    d = np.asarray(params.offset, dtype=float)
    v = x[VELOCITY].copy()
    if params.frame == "heading":
        c, s = math.cos(x[YAW]), math.sin(x[YAW])
        d = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
        v += x[YAW_RATE] * np.array([-d[1], d[0], 0.0])  # psi_dot e_z x d
    return np.concatenate((x[POSITION] + d, v, np.zeros(3)))


class FollowReference(LeafSystem):
    """Input ``leader_state`` (12), output ``reference`` (9): p, v, a."""

    def __init__(self, params: FollowParams = FollowParams()):
        super().__init__()
        self.params = params
        self._leader = self.DeclareVectorInputPort("leader_state", 12)
        self.DeclareVectorOutputPort(
            "reference", 9, lambda c, o: o.SetFromVector(follow_reference(
                self._leader.Eval(c), self.params)))
