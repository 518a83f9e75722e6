"""The state an embedded attitude/altitude loop sees, from sensors only.

The outdoor platform's DSP stabilises the attitude on its IMU and regulates
the altitude on its altitude estimate (ch. 2.1.1); it never sees the true
state. `OnboardState` assembles that view in the plant's 12-state order:

    [p (estimate), rpy (IMU), v (estimate), Euler rates (IMU)]

position and velocity from a fusion estimator's ``estimated_state`` (which
holds the ultrasonic/barometer altitude), attitude and its rates from the
IMU at its own 200 Hz, so the fast loop is not slowed to the filter's rate.
An IMU sample that is not finite falls back to the estimate's attitude.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems.state import RPY, RPY_RATES


def onboard_state(estimate, imu_rpy, imu_euler_rates) -> np.ndarray:
    """The 12-state of the module docstring."""
    x = np.array(estimate, dtype=float)
    rpy = np.asarray(imu_rpy, dtype=float)
    rates = np.asarray(imu_euler_rates, dtype=float)
    if np.isfinite(rpy).all():
        x[RPY] = rpy
    if np.isfinite(rates).all():
        x[RPY_RATES] = rates
    return x


class OnboardState(LeafSystem):
    """Inputs ``estimated_state`` (12), ``imu_rpy`` (3), ``imu_euler_rates``
    (3); output ``state`` (12) for a controller's ``state`` input."""

    def __init__(self):
        super().__init__()
        self._est = self.DeclareVectorInputPort("estimated_state", 12)
        self._rpy = self.DeclareVectorInputPort("imu_rpy", 3)
        self._rates = self.DeclareVectorInputPort("imu_euler_rates", 3)
        self.DeclareVectorOutputPort("state", 12, self._calc)

    def _calc(self, context, output):
        # `onboard_state` in place on the output (150 Hz: no allocation)
        x = output.get_mutable_value()
        x[:] = self._est.Eval(context)
        rpy = self._rpy.Eval(context)
        if math.isfinite(rpy[0] + rpy[1] + rpy[2]):
            x[RPY] = rpy
        rates = self._rates.Eval(context)
        if math.isfinite(rates[0] + rates[1] + rates[2]):
            x[RPY_RATES] = rates
