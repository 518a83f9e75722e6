"""Kalman face tracker on the image, (5.1)-(5.3).

The face circle ``chi = [x_im, y_im, d]`` [px] (centre and diameter) moves
with the constant-velocity model (5.1)::

    [chi_k; V_k] = [[I, Ts I], [0, I]] [chi_{k-1}; V_{k-1}] + [0; a_{k-1}]

with the white "acceleration" a (its standard deviation per axis is the
tuning knob of how fast the circle can move). The measurement ``zeta`` of the
Kalman update is chosen by (5.2):

* ``N_faces > 0``: the detection chi_min closest to the current estimate in
  the image plane, (5.3) (``(x - x_i)^2 + (y - y_i)^2``);
* no face and ``I_lost <= n``: the last estimate chi_{k-1} (a missed
  detection: keep moving as before, no sharp jump in the loop);
* no face and ``I_lost > n``: chi_init (the face left the image: the value
  that commands no motion, the image centre at the set-point size).

The filter is written as pure functions (:func:`kf_predict`,
:func:`kf_update`, :func:`select_measurement`, :func:`tracker_step`) on plain
numpy arrays, wrapped by :class:`FaceTracker`, a discrete LeafSystem updated
at the detection rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.estimators.kalman_update import joseph_update
from uavlab.systems.validation import ConfigError

# Which case of (5.2) produced the measurement (logged as tracker/case).
CASE_DETECTION = 0
CASE_HOLD = 1
CASE_INIT = 2


@dataclass(frozen=True)
class FaceTrackerParams:
    """Tuning of the face tracker.

    period: Ts of (5.1), the detection/tracking period [s]. The thesis
        published tracked faces at 6 Hz; 1/15 s is this project's default
        (see ``uavlab/systems/vision/face_detection.py`` for the measured cost).
    acceleration_std: std of a in (5.1) for (x_im, y_im, d) [px/s^2]. A
        face crossing the image at walking speed, 2 m away, moves about 90
        px/s and turns within ~0.5 s: ~200 px/s^2; d changes ~4x slower.
    measurement_std: std of a detection's (x_im, y_im, d) [px]; Haar boxes
        on the rendered astronaut jitter by 1-2 px at 2 m.
    lost_trigger: n of (5.2): frames without a face before falling back to
        chi_init (at 15 Hz, 8 frames ~ 0.5 s).
    chi_init: chi_init of (5.2) [px]; the image centre and the face
        diameter at the 2 m set-point for f = 354.6 px, d_f = 0.16 m.
    gate: detections farther than ``gate`` tracked diameters from the
        predicted centre are not taken as the tracked face (0 disables the
        gate; (5.3) alone takes the closest whatever its distance). At 15 Hz
        a walking face moves < 10 px a pass, so one diameter (>= 19 px) keeps
        it while rejecting a face next to it: with 1.5 diameters the tracker
        jumped to a poster overlapping the walker's face in the image.
    size_gate: and detections whose diameter differs from the estimate's
        by more than this factor (either way) are not the tracked face
        either (0 disables it). Without it, a full-frame detector with many
        false positives fed the filter diameters from 20 to 150 px, and the
        estimated d went negative.
    min_diameter: the estimate's diameter is kept above this [px].
    """

    period: float = 1.0 / 15.0
    acceleration_std: tuple[float, float, float] = (200.0, 200.0, 50.0)
    measurement_std: tuple[float, float, float] = (2.0, 2.0, 2.0)
    lost_trigger: int = 8
    chi_init: tuple[float, float, float] = (319.5, 179.5, 28.37)
    initial_velocity_std: float = 50.0
    gate: float = 1.0
    size_gate: float = 1.4
    min_diameter: float = 5.0

    def __post_init__(self):
        if not self.period > 0:
            raise ConfigError("period", "must be > 0 [s]")
        if len(self.acceleration_std) != 3 or len(self.measurement_std) != 3:
            raise ConfigError("acceleration_std", "acceleration_std and "
                              "measurement_std need 3 values (x, y, d)")
        if min(self.acceleration_std) <= 0 or min(self.measurement_std) <= 0:
            raise ConfigError("measurement_std", "noise std must be > 0")
        if self.lost_trigger < 0:
            raise ConfigError("lost_trigger", "must be >= 0")
        if self.gate < 0:
            raise ConfigError("gate", "must be >= 0")
        if self.size_gate != 0 and not self.size_gate > 1:
            raise ConfigError("size_gate", "must be 0 (off) or > 1")
        if not self.min_diameter > 0:
            raise ConfigError("min_diameter", "must be > 0 [px]")


def model_matrices(params: FaceTrackerParams):
    """(F, Q, H, R) of (5.1) for the state [chi (3), V (3)]. Q is the
    discrete white-acceleration covariance G G^T sigma^2, G = [Ts^2/2; Ts]."""
    T = params.period
    F = np.eye(6)
    F[0:3, 3:6] = T * np.eye(3)
    q = np.asarray(params.acceleration_std, dtype=float) ** 2
    Q = np.zeros((6, 6))
    for i in range(3):
        Q[i, i] = 0.25 * T**4 * q[i]
        Q[i, i + 3] = Q[i + 3, i] = 0.5 * T**3 * q[i]
        Q[i + 3, i + 3] = T**2 * q[i]
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    R = np.diag(np.asarray(params.measurement_std, dtype=float) ** 2)
    return F, Q, H, R


def kf_predict(x, P, F, Q):
    """Time update of (5.1): (F x, F P F^T + Q)."""
    return F @ x, F @ P @ F.T + Q


def kf_update(x, P, z, H, R):
    """Measurement update with zeta = z: returns (x+, P+) (the one Joseph
    form, `uavlab.systems.estimators.kalman_update.joseph_update`)."""
    x_new, P_new, _ = joseph_update(x, P, z - H @ x, H, R)
    return x_new, P_new


def closest_detection(estimate_xy, detections) -> int:
    """Index of chi_min of (5.3): the detection nearest (x, y) in pixels."""
    dx = detections[:, 0] - estimate_xy[0]
    dy = detections[:, 1] - estimate_xy[1]
    return int(np.argmin(dx * dx + dy * dy))


def select_measurement(chi_prev, detections, lost, params: FaceTrackerParams):
    """The measurement zeta of (5.2).

    Returns ``(zeta, lost, case)``: the measurement (3,), the updated count
    I_lost of frames since the last valid detection and which case of (5.2)
    applied (CASE_DETECTION, CASE_HOLD, CASE_INIT). Detections outside the
    gates (farther than ``gate`` x the tracked diameter from chi_prev, or
    of a diameter off by more than ``size_gate``) are not candidates; of
    the others, the closest in (x, y) is chi_min (5.3).
    """
    if len(detections) and params.size_gate > 0:
        d = max(chi_prev[2], params.min_diameter)
        keep = ((detections[:, 2] < d * params.size_gate)
                & (detections[:, 2] > d / params.size_gate))
        detections = detections[keep]
    if len(detections):
        i = closest_detection(chi_prev, detections)
        chi = detections[i]
        if params.gate > 0:
            r = params.gate * max(chi_prev[2], 1.0)
            if ((chi[0] - chi_prev[0]) ** 2 + (chi[1] - chi_prev[1]) ** 2
                    > r * r):
                chi = None
        if chi is not None:
            return np.asarray(chi, dtype=float), 0, CASE_DETECTION
    lost = lost + 1
    if lost <= params.lost_trigger:
        return np.asarray(chi_prev, dtype=float), lost, CASE_HOLD
    return np.asarray(params.chi_init, dtype=float), lost, CASE_INIT


def initial_covariance(params: FaceTrackerParams) -> np.ndarray:
    r = np.asarray(params.measurement_std, dtype=float) ** 2
    return np.diag(np.concatenate([r, np.full(3, params.initial_velocity_std
                                              ** 2)]))


def tracker_step(x, P, lost, acquired, detections, params, matrices, *,
                 with_measurement: bool = False):
    """One tracking step: predict (5.1), choose zeta (5.2)-(5.3), update.

    ``acquired`` is False until the first detection; then the state is
    initialised on it (velocity 0). Before that, and when the target is
    lost for good, the estimate is pulled towards chi_init. Returns
    ``(x, P, lost, acquired, case)``, plus the measurement zeta used if
    ``with_measurement``.
    """
    out = _tracker_step(x, P, lost, acquired, detections, params, matrices)
    return out if with_measurement else out[:5]


def _tracker_step(x, P, lost, acquired, detections, params, matrices):
    F, Q, H, R = matrices
    detections = np.asarray(detections, dtype=float).reshape(-1, 3)
    if not acquired:
        if len(detections):
            # (Re)acquire on the detection nearest the estimate, which sits
            # at chi_init (the image centre) while no face is tracked.
            i = closest_detection(x[0:3], detections)
            x = np.concatenate([detections[i], np.zeros(3)])
            return (x, initial_covariance(params), 0, True, CASE_DETECTION,
                    detections[i].copy())
        x, P = kf_predict(x, P, F, Q)
        zeta = np.asarray(params.chi_init, float)
        x, P = kf_update(x, P, zeta, H, R)
        x[3:6] = 0.0
        return x, P, lost + 1, False, CASE_INIT, zeta
    x, P = kf_predict(x, P, F, Q)
    zeta, lost, case = select_measurement(x[0:3], detections, lost, params)
    if case == CASE_HOLD:
        # (5.2) second case: zeta = chi_{k-1}, the last estimate, i.e. the
        # prediction itself: a zero innovation that keeps the motion going.
        zeta = x[0:3].copy()
    x, P = kf_update(x, P, zeta, H, R)
    if x[2] < params.min_diameter:  # a circle has a positive diameter
        x[2], x[5] = params.min_diameter, 0.0
    if case == CASE_INIT:
        # Lost for good: stop extrapolating, wait for a face anywhere.
        x[3:6] = 0.0
        acquired = False
    return x, P, lost, acquired, case, zeta


class FaceTracker(LeafSystem):
    """The Kalman face tracker (5.1)-(5.3) at the detection rate.

    .. pydrake_system::
        name: FaceTracker
        input_ports:
        - detections
        output_ports:
        - face_circle
        - tracker_state
        - predicted_circle
        - status
        - measurement

    ``detections``: abstract, an (N, 3) float array of circles
    ``(x_im, y_im, d)`` [px] (``FaceDetection``'s output). ``face_circle``
    (3): the tracked chi; ``tracker_state`` (6): [chi, V];
    ``predicted_circle`` (4): [chi predicted one period ahead, acquired],
    the region of interest for the next detection pass;
    ``status`` (3): [acquired (0/1), I_lost, case of (5.2)];
    ``measurement`` (3): the zeta of (5.2) used by the last update.

    Discrete state (one vector): x (6), P (36), I_lost, acquired, case,
    zeta (3).
    Rows with a NaN are dropped before (5.3): they can never become zeta.
    """

    def __init__(self, params: FaceTrackerParams = FaceTrackerParams(), *,
                 offset: float = 0.0):
        super().__init__()
        self._params = params
        self._matrices = model_matrices(params)
        self._detections = self.DeclareAbstractInputPort(
            "detections", AbstractValue.Make(np.zeros((0, 3))))
        x0 = np.concatenate([params.chi_init, np.zeros(3)])
        s0 = np.concatenate([x0, initial_covariance(params).ravel(),
                             [0.0, 0.0, float(CASE_INIT)], params.chi_init])
        self._state = self.DeclareDiscreteState(s0)
        self.DeclarePeriodicDiscreteUpdateEvent(params.period, offset,
                                                self._update)
        self.DeclareVectorOutputPort(
            "face_circle", 3, self._calc_circle,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "tracker_state", 6, self._calc_state,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "measurement", 3, self._calc_measurement,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "predicted_circle", 4, self._calc_predicted,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclareVectorOutputPort(
            "status", 3, self._calc_status,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._state).get_value()
        detections = np.asarray(self._detections.Eval(context), dtype=float)
        detections = detections.reshape(-1, 3)
        detections = detections[np.all(np.isfinite(detections), axis=1)]
        x, P, lost, acquired, case, zeta = tracker_step(
            s[0:6], s[6:42].reshape(6, 6), int(s[42]), bool(s[43]),
            detections, self._params, self._matrices, with_measurement=True)
        out = discrete_state.get_mutable_vector(self._state)
        out.SetFromVector(np.concatenate(
            [x, P.ravel(), [float(lost), float(acquired), float(case)],
             zeta]))

    def _calc_circle(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state)
                             .get_value()[0:3])

    def _calc_state(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state)
                             .get_value()[0:6])

    def _calc_measurement(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state)
                             .get_value()[45:48])

    def _calc_predicted(self, context, output: BasicVector):
        s = context.get_discrete_state(self._state).get_value()
        T = self._params.period
        output.SetFromVector([s[0] + T * s[3], s[1] + T * s[4],
                              s[2] + T * s[5], s[43]])

    def _calc_status(self, context, output: BasicVector):
        s = context.get_discrete_state(self._state).get_value()
        output.SetFromVector([s[43], s[42], s[44]])
