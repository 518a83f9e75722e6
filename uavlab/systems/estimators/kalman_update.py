"""One Kalman measurement update, for every filter of the project.

The fusion EKF (3.8)-(3.10) (`uavlab.systems.estimators.fusion_model.ekf_update`,
the reference of its C tick in ``ekf_kernel.c``), the face tracker's Kalman
filter (5.1) (`uavlab.systems.estimators.kalman.kf_update`) call `joseph_update`
(the visual EKF, `uavlab.systems.estimators.visual_ekf`, keeps its own gain
arithmetic, an explicit inverse of S, so the SLAM chain's logs stay
bit-identical: the Cholesky solve moved collision-free's metrics; it
moves here with a re-measure of them):

    S  = H P H^T + R                                    innovation covariance
    K  = P H^T S^-1                                     gain (3.9)
    x+ = x + K y                                        (3.8), y = z - h(x)
    P+ = (I - K H) P (I - K H)^T + K R K^T              (3.10), Joseph form

The Joseph form keeps P+ symmetric positive semi-definite for any gain
(the short form (I - K H) P does not once K carries round-off); P+ is
symmetrised against the round-off of the products. S is symmetric positive
definite whenever R is, so K comes from a Cholesky solve of S (LAPACK
``dposv``), never from an explicit inverse; an S that is not numerically
positive definite (R ~ 0 and a rank-deficient H P H^T) falls back to a
least-squares solve, so the update stays finite.
"""

from __future__ import annotations

import numpy as np

_dposv = None


def _lapack_dposv():
    """scipy's ``dposv``, imported on first use (a run without a Kalman
    filter does not pay scipy.linalg's import, ~0.25 s)."""
    global _dposv
    if _dposv is None:
        from scipy.linalg.lapack import dposv

        _dposv = dposv
    return _dposv


def solve_spd(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """S^-1 B for a symmetric positive definite S (Cholesky, ``dposv``);
    least squares when S is not numerically positive definite."""
    _, X, info = _lapack_dposv()(S, B)
    if info != 0:
        X = np.linalg.lstsq(S, B, rcond=None)[0]
    return X


def joseph_update(x: np.ndarray, P: np.ndarray, y: np.ndarray,
                  H: np.ndarray, R: np.ndarray):
    """The update above; returns ``(x+, P+, S)``.

    ``x`` (n), ``P`` (n x n), ``y`` (m) the innovation z - h(x) (angles
    already wrapped by the caller), ``H`` (m x n), ``R`` the measurement
    covariance: (m x m), or its diagonal (m,) for independent noises (then
    K R K^T is formed as (K * R) K^T). Inputs are not modified.
    """
    R = np.asarray(R, dtype=float)
    PHt = P @ H.T
    S = H @ PHt
    if R.ndim == 1:
        S.flat[::len(R) + 1] += R
    else:
        S += R
    K = solve_spd(S, PHt.T).T
    x_new = x + K @ y
    IKH = -(K @ H)
    IKH.flat[::P.shape[0] + 1] += 1.0
    KRKt = (K * R) @ K.T if R.ndim == 1 else K @ R @ K.T
    P_new = IKH @ P @ IKH.T + KRKt
    P_new += P_new.T
    P_new *= 0.5
    return x_new, P_new, S


def textbook_update(x, P, y, H, R):
    """The same update written as the textbook does (explicit inverse, no
    symmetrisation): the tests' reference for `joseph_update`."""
    R = np.diag(R) if np.ndim(R) == 1 else np.asarray(R, dtype=float)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    IKH = np.eye(len(x)) - K @ H
    return x + K @ y, IKH @ P @ IKH.T + K @ R @ K.T, S
