"""Luenberger observer of the altitude speed, (5.18)-(5.21).

The discrete kinematic model of the altitude (5.18)-(5.19),
``[z_k; zd_k] = A [z_{k-1}; zd_{k-1}] + [0; zdd_k dt]`` with
``A = [[1, dt], [0, 1]]`` and output ``gamma = [1 0] x``, gives the observer
(5.20)-(5.21)::

    xhat_k = A xhat_{k-1} + L (gamma - gammahat) + [0; zdd_k dt],
    gammahat = [1 0] xhat_{k-1}

whose error obeys e_k = (A - L C) e_{k-1}, ``A - L C = [[1 - L1, dt],
[-L2, 1]]``: the gains (L1, L2) must put both eigenvalues inside the unit
circle (checked by :class:`LuenbergerParams`). :func:`gains_from_poles`
places them: ``trace = 2 - L1 = p1 + p2``, ``det = 1 - L1 + L2 dt = p1 p2``.

``zdd`` is the vertical acceleration (from the IMU when it is connected,
zero otherwise, which makes (5.20) a constant-velocity observer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import ConfigError


def gains_from_poles(poles, dt: float) -> tuple[float, float]:
    """(L1, L2) that place the eigenvalues of A - L C at ``poles`` (two
    real numbers, or a complex-conjugate pair) for the sample period dt."""
    p1, p2 = complex(poles[0]), complex(poles[1])
    L1 = 2.0 - (p1 + p2).real
    L2 = ((p1 * p2).real - 1.0 + L1) / dt
    return L1, L2


def error_matrix(L1: float, L2: float, dt: float) -> np.ndarray:
    """A - L C of (5.20): the matrix whose eigenvalues must lie inside the
    unit circle."""
    return np.array([[1.0 - L1, dt], [-L2, 1.0]])


def _default_gains(dt: float = 0.005, bandwidth: float = 10.0):
    p = math.exp(-bandwidth * dt)
    return gains_from_poles((p, p), dt)


_L1, _L2 = _default_gains()


@dataclass(frozen=True)
class LuenbergerParams:
    """period: dt of (5.20), the altimeter's sample period [s] (the AR.Drone
    navdata come at 200 Hz, ch. 2.2.2). L1, L2: the gains of (5.20);
    defaults put a double pole at exp(-10 rad/s * dt) = 0.951: the error
    dies in ~0.3 s while the 1 cm ultrasonic noise gives a ~4 cm/s
    speed noise (tests/systems/estimators/test_luenberger.py measures both)."""

    period: float = 0.005
    L1: float = _L1
    L2: float = _L2

    def __post_init__(self):
        if not self.period > 0:
            raise ConfigError("period", "must be > 0 [s]")
        radius = max(abs(np.linalg.eigvals(
            error_matrix(self.L1, self.L2, self.period))))
        if not radius < 1.0:
            raise ConfigError(
                "L1", f"gains L1={self.L1}, L2={self.L2} give "
                f"|eig(A - L C)| = {radius:.4f}; must be < 1 (5.20)")

    @classmethod
    def from_bandwidth(cls, period: float, bandwidth: float):
        """Double pole at exp(-bandwidth * period), bandwidth [rad/s]."""
        L1, L2 = _default_gains(period, bandwidth)
        return cls(period=period, L1=L1, L2=L2)


def observer_step(z_hat: float, zd_hat: float, gamma: float, zdd: float,
                  params: LuenbergerParams) -> tuple[float, float]:
    """One step of (5.20)-(5.21) in plain floats. A NaN measurement gamma
    skips the correction (pure prediction)."""
    dt = params.period
    innovation = gamma - z_hat  # gamma - gammahat, (5.21)
    if not math.isfinite(innovation):
        innovation = 0.0
    return (z_hat + dt * zd_hat + params.L1 * innovation,
            zd_hat + params.L2 * innovation + zdd * dt)


class AltitudeObserver(LeafSystem):
    """The Luenberger altitude-speed observer (5.20) as a discrete system.

    .. pydrake_system::
        name: AltitudeObserver
        input_ports:
        - altitude
        - vertical_acceleration (optional)
        output_ports:
        - estimated_state
        - altitude_rate

    ``altitude`` (1): the measured z_m [m] (ultrasonic altimeter);
    ``vertical_acceleration`` (1, optional, zero if unconnected) [m/s^2];
    ``estimated_state`` (2): [zhat, zdhat]; ``altitude_rate`` (1): zdhat.
    """

    def __init__(self, params: LuenbergerParams = LuenbergerParams(), *,
                 initial_altitude: float = 0.0, offset: float = 0.0):
        super().__init__()
        self._params = params
        self._altitude = self.DeclareVectorInputPort("altitude", 1)
        self._accel = self.DeclareVectorInputPort("vertical_acceleration", 1)
        self._state = self.DeclareDiscreteState([initial_altitude, 0.0])
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, offset,
                                                self._update)
        self.DeclareStateOutputPort("estimated_state", self._state)
        self.DeclareVectorOutputPort(
            "altitude_rate", 1, self._calc_rate,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value()
        zdd = (float(self._accel.Eval(context)[0])
               if self._accel.HasValue(context) else 0.0)
        gamma = float(self._altitude.Eval(context)[0])
        z, zd = observer_step(float(s[0]), float(s[1]), gamma, zdd,
                              self._params)
        discrete_state.get_mutable_vector(self._state).SetFromVector([z, zd])

    def _calc_rate(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state)
                          .get_value()[1])
