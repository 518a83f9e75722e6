"""The quadrotor fusion model shared by the EKF, the bias EKF and the PF.

State (3.11), thesis order: chi = [xi (0:3), xi_dot (3:6), Phi (6:9),
Phi_dot (9:12)], optionally followed by a GPS bias b (12:15). Inputs u = (T,
Gamma_bar) with Gamma_bar = Phi_ddot ~ tau / J, (3.14). Process (3.13):

    xi+     = xi + Ts xi_dot
    xi_dot+ = xi_dot + Ts (T/m R(Phi) e3 - g e3)
    Phi+    = Phi + Ts Phi_dot
    Phi_dot+ = Phi_dot + Ts Gamma_bar
    b+      = exp(-Ts/tau_b) b                      (Gauss-Markov bias)

Measurements (3.12), by block, as the sensors deliver them:

    "rpy"   Phi                          IMU attitude
    "rates" Phi_dot                      IMU gyro through (1.6)
    "flow"  [R(Phi)^T xi_dot]_{x,y}      optic flow, body frame
    "range" z / (cos phi cos theta)      ultrasonic, flat ground
    "baro"  z                            barometer
    "gps"   xi (+ b)                     GPS, or the (3.15) pseudo-fix

Both a single-vector form with Jacobians (EKF) and a batch form over
particle rows (PF) are provided, plus the pure filter steps: ``ekf_predict``
and ``ekf_update`` (the one Joseph-form update of
`uavlab.systems.estimators.kalman_update`), ``systematic_resample`` (Kitagawa), ``effective_sample_size``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavlab.systems.estimators.kalman_update import joseph_update
from uavlab.systems.sensors.altimeter import BarometerParams, UltrasonicParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.kinematics import rotation_matrix
from uavlab.systems.sensors.optic_flow import OpticFlowParams
from uavlab.systems.state import (  # noqa: F401  (re-exported for the filters)
    PLANT_FROM_THESIS,
    THESIS_ANGLES,
    THESIS_FROM_PLANT,
    THESIS_POSITION,
    THESIS_RATES,
    THESIS_VELOCITY,
    to_plant_order,
    to_thesis_order,
)

# the thesis order (3.11) of `uavlab.systems.state`, and the bias EKF's GPS bias
POS = THESIS_POSITION
VEL = THESIS_VELOCITY
ANG = THESIS_ANGLES
RATE = THESIS_RATES
BIAS = slice(12, 15)

BLOCK_SIZE = {"rpy": 3, "rates": 3, "flow": 2, "range": 1, "baro": 1,
              "gps": 3}

@dataclass(frozen=True)
class MeasurementNoise:
    """1-sigma of each measurement block and each sensor's sample period,
    read from the sensor models (the filters take a sample as new when the
    sensor's declared period has elapsed, so noiseless, repeated values are
    still used)."""

    rpy: float
    rates: float
    flow_base: float
    flow_per_m: float
    range: float
    baro: float
    gps: tuple[float, float, float]
    flow_period: float = 1.0 / 60.0
    range_period: float = 1.0 / 20.0
    baro_period: float = 1.0 / 50.0
    gps_period: float = 0.2
    range_max_tilt: float = math.radians(40.0)  # the sonar's beam
    range_max: float = 6.45  # the sonar's farthest reading [m]

    @staticmethod
    def from_sensors(imu: ImuParams, gps: tuple[float, float, float],
                     flow: OpticFlowParams, ultrasonic: UltrasonicParams,
                     barometer: BarometerParams | None = None,
                     gps_period: float = 0.2):
        baro = (math.hypot(barometer.noise_std, barometer.bias_std)
                if barometer is not None else 1.0)
        return MeasurementNoise(
            rpy=imu.rpy_total_std(),
            rates=imu.euler_rate_noise_std(),
            flow_base=flow.noise_std,
            flow_per_m=flow.noise_std_per_m,
            range=ultrasonic.declared_std(),
            baro=baro,
            gps=tuple(float(g) for g in gps),
            flow_period=flow.period,
            range_period=ultrasonic.period,
            baro_period=barometer.period if barometer is not None else 0.02,
            gps_period=float(gps_period),
            range_max_tilt=ultrasonic.max_tilt,
            range_max=ultrasonic.max_range,
        )

    def flow_std(self, height: float) -> float:
        """The optic flow's std at ``height``: it grows with the range."""
        return self.flow_base + self.flow_per_m * max(height, 0.0)

    def block_std(self, name: str, height: float) -> np.ndarray:
        if name == "rpy":
            return np.full(3, self.rpy)
        if name == "rates":
            return np.full(3, self.rates)
        if name == "flow":
            return np.full(2, self.flow_std(height))
        if name == "range":
            return np.array([self.range])
        if name == "baro":
            return np.array([self.baro])
        return np.array(self.gps)


class FusionModel:
    """Process (3.13) and measurement (3.12) functions with Jacobians.

    ``bias_tau_s`` not None adds the 3 GPS bias states (Gauss-Markov).
    """

    def __init__(self, mass: float, gravity: float,
                 inertia: tuple[float, float, float], dt: float,
                 bias_tau_s: float | None = None):
        self.mass = float(mass)
        self.gravity = float(gravity)
        self.inv_inertia = np.array([1.0 / i for i in inertia])
        self.dt = float(dt)
        self.has_bias = bias_tau_s is not None
        self.n = 15 if self.has_bias else 12
        self.bias_decay = (math.exp(-dt / bias_tau_s) if self.has_bias
                           else 1.0)
        self._eye = np.eye(self.n)
        self._templates = {}

    def inputs(self, thrust_torque) -> tuple[float, np.ndarray]:
        """(T, Gamma_bar) from the attitude loop's (T, tau), (3.14)."""
        return float(thrust_torque[0]), (
            np.asarray(thrust_torque[1:4], float) * self.inv_inertia
        )

    # --- process ---------------------------------------------------------

    def f(self, chi: np.ndarray, thrust: float, gamma: np.ndarray):
        dt, g = self.dt, self.gravity
        phi, theta, psi = chi[ANG]
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        tm = thrust / self.mass
        out = chi.copy()
        out[POS] += dt * chi[VEL]
        out[3] += dt * tm * (cp * st * cf + sp * sf)
        out[4] += dt * tm * (sp * st * cf - cp * sf)
        out[5] += dt * (tm * ct * cf - g)
        out[ANG] += dt * chi[RATE]
        out[RATE] += dt * gamma
        if self.has_bias:
            out[BIAS] *= self.bias_decay
        return out

    def F(self, chi: np.ndarray, thrust: float) -> np.ndarray:
        """Jacobian A of (3.13) at ``chi``."""
        dt = self.dt
        phi, theta, psi = chi[ANG]
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        k = dt * thrust / self.mass
        A = self._eye.copy()
        A[0, 3] = A[1, 4] = A[2, 5] = dt
        A[6, 9] = A[7, 10] = A[8, 11] = dt
        # d(R e3)/d(phi, theta, psi)
        A[3, 6] = k * (-cp * st * sf + sp * cf)
        A[4, 6] = k * (-sp * st * sf - cp * cf)
        A[5, 6] = k * (-ct * sf)
        A[3, 7] = k * (cp * ct * cf)
        A[4, 7] = k * (sp * ct * cf)
        A[5, 7] = k * (-st * cf)
        A[3, 8] = k * (-sp * st * cf + cp * sf)
        A[4, 8] = k * (cp * st * cf + sp * sf)
        if self.has_bias:
            A[12, 12] = A[13, 13] = A[14, 14] = self.bias_decay
        return A

    def f_batch(self, X: np.ndarray, thrust: float, gamma: np.ndarray):
        """(3.16) for particle rows X (N, n), in place, returns X."""
        dt, g = self.dt, self.gravity
        phi, theta, psi = X[:, 6], X[:, 7], X[:, 8]
        cf, sf = np.cos(phi), np.sin(phi)
        ct, st = np.cos(theta), np.sin(theta)
        cp, sp = np.cos(psi), np.sin(psi)
        k = dt * thrust / self.mass
        X[:, POS] += dt * X[:, VEL]
        X[:, 3] += k * (cp * st * cf + sp * sf)
        X[:, 4] += k * (sp * st * cf - cp * sf)
        X[:, 5] += k * ct * cf - dt * g
        X[:, ANG] += dt * X[:, RATE]
        X[:, RATE] += dt * gamma
        if self.has_bias:
            X[:, BIAS] *= self.bias_decay
        return X

    def f_translational_batch(self, X: np.ndarray, thrust: float,
                              attitude: np.ndarray):
        """(3.16)'s translational rows for particles sharing one attitude
        (Phi, Phi_dot), in place: R(Phi) e3 is one vector for all of them.
        The attitude columns are set to ``attitude``."""
        dt = self.dt
        phi, theta, psi = float(attitude[0]), float(attitude[1]), \
            float(attitude[2])
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        k = dt * thrust / self.mass
        X[:, POS] += dt * X[:, VEL]
        X[:, VEL] += (k * (cp * st * cf + sp * sf),
                      k * (sp * st * cf - cp * sf),
                      k * ct * cf - dt * self.gravity)
        X[:, ANG.start:RATE.stop] = attitude  # Phi, Phi_dot
        if self.has_bias:
            X[:, BIAS] *= self.bias_decay
        return X

    # --- measurements ----------------------------------------------------

    def _template(self, blocks):
        """The constant part of H and the rows of each block (memoised:
        a pure function of ``blocks``)."""
        t = self._templates.get(blocks)
        if t is None:
            m = sum(BLOCK_SIZE[b] for b in blocks)
            H = np.zeros((m, self.n))
            rows = {}
            row = 0
            for b in blocks:
                if b not in BLOCK_SIZE:
                    raise ValueError(f"unknown measurement block {b!r}")
                rows[b] = row
                if b == "rpy":
                    H[row:row + 3, ANG] = np.eye(3)
                elif b == "rates":
                    H[row:row + 3, RATE] = np.eye(3)
                elif b == "baro":
                    H[row, 2] = 1.0
                elif b == "gps":
                    H[row:row + 3, POS] = np.eye(3)
                    if self.has_bias:
                        H[row:row + 3, BIAS] = np.eye(3)
                row += BLOCK_SIZE[b]
            H.flags.writeable = False
            t = (H, rows, m)
            self._templates[blocks] = t
        return t

    def h(self, chi: np.ndarray, blocks) -> tuple[np.ndarray, np.ndarray]:
        """Predicted measurement and its Jacobian for the ``blocks``."""
        H0, rows, m = self._template(tuple(blocks))
        H = H0.copy()
        z = np.empty(m)
        phi, theta, psi = chi[ANG]
        for b, row in rows.items():
            if b == "rpy":
                z[row:row + 3] = chi[ANG]
            elif b == "rates":
                z[row:row + 3] = chi[RATE]
            elif b == "flow":
                self._flow(chi, z, H, row, phi, theta, psi)
            elif b == "range":
                cf, sf = math.cos(phi), math.sin(phi)
                ct, st = math.cos(theta), math.sin(theta)
                c = cf * ct
                zz = chi[2]
                z[row] = zz / c
                H[row, 2] = 1.0 / c
                H[row, 6] = zz * sf / (cf * c)
                H[row, 7] = zz * st / (ct * c)
            elif b == "baro":
                z[row] = chi[2]
            else:  # gps
                z[row:row + 3] = chi[POS]
                if self.has_bias:
                    z[row:row + 3] += chi[BIAS]
        return z, H

    @staticmethod
    def _flow(chi, z, H, row, phi, theta, psi):
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        vx, vy, vz = chi[VEL]
        # rows 0, 1 of R^T: R columns 0 and 1 of (1.5)
        r0 = (cp * ct, sp * ct, -st)
        r1 = (cp * st * sf - sp * cf, sp * st * sf + cp * cf, ct * sf)
        z[row] = r0[0] * vx + r0[1] * vy + r0[2] * vz
        z[row + 1] = r1[0] * vx + r1[1] * vy + r1[2] * vz
        H[row, 3:6] = r0
        H[row + 1, 3:6] = r1
        # derivatives with respect to phi, theta, psi
        H[row, 6] = 0.0
        H[row, 7] = -cp * st * vx - sp * st * vy - ct * vz
        H[row, 8] = -sp * ct * vx + cp * ct * vy
        H[row + 1, 6] = ((cp * st * cf + sp * sf) * vx
                         + (sp * st * cf - cp * sf) * vy + ct * cf * vz)
        H[row + 1, 7] = cp * ct * sf * vx + sp * ct * sf * vy - st * sf * vz
        H[row + 1, 8] = ((-sp * st * sf - cp * cf) * vx
                         + (cp * st * sf - sp * cf) * vy)

    def h_batch(self, X: np.ndarray, blocks, attitude=None,
                R=None) -> np.ndarray:
        """Predicted measurements of every particle row, (N, m).

        ``attitude`` (Phi, ...) shared by all rows makes the flow a single
        (N, 3) @ (3, 2) product and the range one division; ``R`` its
        rotation matrix (1.5) when the caller has it.
        """
        trig = None
        if R is None and ("flow" in blocks or "range" in blocks):
            if attitude is not None:
                R = rotation_matrix(float(attitude[0]), float(attitude[1]),
                                    float(attitude[2]))
            else:
                phi, theta = X[:, 6], X[:, 7]
                trig = (np.cos(phi), np.sin(phi), np.cos(theta),
                        np.sin(theta))
        cols = []
        for b in blocks:
            if b == "rpy":
                cols.append(X[:, 6:9])
            elif b == "rates":
                cols.append(X[:, 9:12])
            elif b == "flow" and R is not None:
                cols.append(X[:, 3:6] @ R[:, 0:2])  # rows 0, 1 of R^T v
            elif b == "flow":
                cf, sf, ct, st = trig
                psi = X[:, 8]
                cp, sp = np.cos(psi), np.sin(psi)
                vx, vy, vz = X[:, 3], X[:, 4], X[:, 5]
                bx = cp * ct * vx + sp * ct * vy - st * vz
                by = ((cp * st * sf - sp * cf) * vx
                      + (sp * st * sf + cp * cf) * vy + ct * sf * vz)
                cols.append(np.stack([bx, by], axis=1))
            elif b == "range" and R is not None:
                cols.append((X[:, 2] / R[2, 2])[:, None])
            elif b == "range":
                cf, _, ct, _ = trig
                cols.append((X[:, 2] / (cf * ct))[:, None])
            elif b == "baro":
                cols.append(X[:, 2:3])
            elif b == "gps":
                g = X[:, 0:3]
                if self.has_bias:
                    g = g + X[:, 12:15]
                cols.append(g)
            else:
                raise ValueError(f"unknown measurement block {b!r}")
        return np.concatenate(cols, axis=1)


def block_rows(blocks, name: str) -> slice:
    """The rows of block ``name`` in a measurement stacked from
    ``blocks`` (in order, `BLOCK_SIZE` rows each)."""
    row = sum(BLOCK_SIZE[b] for b in blocks[:blocks.index(name)])
    return slice(row, row + BLOCK_SIZE[name])


def without_block(meas, name: str):
    """``meas`` (blocks, z, std, pseudo_fix) with block ``name`` left
    out."""
    rows = block_rows(meas.blocks, name)
    keep = np.r_[0:rows.start, rows.stop:len(meas.z)]
    i = meas.blocks.index(name)
    return type(meas)(meas.blocks[:i] + meas.blocks[i + 1:], meas.z[keep],
                      meas.std[keep], meas.pseudo_fix)


def yaw_rows(blocks) -> list[int]:
    """Rows of the stacked measurement holding the yaw (wrapped residual)."""
    rows, row = [], 0
    for b in blocks:
        if b == "rpy":
            rows.append(row + 2)
        row += BLOCK_SIZE[b]
    return rows


# --- pure filter steps ----------------------------------------------------


def ekf_predict(chi, P, model: FusionModel, thrust, gamma, Q):
    """(3.5), (3.7): a priori state and covariance."""
    A = model.F(chi, thrust)
    chi_new = model.f(chi, thrust, gamma)
    P_new = A @ P @ A.T
    P_new += Q
    return chi_new, P_new


def ekf_update(chi, P, z, z_pred, H, R_diag, wrap_rows=()):
    """(3.8)-(3.10) in Joseph form (`joseph_update`, G = ``H``, Theta =
    diag(``R_diag``)); the innovation's ``wrap_rows`` (angles) wrapped to
    [-pi, pi). Returns (chi, P, innovation)."""
    y = z - z_pred
    for r in wrap_rows:
        y[r] = (y[r] + math.pi) % (2.0 * math.pi) - math.pi
    chi_new, P_new, _ = joseph_update(chi, P, y, H, R_diag)
    return chi_new, P_new, y


def effective_sample_size(w: np.ndarray) -> float:
    """N_eff = 1 / sum(w^2) of normalised weights, (3.22)."""
    return 1.0 / float(np.dot(w, w))


def systematic_resample(w: np.ndarray, u0: float,
                        grid: np.ndarray | None = None) -> np.ndarray:
    """Kitagawa systematic resampling: indices of the survivors.

    One uniform ``u0`` in [0, 1) places N evenly spaced pointers
    (u0 + i) / N on the cumulative weights: vectorised cumsum + searchsorted.
    ``grid`` (optional, precomputed) is ``arange(N) / N``.
    """
    n = len(w)
    c = np.cumsum(w)
    c[-1] = 1.0  # guard the round-off of the last cumulative weight
    if grid is None:
        grid = np.arange(n) / n
    return np.searchsorted(c, grid + u0 / n, side="right")
