"""Metric pose from monocular SLAM + IMU + ultrasonic + optic flow (4.2).

The thesis localises the AR.Drone with PTAM fused with the inertial and
altitude measurements by "an EKF and a scale estimator" [28, 29]. This is
that fusion for the project's sensors:

- EKF state x = [p_W (3), v_W (3), b_psi, b_f (3), m_W (3)] (position and
  velocity of the body in the world, the IMU's yaw bias, the specific
  force's body bias, the current map's offset); roll, pitch and yaw come
  from the IMU (yaw corrected by b_psi).
  Prediction: strapdown on the accelerometer, a_W = R(phi, theta, psi)
  (f_B - b_f) - g e_3 (the IMU's specific force senses every force on the
  body: thrust, drag and a suspended load's pull), with the accelerometer's
  and the attitude's noise as process noise. b_f holds the accelerometer's
  bias and the attitude's: a tilt error (d_phi, d_theta) shows as
  g (d_theta, -d_phi, 0) in the body; the optic flow makes it observable,
  and (``tilt_bias_correction``) roll and pitch are corrected by it. Without
  an accelerometer: constant velocity with white acceleration noise (a model
  that lags the body's motion: a load swinging at ~1 Hz is not followed).
- optic flow (body-frame horizontal velocity): h = [R(phi, theta, psi)^T v]_xy,
  psi = psi_imu - b_psi;
- ultrasonic range (flat ground, slant range): h = z / (cos phi cos theta);
- visual pose: the map frame M is the camera frame of the SLAM's first
  view; at (re)initialisation it is anchored with the filter's own estimate
  at that view's time (`map_origin_time`; at take-off the drone's pose is
  known, as in tum_ardrone), R_WM = R_WC R_MC^T. The camera position in the
  world is then p_WC = p_WM + lambda R_WM p_MC with the metric scale lambda of
  `uavlab.systems.estimators.scale_estimator` (pairs of visual vs dead-reckoned
  displacements), and the body position p_WB = p_WC - R_WB p_BC updates the
  filter as h = p + m: the map is only as right as its anchor, so m is the
  world error of the map's position fix. A map anchored on the filter's
  estimate inherits that estimate's error: at anchoring m = 0 with
  Cov(m) = Cov(p) and Cov(m, x) = -Cov(p, x) (the fix agrees with the
  estimate, and says nothing new of where the drone is); m then walks
  (``map_drift_walk``: a monocular map's scale and pose drift), so the
  position's covariance grows with it instead of collapsing onto the map's
  noise. Its yaw corrects b_psi. A visual pose refers to its image's time:
  the innovation is taken against the filter's estimate at that time (kept in
  a short history) and applied now (delayed-measurement update).
- tracking lost: no visual update; the filter continues on optic flow and
  the altimeter (dead reckoning), and says so (`visual_valid` = 0).

The numerical core `VisualEkf` works on a copyable `VisualEkfState`; the
LeafSystem adapter `VisualEkfSystem` is at the end of the module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uavlab.systems.estimators.scale_estimator import (
    ScaleEstimator,
    ScaleEstimatorParams,
    ScaleState,
)
from uavlab.systems.sensors.kinematics import rotation_matrix, wrap_angle
from uavlab.systems.validation import require

_N = 13  # filter state size: p, v, b_psi, b_f, m
_M = slice(10, 13)  # the map's offset m in x and P

# forward camera orientation in the body frame (uavlab/systems/sensors/cameras.py
# FORWARD_CAMERA.rpy_BC: optical axis along body +x, image-up along +z)
_R_BC_FORWARD = (-math.pi / 2, 0.0, -math.pi / 2)


def rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of rotation_matrix (pitch in (-pi/2, pi/2))."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


@dataclass(frozen=True)
class VisualEkfParams:
    """Noise figures (1 sigma) and the camera mount; defaults match the
    project's sensor models (ImuParams, OpticFlowParams, UltrasonicParams)."""

    rate_hz: float = 60.0  # filter rate = optic-flow rate
    offset_s: float = 0.002  # event offset: just after the sensors' ticks
    altimeter_rate_hz: float = 20.0  # ultrasonic (LV-EZ4)
    accel_std: float = 1.5  # white acceleration, constant-velocity model
    #                         (no accelerometer input) [m/s^2]
    accel_input_std: float = 0.3  # error of the strapdown acceleration:
    #   accelerometer noise 0.05 + bias 0.02, attitude noise/bias ~0.6 deg
    #   times g (0.1), sample-and-hold of the 200 Hz IMU at the filter rate
    #   and its 5 ms finite-difference lag [m/s^2]
    gravity: float = 9.81  # ImuParams.gravity [m/s^2]
    initial_force_bias_std: float = 0.06  # b_f at start: accelerometer bias
    #   0.02 and g times the attitude bias 0.3 deg (ImuParams) [m/s^2]
    force_bias_walk: float = 0.005  # b_f random walk: the Gauss-Markov
    #   biases' sigma sqrt(2 / tau) (tau 300 s) [m/s^2/sqrt(s)]
    tilt_bias_correction: bool = True  # roll/pitch out = IMU - tilt of b_f
    yaw_bias_walk: float = 0.002  # yaw-bias random walk [rad/sqrt(s)]
    optic_flow_std: float = 0.1  # OpticFlowParams.noise_std [m/s]
    altimeter_std: float = 0.021  # UltrasonicParams.declared_std() [m]
    visual_position_std: float = 0.03  # scaled visual position [m]
    visual_yaw_std: float = 0.02  # [rad]
    visual_gate: float = 25.0  # chi-square (3 dof) gate of visual updates
    visual_gate_patience: int = 30  # frames refused before a jump is taken
    map_drift_walk: float = 0.005  # map offset m's random walk [m/sqrt(s)]
    #   (position NEES, 45 s: wall 1.4, cluttered travel heading 3.4)
    anchor_std: float = 0.01  # a new map's own offset noise [m]
    #   (beside the filter's error it inherits)
    visual_max_jump: float = 1.5  # a longer lasting jump re-anchors [m]
    #   (not taken: the map is re-anchored where the filter is, origin and
    #   scale estimated again)
    scale_range: tuple[float, float] = (0.2, 40.0)  # plausible map scales
    #   [m per map unit]: the SLAM's first baseline, 0.1 map units, spans
    #   2 cm to 4 m; a scale outside it is not used: no visual update, no
    #   world map (a degenerate map's pairs gave 202, then 1.6e53)
    anchor_frames: int = 30  # R_WM averaged over the first frames of a map
    anchor_position_frames: int = 10  # p_WM from the offset between the
    #   filter's camera and the map's over the first frames (the two-view
    #   initialisation's first view alone can be centimetres off); no
    #   position update until it is fixed. 0: the first view only
    initial_position_std: float = 0.02  # the take-off pose is known [m]
    initial_velocity_std: float = 0.05
    initial_yaw_bias_std: float = 0.01  # [rad]
    # camera in body (FORWARD_CAMERA's mount)
    p_BC: tuple[float, float, float] = (0.20, 0.0, 0.0)
    rpy_BC: tuple[float, float, float] = _R_BC_FORWARD
    pair_interval_s: float = 0.5  # a scale pair every this (visual frames)
    pair_max_interval_s: float = 1.0  # longer gaps (tracking lost) dropped
    pair_min_displacement: float = 0.1  # shorter pairs not used [m]
    pair_vertical_std: float = 0.04  # metric z of a pair (two ultrasonic
    #                     samples); x, y have scale.sigma_metric. Pairs are
    #                     whitened (z scaled by their ratio) for the
    #                     isotropic closed form: y = lambda x is unchanged.
    visual_timeout_s: float = 0.5  # visual_valid = 0 after this without one
    history_s: float = 6.0  # estimates kept for delayed updates / anchoring
    scale: ScaleEstimatorParams = field(default_factory=lambda:
                                        ScaleEstimatorParams(outlier_ratio=0.3))

    def __post_init__(self):
        for name in ("rate_hz", "altimeter_rate_hz", "accel_std",
                     "accel_input_std", "gravity",
                     "initial_force_bias_std", "force_bias_walk",
                     "optic_flow_std", "altimeter_std", "visual_position_std",
                     "visual_yaw_std", "visual_gate", "initial_position_std",
                     "pair_max_interval_s", "history_s"):
            require(getattr(self, name) > 0, name, "must be > 0")
        for name in ("map_drift_walk", "anchor_std"):
            require(math.isfinite(getattr(self, name))
                    and getattr(self, name) >= 0, name, "must be >= 0 m")
        require(math.isfinite(self.visual_max_jump)
                and self.visual_max_jump > 0, "visual_max_jump",
                "must be > 0 m")
        lo, hi = self.scale_range
        require(0 < lo < hi, "scale_range",
                "must be (low, high) with 0 < low < high m per map unit")

    def plausible_scale(self, lam: float) -> bool:
        """Whether ``lam`` [m per map unit] is finite and in
        ``scale_range``."""
        return math.isfinite(lam) and \
            self.scale_range[0] <= lam <= self.scale_range[1]

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class VisualMeasurement:
    """One SLAM output, in the SLAM's map frame M (map units)."""

    time: float  # time the image was taken
    p_MC: np.ndarray  # camera position in M
    R_MC: np.ndarray  # camera orientation in M
    map_id: int
    map_origin_time: float  # time of the view that defines M
    good: bool  # tracking good (weak or lost poses are not fused)


@dataclass
class VisualEkfState:
    """Everything the filter changes (copyable)."""

    x: np.ndarray  # [p (3), v (3), b_psi, b_f (3)]
    P: np.ndarray  # 10x10
    t: float = 0.0
    tick: int = 0
    p_dr: np.ndarray = field(default_factory=lambda: np.zeros(3))  # dead
    #                               reckoning (optic flow + altimeter only)
    # history ring (time, p_est, rpy_est, p_dr) for delayed updates
    hist_t: np.ndarray = None
    hist_p: np.ndarray = None
    hist_rpy: np.ndarray = None
    hist_dr: np.ndarray = None
    # map anchoring
    map_id: int = 0
    anchored: bool = False
    p_WM: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_WM: np.ndarray = field(default_factory=lambda: np.eye(3))
    anchor_count: int = 0  # frames averaged into R_WM so far
    anchor_rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    anchor_sum_c: np.ndarray = field(default_factory=lambda: np.zeros(3))
    anchor_sum_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    anchor_n: int = 0  # samples (filter camera, map camera) in the sums
    scale: ScaleState = field(default_factory=ScaleState)
    pair_t: float = math.nan  # start of the current scale pair
    pair_visual: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pair_dr: np.ndarray = field(default_factory=lambda: np.zeros(3))
    last_visual_time: float = -math.inf  # last image fused
    last_frame_time: float = -math.inf  # last image seen (fused or not)
    dr_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw0: float = 0.0  # true yaw at take-off
    yaw_initialized: bool = False
    rejected: int = 0  # visual updates refused by the gate in a row

    @property
    def scale_value(self) -> float:
        return self.scale.scale

    def __deepcopy__(self, memo):
        """Fast copy (a Drake Context copies abstract state per update)."""
        new = VisualEkfState.__new__(VisualEkfState)
        for name, value in self.__dict__.items():
            if isinstance(value, np.ndarray):
                value = value.copy()
            elif isinstance(value, ScaleState):
                value = ScaleState(value.visual.copy(), value.metric.copy(),
                                   value.scale, value.n_used)
            new.__dict__[name] = value
        return new


class VisualEkf:
    """The fusion core; see the module docstring."""

    def __init__(self, params: VisualEkfParams = None):
        self.params = params if params is not None else VisualEkfParams()
        p = self.params
        self.p_BC = np.asarray(p.p_BC, float)
        self.R_BC = rotation_matrix(*p.rpy_BC)
        self.scale_estimator = ScaleEstimator(p.scale)
        self._alt_every = max(1, round(p.rate_hz / p.altimeter_rate_hz))
        self._pair_whitening = np.array(
            [1.0, 1.0, p.scale.sigma_metric / p.pair_vertical_std])
        self._n_hist = int(math.ceil(p.history_s * p.rate_hz)) + 1
        self._R_of = np.diag([p.optic_flow_std ** 2] * 2)
        self._R_vis = np.diag([p.visual_position_std ** 2] * 3
                              + [p.visual_yaw_std ** 2])

    def new_state(self, position=(0.0, 0.0, 0.0), yaw: float = 0.0,
                  t: float = 0.0) -> VisualEkfState:
        """Filter at the known take-off pose; yaw is the true initial yaw
        (the IMU yaw bias is estimated against it)."""
        p = self.params
        x = np.zeros(_N)
        x[:3] = position
        P = np.diag([p.initial_position_std ** 2] * 3
                    + [p.initial_velocity_std ** 2] * 3
                    + [p.initial_yaw_bias_std ** 2]
                    + [p.initial_force_bias_std ** 2] * 3
                    + [p.initial_position_std ** 2] * 3)
        n = self._n_hist
        s = VisualEkfState(x=x, P=P, t=float(t))
        s.p_dr = np.array(position, float)
        s.hist_t = np.full(n, -math.inf)
        s.hist_p = np.zeros((n, 3))
        s.hist_rpy = np.zeros((n, 3))
        s.hist_dr = np.zeros((n, 3))
        s.rpy = np.array([0.0, 0.0, yaw])
        s.yaw0 = float(yaw)
        return s

    # -------------------------------------------------------------- steps
    def step(self, s: VisualEkfState, t: float, rpy_imu, velocity_body,
             altitude: float, visual: VisualMeasurement | None = None,
             accel_body=None):
        """One filter tick at time t (the optic-flow rate). ``accel_body``:
        the IMU's specific force (3, body) for the strapdown prediction, or
        None (constant velocity)."""
        rpy_imu = np.asarray(rpy_imu, float)
        rpy_ok = bool(np.all(np.isfinite(rpy_imu)))
        if not s.yaw_initialized and rpy_ok:
            s.x[6] = wrap_angle(rpy_imu[2] - s.yaw0)  # yaw known at take-off
            s.yaw_initialized = True
        R = f = None
        if accel_body is not None and rpy_ok:
            f = np.asarray(accel_body, float)
            if np.all(np.isfinite(f)):
                # the IMU's raw tilt: b_f models its error (no double count)
                R = rotation_matrix(*self._attitude(s, rpy_imu, False))
            else:
                f = None
        self.predict(s, t, R, f)
        if rpy_ok:
            s.rpy = np.array(self._attitude(s, rpy_imu, f is not None))
        vb = np.asarray(velocity_body, float)
        if np.all(np.isfinite(vb)) and np.all(np.isfinite(rpy_imu)):
            self.update_optic_flow(s, vb, rpy_imu)
        if (s.tick % self._alt_every == 0 and altitude is not None
                and math.isfinite(altitude)):
            self.update_altimeter(s, float(altitude))
        self._record(s)
        if visual is not None and visual.time > s.last_frame_time:
            s.last_frame_time = visual.time
            self.update_visual(s, visual)
        s.tick += 1

    def _attitude(self, s: VisualEkfState, rpy_imu, corrected=True):
        """(roll, pitch, yaw): the IMU's, yaw minus b_psi and, with
        ``tilt_bias_correction``, roll/pitch minus the tilt that b_f holds
        (b_f = g (d_theta, -d_phi, 0) + accelerometer bias)."""
        roll, pitch = float(rpy_imu[0]), float(rpy_imu[1])
        if corrected and self.params.tilt_bias_correction:
            g = self.params.gravity
            roll += s.x[8] / g
            pitch -= s.x[7] / g
        return roll, pitch, wrap_angle(float(rpy_imu[2]) - s.x[6])

    def predict(self, s: VisualEkfState, t: float, R=None, f_B=None):
        """To time t; ``R``, ``f_B``: attitude and specific force of the
        strapdown prediction over the step, None for constant velocity."""
        dt = float(t) - s.t
        if dt <= 0:
            return
        p = self.params
        x = s.x
        F = np.eye(_N)
        F[0, 3] = F[1, 4] = F[2, 5] = dt
        if f_B is None:
            x[:3] += dt * x[3:6]
            q = p.accel_std ** 2
        else:
            a_B = R @ (f_B - x[7:10])  # world axes, before gravity
            a_W = a_B.copy()
            a_W[2] -= p.gravity
            x[:3] += dt * x[3:6] + (0.5 * dt * dt) * a_W
            x[3:6] += dt * a_W
            q = p.accel_input_std ** 2
            F[3:6, 7:10] = -dt * R
            F[0:3, 7:10] = (-0.5 * dt * dt) * R
            # psi = psi_imu - b_psi: d a / d b_psi = -e_z x a_B
            F[3, 6], F[4, 6] = dt * a_B[1], -dt * a_B[0]
            F[0, 6], F[1, 6] = 0.5 * dt * F[3, 6], 0.5 * dt * F[4, 6]
        Q = np.zeros((_N, _N))
        for i in range(3):
            Q[i, i] = q * dt ** 4 / 4
            Q[i, i + 3] = Q[i + 3, i] = q * dt ** 3 / 2
            Q[i + 3, i + 3] = q * dt ** 2
            Q[7 + i, 7 + i] = p.force_bias_walk ** 2 * dt
        Q[6, 6] = p.yaw_bias_walk ** 2 * dt
        Q[_M, _M] = np.eye(3) * (p.map_drift_walk ** 2 * dt)
        s.P = F @ s.P @ F.T + Q
        # dead reckoning: the world velocity from the flow, z from altimeter
        s.p_dr[:2] += dt * s.dr_velocity[:2]
        s.t = float(t)

    def _update(self, s, y, H, R, angle_rows=()):
        # own gains, not joseph_update: SLAM logs bit-identical (re-measure)
        S = H @ s.P @ H.T + R
        K = s.P @ H.T @ np.linalg.inv(S)
        s.x += K @ y
        I_KH = np.eye(_N) - K @ H
        s.P = I_KH @ s.P @ I_KH.T + K @ R @ K.T  # Joseph form
        s.P = 0.5 * (s.P + s.P.T)
        return S

    def update_optic_flow(self, s: VisualEkfState, v_body, rpy_imu):
        psi = rpy_imu[2] - s.x[6]
        R = rotation_matrix(rpy_imu[0], rpy_imu[1], psi)
        v = s.x[3:6]
        h = (R.T @ v)[:2]
        H = np.zeros((2, _N))
        H[:, 3:6] = R.T[:2]
        ez_v = np.array([-v[1], v[0], 0.0])  # [e_z]x v
        H[:, 6] = (R.T @ ez_v)[:2]  # d h / d b_psi
        self._update(s, np.asarray(v_body[:2]) - h, H, self._R_of)
        # dead-reckoning velocity: the flow with the filter's vertical speed
        vb = (v_body[0], v_body[1])
        vz = s.x[5]
        vbz = (vz - R[2, 0] * vb[0] - R[2, 1] * vb[1]) / max(R[2, 2], 0.2)
        s.dr_velocity = R @ np.array([vb[0], vb[1], vbz])

    def update_altimeter(self, s: VisualEkfState, slant_range: float):
        c = math.cos(s.rpy[0]) * math.cos(s.rpy[1])
        c = max(c, 0.2)
        H = np.zeros((1, _N))
        H[0, 2] = 1.0 / c
        y = np.array([slant_range - s.x[2] / c])
        self._update(s, y, H, np.array([[self.params.altimeter_std ** 2]]))
        s.p_dr[2] = slant_range * c

    def _record(self, s: VisualEkfState):
        k = s.tick % self._n_hist
        s.hist_t[k] = s.t
        s.hist_p[k] = s.x[:3]
        s.hist_rpy[k] = s.rpy
        s.hist_dr[k] = s.p_dr

    def _lookup(self, s: VisualEkfState, t: float):
        """(p_est, rpy, p_dr) nearest to time t in the history."""
        k = int(np.argmin(np.abs(s.hist_t - t)))
        return s.hist_p[k], s.hist_rpy[k], s.hist_dr[k]

    def _camera(self, p_WB, rpy):
        R_WB = rotation_matrix(*rpy)
        return p_WB + R_WB @ self.p_BC, R_WB @ self.R_BC

    def update_visual(self, s: VisualEkfState, m: VisualMeasurement):
        p = self.params
        if not m.good or not np.all(np.isfinite(m.p_MC)):
            s.pair_t = math.nan  # a pair needs continuous tracking
            return
        p_est, rpy, dr = self._lookup(s, m.time)
        p_WC_est, R_WC_est = self._camera(p_est, rpy)
        if m.map_id != s.map_id or not s.anchored:
            self._anchor(s, m, p_WC_est, R_WC_est)
        elif s.anchor_count < p.anchor_frames:
            self._refine_anchor(s, m, p_WC_est, R_WC_est)
        averaging = s.anchor_count < p.anchor_frames
        positioning = s.anchor_count < p.anchor_position_frames
        v_W = s.R_WM @ m.p_MC  # visual position, world axes, map units
        dr_C = self._camera(dr, rpy)[0]
        if math.isnan(s.pair_t):
            s.pair_t, s.pair_visual, s.pair_dr = m.time, v_W, dr_C
        elif m.time - s.pair_t >= p.pair_interval_s:
            # a pair every pair_interval_s; kept if long enough, judged on the
            # visual length once a scale exists (selecting on the noisy
            # metric length would bias the scale upward)
            dx, dy = v_W - s.pair_visual, dr_C - s.pair_dr
            lam = s.scale.scale
            size = (float(np.linalg.norm(dx)) * lam if math.isfinite(lam)
                    else float(np.linalg.norm(dy)))
            if (size >= p.pair_min_displacement
                    and m.time - s.pair_t <= p.pair_max_interval_s):
                w = self._pair_whitening  # ultrasonic z is noisier
                self.scale_estimator.add_pair(s.scale, dx * w, dy * w)
            s.pair_t, s.pair_visual, s.pair_dr = m.time, v_W, dr_C
        lam = s.scale.scale
        if not p.plausible_scale(lam):
            return
        if s.anchor_n > 0:
            s.p_WM = (s.anchor_sum_c - lam * s.R_WM @ s.anchor_sum_m) \
                / s.anchor_n
            if positioning:
                return
            s.anchor_n = 0  # fixed from now on
            self._inherit_offset(s)
        p_WC = s.p_WM + lam * v_W
        R_WC = s.R_WM @ m.R_MC
        R_WB = R_WC @ self.R_BC.T
        z_p = p_WC - R_WB @ self.p_BC
        yaw_vis = math.atan2(R_WB[1, 0], R_WB[0, 0])
        y = np.concatenate((z_p - p_est - s.x[_M],
                            [wrap_angle(yaw_vis - rpy[2])]))
        H = np.zeros((4, _N))
        H[:3, :3] = np.eye(3)
        H[:3, _M] = np.eye(3)  # h = p + m
        H[3, 6] = -1.0  # yaw = psi_imu - b
        R = self._R_vis
        if averaging:  # R_WM's yaw comes from the IMU yaw: no yaw update yet
            y, H, R = y[:3], H[:3], R[:3, :3]
        S = H[:3] @ s.P @ H[:3].T + R[:3, :3]
        if float(y[:3] @ np.linalg.solve(S, y[:3])) > p.visual_gate:
            s.rejected += 1
            if s.rejected < p.visual_gate_patience:  # lasting jump: accept
                return
            if float(np.linalg.norm(y[:3])) > p.visual_max_jump:
                # too far to be drift: the map's origin or scale is wrong
                self._anchor(s, m, p_WC_est, R_WC_est, at_origin=False)
                return
            # taken: the map may have slipped by it as well
            s.P[_M, _M] += np.outer(y[:3], y[:3])
        s.rejected = 0
        self._update(s, y, H, R)
        s.last_visual_time = m.time

    def _anchor(self, s: VisualEkfState, m: VisualMeasurement, p_WC_est,
                R_WC_est, at_origin: bool = True):
        """A new map: its origin is the camera at map_origin_time (with
        ``anchor_position_averaging`` a first sample of the average).
        ``at_origin=False`` re-anchors a map where the filter's camera is
        now (a lasting jump beyond ``visual_max_jump``): p_WM follows from
        this frame once the scale is estimated again."""
        s.R_WM = R_WC_est @ m.R_MC.T
        s.anchor_sum_m = np.array(m.p_MC, float)
        if not at_origin:  # p_WM from this frame alone
            s.anchor_sum_c = np.array(p_WC_est, float)
            s.anchor_n = 1
        else:
            p0, rpy0, _ = self._lookup(s, m.map_origin_time)
            s.p_WM = self._camera(p0, rpy0)[0]
            s.anchor_sum_c = s.p_WM + p_WC_est
            s.anchor_n = 2 if self.params.anchor_position_frames > 0 else 0
        if s.anchor_n == 0:  # p_WM fixed now (else once it is averaged)
            self._inherit_offset(s)
        s.map_id = m.map_id
        s.anchored = True
        s.anchor_count = 1
        s.anchor_rpy = np.array(rpy_of(s.R_WM))
        s.scale = self.scale_estimator.new_state()
        s.rejected = 0
        # the scale comes from the pairs that follow (the initial baseline
        # spans seconds of dead reckoning: too noisy a pair)
        s.pair_t = math.nan

    def _inherit_offset(self, s: VisualEkfState):
        """A map anchored on the estimate (its p_WM now fixed): m = 0,
        Cov(m, x) = -Cov(p, x), Cov(m) = Cov(p) + anchor_std^2 (module
        doc)."""
        s.x[_M] = 0.0
        P = s.P
        P[_M, :] = -P[0:3, :]
        P[:, _M] = -P[:, 0:3]
        P[_M, _M] += np.eye(3) * self.params.anchor_std ** 2
        s.P = 0.5 * (P + P.T)

    def _refine_anchor(self, s: VisualEkfState, m: VisualMeasurement,
                       p_WC_est, R_WC_est):
        """Average the map's orientation over its first frames: a single IMU
        sample's noise would tilt the whole map; and the samples of its
        position."""
        if s.anchor_count < self.params.anchor_position_frames:
            s.anchor_sum_c = s.anchor_sum_c + p_WC_est
            s.anchor_sum_m = s.anchor_sum_m + m.p_MC
            s.anchor_n += 1
        sample = np.array(rpy_of(R_WC_est @ m.R_MC.T))
        d = sample - s.anchor_rpy
        d[2] = wrap_angle(d[2])
        s.anchor_count += 1
        s.anchor_rpy = s.anchor_rpy + d / s.anchor_count
        s.R_WM = rotation_matrix(*s.anchor_rpy)

    # ---------------------------------------------------------- outputs
    def visual_valid(self, s: VisualEkfState) -> bool:
        return s.t - s.last_visual_time <= self.params.visual_timeout_s

    def map_to_world(self, s: VisualEkfState, points_M) -> np.ndarray:
        """Map points (N, 3) in M to metric world points, less the map's
        estimated offset m (the frame of the position estimate); empty if
        the scale is not known yet."""
        pts = np.asarray(points_M, float).reshape(-1, 3)
        lam = s.scale.scale
        if not s.anchored or not self.params.plausible_scale(lam):
            return np.zeros((0, 3))
        return s.p_WM - s.x[_M] + lam * pts @ s.R_WM.T


# --------------------------------------------------------------- Drake adapter
from pydrake.common.value import AbstractValue  # noqa: E402
from pydrake.systems.framework import LeafSystem  # noqa: E402


class VisualEkfSystem(LeafSystem):
    """Metric localisation from the monocular SLAM and the embedded sensors.

    .. pydrake_system::
        name: VisualEkfSystem
        input_ports:
        - imu_rpy
        - optic_flow
        - altitude
        - pose_visual
        - tracking
        - map_info
        - map_points (optional)
        - view_points (optional)
        - imu_euler_rates (optional)
        - imu_acceleration (optional)
        output_ports:
        - estimated_state
        - state_std
        - valid
        - position
        - position_std
        - scale
        - visual_valid
        - map_points_world
        - view_points_world

    Inputs (names of :mod:`uavlab.systems.estimators.contract` for the sensors):
    ``imu_rpy`` (3, Imu), ``optic_flow`` (2, OpticFlow), ``altitude``
    (1, UltrasonicAltimeter slant range, NaN when invalid), and from
    `MonocularSlamSystem`: ``pose_visual`` (6), ``tracking`` (1), ``map_info``
    (4), ``map_points`` (abstract (N, 3) in M), ``view_points`` (abstract,
    the last frame's camera centre and the points it saw, in M);
    ``imu_euler_rates`` (3, Imu)
    only fills the rates of ``estimated_state``; ``imu_acceleration`` (3, Imu
    specific force, body) drives the prediction when connected (constant
    velocity otherwise).

    Outputs: ``estimated_state`` (12) [p, rpy, v, euler rates] in the world
    frame (metric), ``state_std`` (12: position and velocity from P, yaw
    from the yaw bias's variance; NaN for roll, pitch and the rates, which
    are the IMU's), ``valid`` (1: the estimate is finite), ``position`` (3), ``position_std`` (3), ``scale`` (1,
    metres per map unit, NaN until known), ``visual_valid`` (1: 1 when a
    visual pose was fused within ``visual_timeout_s``; 0 = dead reckoning),
    ``map_points_world`` (abstract (N, 3), the sparse map in the world frame,
    metric: the input of ObstacleDistance's ``sparse_map``),
    ``view_points_world`` (the same transform of ``view_points``).

    A periodic unrestricted update at ``params.rate_hz``; the filter state
    (`VisualEkfState`) is abstract state.
    """

    def __init__(self, params: VisualEkfParams = None, *,
                 initial_position=(0.0, 0.0, 0.0), initial_yaw: float = 0.0):
        super().__init__()
        self.ekf = VisualEkf(params)
        p = self.ekf.params
        self._rpy = self.DeclareVectorInputPort("imu_rpy", 3)
        self._flow = self.DeclareVectorInputPort("optic_flow", 2)
        self._alt = self.DeclareVectorInputPort("altitude", 1)
        self._pose = self.DeclareVectorInputPort("pose_visual", 6)
        self._tracking = self.DeclareVectorInputPort("tracking", 1)
        self._map_info = self.DeclareVectorInputPort("map_info", 4)
        self._points = self.DeclareAbstractInputPort(
            "map_points", AbstractValue.Make(np.zeros((0, 3))))
        self._view = self.DeclareAbstractInputPort(
            "view_points", AbstractValue.Make(np.zeros((0, 3))))
        self._rates = self.DeclareVectorInputPort("imu_euler_rates", 3)
        self._accel = self.DeclareVectorInputPort("imu_acceleration", 3)
        self._state = self.DeclareAbstractState(AbstractValue.Make(
            self.ekf.new_state(initial_position, yaw=initial_yaw)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(p.period, p.offset_s,
                                                    self._update)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "estimated_state", 12, self._calc_state,
            prerequisites_of_calc=deps | {self._rates.ticket()})
        self.DeclareVectorOutputPort("state_std", 12, self._calc_std,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "valid", 1, lambda c, o: o.SetAtIndex(0, float(np.isfinite(
                self.filter_state(c).x).all())), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "position", 3, lambda c, o: o.SetFromVector(
                self.filter_state(c).x[:3]), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "position_std", 3, lambda c, o: o.SetFromVector(
                np.sqrt(np.diag(self.filter_state(c).P)[:3])),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "scale", 1, lambda c, o: o.SetAtIndex(
                0, self.filter_state(c).scale.scale),
            prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "visual_valid", 1, lambda c, o: o.SetAtIndex(
                0, 1.0 if self.ekf.visual_valid(self.filter_state(c)) else 0.0),
            prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort(
            "map_points_world", lambda: AbstractValue.Make(np.zeros((0, 3))),
            lambda c, o: self._calc_world(c, o, self._points),
            prerequisites_of_calc=deps | {self._points.ticket()})
        self.DeclareAbstractOutputPort(
            "view_points_world", lambda: AbstractValue.Make(np.zeros((0, 3))),
            lambda c, o: self._calc_world(c, o, self._view),
            prerequisites_of_calc=deps | {self._view.ticket()})

    REQUIRED_INPUTS = ("imu_rpy", "optic_flow", "altitude", "pose_visual",
                       "tracking", "map_info")

    def filter_state(self, context) -> VisualEkfState:
        return context.get_abstract_state(self._state).get_value()

    def _update(self, context, state):
        s = state.get_mutable_abstract_state(self._state).get_value()
        info = self._map_info.Eval(context)
        visual = None
        if info[0] >= 1 and math.isfinite(info[2]):
            pose = self._pose.Eval(context)
            visual = VisualMeasurement(
                time=float(info[2]), p_MC=np.asarray(pose[:3]),
                R_MC=rotation_matrix(*pose[3:]), map_id=int(info[0]),
                map_origin_time=float(info[1]),
                good=bool(self._tracking.Eval(context)[0] > 0.5))
        accel = (self._accel.Eval(context) if self._accel.HasValue(context)
                 else None)
        self.ekf.step(s, context.get_time(), self._rpy.Eval(context),
                      self._flow.Eval(context),
                      float(self._alt.Eval(context)[0]), visual, accel)
        state.get_mutable_abstract_state(self._state).set_value(s)

    def _calc_state(self, context, output):
        s = self.filter_state(context)
        rates = (self._rates.Eval(context) if self._rates.HasValue(context)
                 else np.zeros(3))
        output.SetFromVector(np.concatenate((s.x[:3], s.rpy, s.x[3:6],
                                             rates)))

    def _calc_std(self, context, output):
        s = self.filter_state(context)
        var = np.diag(s.P)
        nan = math.nan
        output.SetFromVector(np.sqrt(np.maximum(np.concatenate((
            var[0:3], [nan, nan, var[6]], var[3:6], [nan, nan, nan])), 0.0)))

    def _calc_world(self, context, output, port):
        s = self.filter_state(context)
        pts = (port.Eval(context) if port.HasValue(context)
               else np.zeros((0, 3)))
        output.set_value(self.ekf.map_to_world(s, pts))

