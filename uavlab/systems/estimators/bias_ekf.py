"""EKF with the GPS error as slowly varying bias states (thesis, 3.3.1).

The thesis closes chapter 3 proposing to expand "the state vector with slow
moving biases to compensate the GPS error in a loosely coupled scheme". Here
chi = [xi, xi_dot, Phi, Phi_dot, b] (15): b a first-order Gauss-Markov GPS
bias with the receiver's declared slow-error std and correlation time; the
GPS measures xi + b + v with v the receiver's white part only. Real fixes
only (no (3.15) pseudo-fix): between fixes the model already dead-reckons.

Why it can beat the white-noise EKF: a slowly drifting GPS error that a
white model must average (and so follows) is explained by b, while the
position is carried by the optic-flow velocity; the known take-off point
anchors xi, the first fixes then fix b.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector

from uavlab.systems.estimators.ekf import ExtendedKalmanFilter
from uavlab.systems.estimators.fusion_model import (
    BIAS,
    FusionModel,
    MeasurementNoise,
)
from uavlab.systems.estimators.fusion_system import FusionParams
from uavlab.systems.sensors.gps import GpsNoise
from uavlab.systems.sensors.noise import gauss_markov_coefficients
from uavlab.systems.validation import require


@dataclass(frozen=True)
class BiasEkfParams:
    """The bias EKF's own process noise (per sqrt(s) of white noise on the
    rows of (3.13)); None takes FusionParams' (the thesis EKF's). Tuned on
    gps-fusion seeds 0-9 at 300 s with ``bench/consistency_tuning.py``
    (the held-out seeds 100-119 were not looked at).

    position_noise_std: on the position rows [m/sqrt(s)]. xi+ = xi + Ts
        xi_dot is exact, so this stands only for what the GPS-bias model
        misses (the receiver's drift is second order and bounded, with
        multipath jumps, not the first-order Gauss-Markov b); the optic
        flow's own white noise, integrated, already makes P grow at
        ~0.014 m/sqrt(s). With the EKF's 0.02 the bias EKF's position NEES
        was ~0.9 (under-confident) on seeds 0-2.
    accel_noise_std: on the horizontal velocity rows [m/s^2/sqrt(Hz)]:
        the wind w/m that (3.13) leaves out (turbulence 0.3 N, tau 2 s:
        ~0.3 m/s^2/sqrt(Hz) below 0.1 Hz, less above, where the 60 Hz
        flow corrects the velocity). The EKF's 0.5 made the velocity NEES
        ~1.6 (under-confident); 0.15 brings it to ~3.5.
    vertical_accel_noise_std: on the vertical velocity row (None: as
        ``accel_noise_std``): the wind's vertical part is 0.3 of the
        horizontal and the thrust is known, so 0.04 (the EKF's 0.5 gave a
        vertical-velocity NEES of 0.2 per axis).
    angular_accel_noise_std: on the Euler-rate rows [rad/s^2/sqrt(Hz)]:
        what Gamma_bar = tau/J (3.14) misses (None: FusionParams').
    """

    position_noise_std: float | None = 0.005
    accel_noise_std: float | None = 0.15
    vertical_accel_noise_std: float | None = 0.04
    angular_accel_noise_std: float | None = None

    def __post_init__(self):
        for name in ("position_noise_std", "accel_noise_std",
                     "vertical_accel_noise_std", "angular_accel_noise_std"):
            v = getattr(self, name)
            require(v is None or v >= 0, name, "must be >= 0 (or null)")

    def fusion(self, params: FusionParams) -> FusionParams:
        """``params`` with this filter's overrides."""
        over = {k: v for k, v in dataclasses.asdict(self).items()
                if v is not None and k != "vertical_accel_noise_std"}
        return dataclasses.replace(params, **over)

    def process_noise(self, params: FusionParams) -> np.ndarray:
        """Q diagonal (12) of the kinematic states per step, thesis order
        (3.11): ``params`` with this filter's overrides."""
        q = self.fusion(params).process_noise_std() ** 2
        if self.vertical_accel_noise_std is not None:
            q[5] = self.vertical_accel_noise_std ** 2 * params.period
        return q


def bias_model(mass, gravity, inertia, dt, gps: GpsNoise) -> FusionModel:
    """The 15-state fusion model with the GPS's declared bias time."""
    return FusionModel(mass, gravity, inertia, dt,
                       bias_tau_s=gps.bias_tau_s)


class BiasExtendedKalmanFilter(ExtendedKalmanFilter):
    """EKF on the 15-state with GPS bias; extra output ``gps_bias`` (3).

    ``noise.gps`` must be the receiver's white std (``GpsNoise.white_std``).
    """

    def __init__(self, *, model: FusionModel, noise: MeasurementNoise,
                 gps: GpsNoise, params: FusionParams = FusionParams(),
                 bias_params: BiasEkfParams = BiasEkfParams(),
                 initial_state):
        if not model.has_bias:
            raise ValueError("BiasExtendedKalmanFilter needs a model with "
                             "bias states (bias_tau_s)")
        self.gps = gps
        # real fixes only: the bias model itself carries the position
        self.bias_params = bias_params
        params = dataclasses.replace(bias_params.fusion(params),
                                     gps_between_fixes="skip")
        super().__init__(model=model, noise=noise, params=params,
                         initial_state=initial_state)
        self.DeclareVectorOutputPort("gps_bias", 3, self._calc_bias)

    def _q_diag(self, model, params):
        _, s = gauss_markov_coefficients(params.period, self.gps.bias_tau_s,
                                         1.0)
        q_bias = (s * np.array(self.gps.bias_std)) ** 2
        return np.concatenate([self.bias_params.process_noise(params),
                               q_bias])

    def _initial_filter(self):
        chi0 = np.concatenate([self.chi0, np.zeros(3)])
        std = np.concatenate([self.params.initial_std(),
                              np.array(self.gps.bias_std)])
        return chi0, np.diag(std**2)

    def _calc_bias(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._chi).value()[
            BIAS])
