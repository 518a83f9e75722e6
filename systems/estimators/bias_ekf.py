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

import numpy as np
from pydrake.systems.framework import BasicVector

from systems.estimators.ekf import ExtendedKalmanFilter, ekf_process_noise
from systems.estimators.fusion_model import (
    BIAS,
    FusionModel,
    MeasurementNoise,
)
from systems.estimators.fusion_system import FusionParams
from systems.sensors.gps import GpsNoise
from systems.sensors.noise import gauss_markov_coefficients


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
                 initial_state):
        if not model.has_bias:
            raise ValueError("BiasExtendedKalmanFilter needs a model with "
                             "bias states (bias_tau_s)")
        self.gps = gps
        # real fixes only: the bias model itself carries the position
        params = dataclasses.replace(params, gps_between_fixes="skip")
        super().__init__(model=model, noise=noise, params=params,
                         initial_state=initial_state)
        self.DeclareVectorOutputPort("gps_bias", 3, self._calc_bias)

    def _q_diag(self, model, params):
        _, s = gauss_markov_coefficients(params.period, self.gps.bias_tau_s,
                                         1.0)
        q_bias = (s * np.array(self.gps.bias_std)) ** 2
        return np.concatenate([ekf_process_noise(params), q_bias])

    def _initial_filter(self):
        chi0 = np.concatenate([self.chi0, np.zeros(3)])
        std = np.concatenate([self.params.initial_std(),
                              np.array(self.gps.bias_std)])
        return chi0, np.diag(std**2)

    def _calc_bias(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._chi).value()[
            BIAS])
