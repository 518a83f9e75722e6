"""The 12-state layouts and the 9-vector reference, named once.

Two orders of the same twelve numbers are in use:

- **plant order** (every ``state`` port, the estimator contract
  `uavlab.systems.estimators.contract`, `pydrake.examples.QuadrotorPlant`, the
  logs' ``truth/*`` and ``<estimator>/*``):

      x = [p (x y z), Phi (phi theta psi), p_dot, Phi_dot]

  world position, roll-pitch-yaw with R = Rz(psi) Ry(theta) Rx(phi) (1.5),
  their time derivatives (the plant's Euler rates (1.6); the logs call them
  ``angular_velocity`` for the truth, ``euler_rates`` for an estimate);

- **thesis order** (3.11), the fusion filters' internal state:

      chi = [xi, xi_dot, Phi, Phi_dot]

  (`PLANT_FROM_THESIS` / `THESIS_FROM_PLANT` convert; the permutation is
  its own inverse).

A reference (`uavlab.systems.references`) is the 9-vector
``[p_d, p_d_dot, p_d_ddot]``. Index with these names, never with raw
numbers: ``x[YAW]``, ``x[VELOCITY] - ref[REF_VELOCITY]``. Every name is an
int or a slice, so indexing by name is the same arithmetic as by number.
"""

from __future__ import annotations

import numpy as np

SIZE = 12

# --- plant order ------------------------------------------------------------
POSITION = slice(0, 3)
RPY = slice(3, 6)
VELOCITY = slice(6, 9)
RPY_RATES = slice(9, 12)
X, Y, Z = 0, 1, 2
ROLL, PITCH, YAW = 3, 4, 5
VX, VY, VZ = 6, 7, 8
ROLL_RATE, PITCH_RATE, YAW_RATE = 9, 10, 11

# --- thesis order (3.11) ----------------------------------------------------
THESIS_POSITION = slice(0, 3)  # xi
THESIS_VELOCITY = slice(3, 6)  # xi_dot
THESIS_ANGLES = slice(6, 9)  # Phi
THESIS_RATES = slice(9, 12)  # Phi_dot

PLANT_FROM_THESIS = np.r_[0:3, 6:9, 3:6, 9:12]
THESIS_FROM_PLANT = np.r_[0:3, 6:9, 3:6, 9:12]  # its own inverse


def to_plant_order(chi: np.ndarray) -> np.ndarray:
    """The 12-state in the plant's order from the thesis's (3.11) order."""
    return chi[PLANT_FROM_THESIS]


def to_thesis_order(x: np.ndarray) -> np.ndarray:
    """The 12-state in the thesis's (3.11) order from the plant's order."""
    return x[THESIS_FROM_PLANT]


# --- the reference 9-vector -------------------------------------------------
REF_POSITION = slice(0, 3)
REF_VELOCITY = slice(3, 6)
REF_ACCELERATION = slice(6, 9)
REF_X, REF_Y, REF_Z = 0, 1, 2
REF_VX, REF_VY, REF_VZ = 3, 4, 5
REF_AX, REF_AY, REF_AZ = 6, 7, 8
REF_SIZE = 9
