"""Hold: a fixed position set-point (zero velocity and acceleration)."""

from __future__ import annotations


class Hold:
    """Constant reference at ``position`` (x, y, z) [m]."""

    def __init__(self, position=(0.0, 0.0, 1.0)):
        self.position = tuple(float(v) for v in position)
        if len(self.position) != 3:
            raise ValueError("Hold.position must have 3 values")

    def evaluate(self, t: float):
        return self.position, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
