"""Bootstrap particle filter, (3.16)-(3.23), vectorised over particles.

Particles evolve by the process (3.16) with random process noise; weights
are multiplied by the measurement likelihood (3.19)-(3.20) (in logs, for
range), normalised (3.21); when the effective sample size (3.22) drops under
N_th the set is resampled by the systematic (Kitagawa) method; the estimate
is the barycentre (3.23). The GPS pseudo-fix (3.15) is used between fixes,
as in the thesis. Defaults: N_p = 100, N_th = 10 (3.3.1).

``state = "full"`` samples the whole 12-state (3.11) as the thesis writes
it. With N_p = 100 and an IMU far more precise than the cloud can resolve,
the attitude likelihood decides every resampling (N_eff ~ 1-3 each tick),
the lineage is reselected every 10 ms and the unmeasured vertical velocity
random-walks: the altitude runs away within seconds (measured, see the
tests and the report). ``state = "translational"`` (default) samples
position and velocity only and takes the attitude and Euler rates of (3.16)
from the IMU measurement each tick (their likelihood is dropped); the
translational model, the GPS/flow/range likelihoods, resampling and (3.15)
are unchanged.

The GPS likelihood is Gaussian (3.20) by default, or Student-t
(``gps_likelihood = "student_t"``), which a particle filter can use where an
EKF cannot: it discounts multipath jumps.

Process noise (FusionParams, per step) enters the sampled states:
acceleration noise on velocity (and Euler rates in the full mode), small
direct noise on position (and angles). For speed the noise of a step is a
window of a seeded pool of standard normals at a random offset (drawn per
tick from the seed): i.i.d. across the particles of a step, and a pure
function of (seed, tick), without drawing N x 6 normals per tick.

Two presets (``ParticleFilterParams.preset``):

- ``"literal"``: the thesis's PF exactly as above (N_th as given, no
  kernel, FusionParams' process noise). Measured in ``gps-fusion``: the
  cloud's position spread collapses to centimetres (2 sigma ~ 1 cm for
  errors of 0.5-1.6 m, NEES in the thousands): the GPS likelihood hardly
  reweights such a cloud and the filter dead-reckons from the known start
  with an over-confident covariance. `uavlab.consistency` reports it.
- ``"honest"`` (default): `MarginalParticleFilterCore` in the translational
  mode (velocity sampled; position, and with ``gps_bias`` the GPS bias,
  Rao-Blackwellised: a Kalman filter per particle on the linear states,
  see its docstring for why sampling the position cannot keep its spread
  at N = 100), resampling when N_eff < max(N_th, N/2), systematic, followed
  by a Liu-West regularisation kernel scaled to the cloud's own weighted
  covariance (``kernel_bandwidth``), and its own process noise
  (``position_noise_std``, ``accel_noise_std`` horizontal,
  ``vertical_accel_noise_std``). In the full mode the
  honest preset samples every state with the same resampling and kernel.

``gps_bias = True`` (the ``pf_bias`` estimator) models the GPS error as
the receiver's Gauss-Markov bias (`GpsNoise` bias_std, bias_tau_s) on real
fixes only (no (3.15) pseudo-fix, as the bias EKF).

Every filter's ``nis`` output is the normalised innovation squared of the
tick's real measurements against the prior cloud (weighted spread of the
predicted measurements + the measurement noise + the Kalman part).

``ParticleFilterCore`` is the numpy core (``step(X, w, ...)``);
``ParticleFilter`` the Drake adapter (ports: see the fusion base).
A tick of the honest translational PF (`MarginalParticleFilterCore`, with
or without GPS bias) and of the literal translational PF (no GPS bias, no
roughening) runs as one call of a C kernel, ``particle_filter_kernels.c``
(`uavlab.systems.native`): the same operations in a fixed loop order, the random
numbers drawn here as in the reference. It agrees with the numpy reference
to round-off (its sums run in another order; the tests bound it at 1e-12
per step), not bit for bit. Other configurations, a tick without the IMU
attitude, no compiler or ``UAVLAB_NATIVE=0``: the numpy reference.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from uavlab.systems import native
from uavlab.systems.estimators.fusion_model import (
    BLOCK_SIZE,
    THESIS_FROM_PLANT,
    FusionModel,
    MeasurementNoise,
    block_rows,
    effective_sample_size,
    systematic_resample,
    to_thesis_order,
    yaw_rows,
)
from uavlab.systems.estimators.fusion_system import (
    HELD,
    FusionEstimatorSystem,
    FusionParams,
    Measurements,
)
from uavlab.systems.estimators.gating import (
    declare_gps_gate,
    next_gps_gate,
    gate_may_reject,
    gps_rows,
    test_ratio,
    without_gps,
    write_gps_gate,
)
from uavlab.systems.sensors.gps import GpsNoise
from uavlab.systems.sensors.kinematics import rotation_matrix
from uavlab.systems.sensors.noise import (
    CounterNoise,
    gauss_markov_coefficients,
    positive,
)
from uavlab.systems.validation import require

KERNELS = Path(__file__).with_name("particle_filter_kernels.c")


@dataclass(frozen=True)
class ParticleFilterParams:
    """Particle-filter settings; N_p and N_th from section 3.3.1."""

    particles: int = 100  # N_p
    _BOUNDS = {"particles": (1, 100_000)}  # uavlab.config: upper bounds
    resample_threshold: float = 10.0  # N_th
    gps_likelihood: Literal["gaussian", "student_t"] = "gaussian"
    student_dof: float = 3.0
    likelihood_inflation: float = 1.0  # std multiplier of p_theta
    state: Literal["translational", "full"] = "translational"
    # Gordon-Salmond-Smith roughening after resampling: jitter of std
    # K E N^(-1/d) per sampled state (E its spread); 0 = the thesis's PF
    roughening: float = 0.0
    seed: int = 8
    # "honest" (default): resample when N_eff < max(N_th, N/2), then a
    # Liu-West regularisation kernel (below); "literal": the thesis's PF
    # exactly (N_eff < N_th, no kernel): its cloud collapses (see module doc)
    preset: Literal["honest", "literal"] = "honest"
    # regularisation kernel bandwidth h, a fraction of the cloud's own
    # (weighted, full-covariance) spread: after resampling
    # x <- a x + (1 - a) mean + h L n, a = sqrt(1 - h^2), L L^T = cov;
    # mean and covariance of the cloud are kept, duplicates are separated
    kernel_bandwidth: float = 0.3
    # GPS error as 3 Gauss-Markov bias states (GpsNoise bias_std,
    # bias_tau_s), Rao-Blackwellised: one scalar Kalman filter per axis and
    # particle on the linear bias (the "pf_bias" estimator)
    gps_bias: bool = False
    # the honest PF's own process noise (None: FusionParams'; the literal
    # preset always uses FusionParams'), see process_std(). Tuned on
    # gps-fusion seeds 0-9 at 300 s with bench/consistency_tuning.py (the
    # held-out seeds 100-119 were run once, after; see its docstring):
    # - position_noise_std: the position row of (3.13) is exact, this
    #   stands for what the GPS-bias model misses (bounded, second-order
    #   drift and multipath jumps). 0.012 (tuned at 120 s) left pf_bias
    #   over-confident at 300 s (NEES 5.7-8.5 on seeds 1-3); with the
    #   smaller velocity noise below, 0.02 gave a position NEES of 4.58 on
    #   seeds 0-9 (x axis 2.14), 0.025 gives 3.07.
    # - accel_noise_std: on the horizontal velocity rows, the wind w/m that
    #   (3.13) lacks (turbulence 0.3 N, tau 2 s; the 60 Hz flow corrects
    #   the velocity above ~0.1 Hz). 0.3 made pf_bias under-confident in
    #   velocity (held-out NEES 0.73/0.75 per horizontal axis); 0.2 gives
    #   0.92/0.80 on seeds 0-9; 0.17 put seed 4 at an RMSE of 1.06 m
    #   (position NEES 9.2).
    # - vertical_accel_noise_std: on the vertical velocity row (None: as
    #   accel_noise_std); the wind's vertical part is 0.3 of the horizontal
    #   and the thrust is known. 0.3 gave a vertical-velocity NEES of 0.31;
    #   0.08 gives 1.0 on seeds 0-9, 0.07 1.29, and 0.04 (the bias EKF's,
    #   with 0.15 horizontal) 10.7, with a position NEES of 17.7 and an
    #   RMSE up to 1.96 m. Held out (seeds 100-119): velocity NEES
    #   0.94/0.80/1.08, position 3.22, max RMSE 0.81 m.
    position_noise_std: float | None = 0.025  # m/sqrt(s)
    accel_noise_std: float | None = 0.2  # horizontal [m/s^2/sqrt(Hz)]
    vertical_accel_noise_std: float | None = 0.08  # vertical [m/s^2/sqrt(Hz)]

    def __post_init__(self):
        require(self.particles >= 2, "particles", "must be >= 2")
        require(0 < self.resample_threshold <= self.particles,
                "resample_threshold", "must be in (0, particles]")
        positive("student_dof", self.student_dof)
        positive("likelihood_inflation", self.likelihood_inflation)
        require(self.roughening >= 0, "roughening", "must be >= 0")
        for name in ("position_noise_std", "accel_noise_std",
                     "vertical_accel_noise_std"):
            v = getattr(self, name)
            require(v is None or v >= 0, name, "must be >= 0 (or null)")
        require(self.preset in ("honest", "literal"), "preset",
                "must be honest or literal")
        require(0 <= self.kernel_bandwidth < 1, "kernel_bandwidth",
                "must be in [0, 1)")
        require(not (self.gps_bias and self.state != "translational"),
                "gps_bias", "needs state = translational")
        require(not (self.gps_bias and self.gps_likelihood != "gaussian"),
                "gps_bias", "needs gps_likelihood = gaussian")

    def process_std(self, fusion: FusionParams) -> np.ndarray:
        """Per-step process-noise std of the 12 states (thesis order):
        FusionParams' with this PF's position, horizontal and vertical
        acceleration overrides (the literal preset: FusionParams')."""
        if not self.honest:
            return fusion.process_noise_std()
        over = {k: v for k, v in (
            ("position_noise_std", self.position_noise_std),
            ("accel_noise_std", self.accel_noise_std)) if v is not None}
        std = dataclasses.replace(fusion, **over).process_noise_std()
        if self.vertical_accel_noise_std is not None:
            std[5] = self.vertical_accel_noise_std * math.sqrt(fusion.period)
        return std

    @property
    def honest(self) -> bool:
        return self.preset == "honest"

    def threshold(self) -> float:
        """The N_eff under which the cloud is resampled."""
        if self.honest:
            return max(self.resample_threshold, 0.5 * self.particles)
        return self.resample_threshold


class ParticleFilterCore:
    """Vectorised bootstrap PF over particle rows X (N, 12), or (N, 18)
    with ``gps_bias``: columns 12:15 each particle's GPS-bias mean, 15:18
    its per-axis variance (a Kalman filter per particle on the linear
    bias, Rao-Blackwellised)."""

    POOL = 1 << 20

    def __init__(self, model: FusionModel, process_std: np.ndarray,
                 params: ParticleFilterParams, gps: GpsNoise | None = None,
                 use_native: bool = True):
        self.model = model
        self.params = params
        self.n = params.particles
        self.translational = params.state == "translational"
        std = np.asarray(process_std, float)
        # the translational mode samples position and velocity only
        self.process_std = std[0:6] if self.translational else std
        self.dim = len(self.process_std)
        self.gps_bias = bool(params.gps_bias)
        if self.gps_bias:
            if gps is None:
                raise ValueError("gps_bias needs the receiver's GpsNoise")
            a, s = gauss_markov_coefficients(model.dt, gps.bias_tau_s, 1.0)
            self.bias_decay = a
            self.bias_q = (s * np.asarray(gps.bias_std, float)) ** 2
            self.bias_std0 = np.asarray(gps.bias_std, float)
        self.columns = 18 if self.gps_bias else 12
        # the columns the regularisation kernel moves
        self.kernel_cols = (np.r_[0:6, 12:15] if self.gps_bias else
                            np.arange(self.dim))
        widest = max(self.dim, len(self.kernel_cols))
        pool_size = max(self.POOL, 4 * self.n * widest)
        rng = np.random.default_rng([params.seed, 801])
        self.pool = rng.standard_normal(pool_size)
        self.pool.flags.writeable = False
        self.window = self.n * self.dim
        self.uniforms = CounterNoise(params.seed, 802, 2, kind="uniform")
        self.kernel_uniforms = CounterNoise(params.seed, 804, 1,
                                            kind="uniform")
        self._grid = np.arange(self.n) / self.n
        self._grid.flags.writeable = False
        self.threshold = params.threshold()
        self.last_nis = (math.nan, 0)
        self._native_step = self._bind_native() if use_native else None

    # the C kernels' block flags (particle_filter_kernels.c), in their order
    _FLAGS = {"flow": 1, "range": 2, "baro": 4, "gps": 8}

    def _native_params(self):
        """(the kernel, its ``p``), or None where this configuration has no
        kernel: the literal translational PF without GPS bias or
        roughening has one (pf_step)."""
        if not (self.translational and not self.gps_bias
                and not self.params.honest and self.params.roughening == 0
                and not self.model.has_bias):
            return None
        fusion = self.model
        student = self.params.gps_likelihood == "student_t"
        return "pf_step", np.r_[
            fusion.dt, fusion.mass, fusion.gravity, self.process_std,
            self.threshold, self.params.likelihood_inflation,
            1.0 if student else 0.0, self.params.student_dof]

    def _bind_native(self):
        """The kernel's call on preallocated buffers (None without it)."""
        spec = self._native_params()
        lib = native.load(KERNELS) if spec is not None else None
        if lib is None:
            return None
        name, p = spec
        n = self.n
        self._nX = np.zeros((n, self.columns))
        self._nw = np.zeros(n)
        self._nin = np.zeros(28)
        self._nout = np.zeros(160)
        self._nwork = np.zeros((8 + self.columns) * n)
        self._nparams = np.ascontiguousarray(p, dtype=float)
        self._nkernel_win = n * len(self.kernel_cols)
        self._native_codes = {}
        return native.bind(lib, name, [
            self._nX, self._nw, self.pool, self._nparams, self._nin,
            self._nout, self._nwork], (ctypes.c_int, ctypes.c_int,
                                       ctypes.c_long, ctypes.c_long))

    def _try_native(self, X, w, thrust, attitude, attitude_std, meas, k,
                    copy=True):
        """`predict` + `update` as one call of the C kernel, or None where
        it cannot take the tick (no kernel, no IMU attitude, a block out
        of the adapter's order): the numpy reference runs then.
        ``copy=False`` returns views of the kernel's buffers (valid until
        the next call) instead of copies."""
        if self._native_step is None or attitude is None:
            return None
        key = (meas.blocks, bool(getattr(meas, "pseudo_fix", False)))
        code = self._native_codes.get(key, False)
        if code is False:  # memoised per block tuple
            code, last = 0, -1
            for b in meas.blocks:
                f = self._FLAGS.get(b)
                if f is None or f <= last:
                    code = None
                    break
                code, last = code | f, f
            if code is not None and key[1] and "gps" in meas.blocks:
                code |= 16  # the (3.15) pseudo-fix, out of the NIS
            self._native_codes[key] = code
        if code is None:
            return None
        np.copyto(self._nX, X)
        np.copyto(self._nw, w)
        inp = self._nin
        m = len(meas.z)
        u = self.uniforms.row(k)
        inp[0] = thrust
        inp[1:7] = attitude
        inp[7:13] = attitude_std
        inp[13] = u[1]
        inp[14:14 + m] = meas.z
        inp[21:21 + m] = meas.std
        pool = len(self.pool)
        off = int(u[0] * (pool - self.window))
        koff = int(self.kernel_uniforms.row(k)[0]
                   * (pool - self._nkernel_win))
        self._native_step(self.n, code, off, koff)
        out = self._nout
        dof = int(out[158])
        self.last_nis = (float(out[157]), dof) if dof else (math.nan, 0)
        if not copy:
            return (self._nX, self._nw, out[0:12],
                    out[12:156].reshape(12, 12), float(out[156]))
        return (self._nX.copy(), self._nw.copy(), out[0:12].copy(),
                out[12:156].reshape(12, 12).copy(), float(out[156]))

    def initial_particles(self, chi0, std0) -> np.ndarray:
        rng = np.random.default_rng([self.params.seed, 803])
        X = chi0 + std0 * rng.standard_normal((self.n, len(chi0)))
        if self.gps_bias:
            X = np.hstack([X, np.zeros((self.n, 3)),
                           np.tile(self.bias_std0**2, (self.n, 1))])
        return X

    def process_noise(self, k: int) -> np.ndarray:
        u = self.uniforms.row(k)[0]
        off = int(u * (len(self.pool) - self.window))
        return self.pool[off:off + self.window].reshape(self.n, -1)

    def predict(self, X, thrust, gamma, k, attitude=None):
        """(3.16) for every particle plus process noise; in place.

        ``attitude`` (6: Phi, Phi_dot) replaces the particles' attitude
        before the step in the translational mode. With ``gps_bias`` each
        particle's bias Kalman filter is propagated (Gauss-Markov).
        """
        if attitude is not None:
            self.model.f_translational_batch(X, thrust, attitude)
        else:  # full mode, or no IMU sample this tick: the model's own
            self.model.f_batch(X, thrust, gamma)
        X[:, 0:self.dim] += self.process_std * self.process_noise(k)
        if self.gps_bias:
            a = self.bias_decay
            X[:, 12:15] *= a
            X[:, 15:18] *= a * a
            X[:, 15:18] += self.bias_q
        return X

    def log_likelihood(self, X, meas: Measurements, attitude=None, *,
                       R=None, predicted=None) -> np.ndarray:
        """log p(Z | chi_i), (3.19)-(3.20), up to a constant.

        ``predicted``: h(X) of ``meas.blocks`` (N, m) when the caller has
        it; ``R`` the shared attitude's rotation matrix."""
        if not meas.blocks:
            return np.zeros(len(X))
        if predicted is None:
            predicted = self.model.h_batch(X, meas.blocks, attitude, R)
        r = meas.z - predicted
        for row in yaw_rows(meas.blocks):
            r[:, row] = (r[:, row] + math.pi) % (2.0 * math.pi) - math.pi
        r /= meas.std * self.params.likelihood_inflation
        if self.params.gps_likelihood == "student_t" and \
                "gps" in meas.blocks:
            g0 = block_rows(meas.blocks, "gps").start
            gps = r[:, g0:g0 + 3]
            nu = self.params.student_dof
            ll_gps = -0.5 * (nu + 1.0) * np.log1p(gps * gps / nu).sum(axis=1)
            r[:, g0:g0 + 3] = 0.0
            return -0.5 * np.einsum("ij,ij->i", r, r) + ll_gps
        return -0.5 * np.einsum("ij,ij->i", r, r)

    def innovation_nis(self, X, w, meas: Measurements, attitude=None):
        """(NIS, dof) of this tick's real measurements against the prior
        cloud: y = z - sum w h(X), S = weighted cov of h(X) + R (+ the
        bias variance on the GPS rows); the (3.15) pseudo-fix is left out.
        (nan, 0) when nothing was measured."""
        blocks, z, std = real_blocks(meas)
        if not blocks:
            return math.nan, 0
        zp = self.model.h_batch(X, blocks, attitude)
        extra = np.zeros(len(z))
        if self.gps_bias and "gps" in blocks:
            g0 = block_rows(blocks, "gps").start
            zp[:, g0:g0 + 3] += X[:, 12:15]
            extra[g0:g0 + 3] = w @ X[:, 15:18]
        zbar = w @ zp
        y = z - zbar
        for row in yaw_rows(blocks):
            y[row] = (y[row] + math.pi) % (2.0 * math.pi) - math.pi
        D = zp - zbar
        S = (D.T * w) @ D
        S.flat[::len(z) + 1] += (std * self.params.likelihood_inflation)**2 \
            + extra
        try:
            v = float(y @ np.linalg.solve(S, y))
        except np.linalg.LinAlgError:
            return math.nan, 0
        return v, len(z)

    def gps_test_ratio(self, X, w, z, std, gate_sigma: float) -> float:
        """The GPS fix's test ratio against the cloud (`gating`): y = z -
        sum w h_gps(X), S = the weighted spread of h_gps(X) + R (+ the
        bias variance with ``gps_bias``), as `innovation_nis` for the GPS
        block alone. The filter tests the cloud it holds, one step
        (10 ms) before the tick's prediction: the C kernel predicts and
        updates in one call."""
        zp = self.model.h_batch(X, ("gps",), None)
        extra = 0.0
        if self.gps_bias:
            zp = zp + X[:, 12:15]
            extra = w @ X[:, 15:18]
        zbar = w @ zp
        D = zp - zbar
        S = (D.T * w) @ D
        S.flat[::4] += (np.asarray(std) * self.params.likelihood_inflation
                        ) ** 2 + extra
        return test_ratio(np.asarray(z, float) - zbar, S, gate_sigma)

    def _gps_bias_update(self, X, meas: Measurements):
        """The GPS block through each particle's bias Kalman filter: its
        log-likelihood N(y; 0, P_b + R), and the filters updated (in
        place). Returns (log-likelihood, the other blocks)."""
        if "gps" not in meas.blocks:
            return np.zeros(len(X)), meas
        g0 = block_rows(meas.blocks, "gps").start
        z = meas.z[g0:g0 + 3]
        R = (meas.std[g0:g0 + 3] * self.params.likelihood_inflation) ** 2
        y = z - X[:, 0:3] - X[:, 12:15]
        P = X[:, 15:18]
        S = P + R
        ll = -0.5 * (y * y / S + np.log(S)).sum(axis=1)
        K = P / S
        X[:, 12:15] += K * y
        X[:, 15:18] = (1.0 - K) * P
        keep = [b for b in meas.blocks if b != "gps"]
        rows = np.r_[0:g0, g0 + 3:len(meas.z)]
        return ll, Measurements(tuple(keep), meas.z[rows], meas.std[rows],
                                meas.pseudo_fix)

    def update(self, X, w, meas: Measurements, k, attitude=None,
               attitude_std=None):
        """Weights (3.19)-(3.21), estimate (3.23), resampling (3.22).

        Returns ``(X, w, mean, cov, n_eff)``, ``n_eff`` before resampling.
        ``mean`` and ``cov`` are those of the 12-state.
        """
        self.last_nis = self.innovation_nis(X, w, meas, attitude)
        ll_gps = 0.0
        if self.gps_bias:
            ll_gps, meas = self._gps_bias_update(X, meas)
        logw = np.log(np.maximum(w, 1e-300)) + self.log_likelihood(
            X, meas, attitude) + ll_gps
        logw -= logw.max()
        w = np.exp(logw)
        w /= w.sum()
        if attitude is None:
            mean = w @ X[:, 0:12]
            # yaw: circular mean
            mean[8] = math.atan2(float(w @ np.sin(X[:, 8])),
                                 float(w @ np.cos(X[:, 8])))
            Xc = X[:, 0:12] - mean
            Xc[:, 8] = (Xc[:, 8] + math.pi) % (2.0 * math.pi) - math.pi
            cov = (Xc.T * w) @ Xc
        else:  # translational: the attitude is the IMU's, its noise given
            mean = np.empty(12)
            mean[0:6] = w @ X[:, 0:6]
            mean[6:12] = attitude
            Xc = X[:, 0:6] - mean[0:6]
            cov = np.zeros((12, 12))
            cov[0:6, 0:6] = (Xc.T * w) @ Xc
            cov[6:12, 6:12] = np.diag(attitude_std**2)
        n_eff = effective_sample_size(w)
        if n_eff < self.threshold:
            kernel = (self._kernel_moments(X, w) if self.params.honest
                      and self.params.kernel_bandwidth > 0 else None)
            idx = systematic_resample(w, self.uniforms.row(k)[1],
                                      self._grid)
            spread = None
            if self.params.roughening > 0:  # E: the spread before selection
                d = self.dim
                spread = X[:, 0:d].max(axis=0) - X[:, 0:d].min(axis=0)
            X = X[idx]
            w = np.full(self.n, 1.0 / self.n)
            if kernel is not None:
                self._regularise(X, k, *kernel)
            if spread is not None:
                self._roughen(X, k, spread)
        if attitude is None:
            X[:, 8] = (X[:, 8] + math.pi) % (2.0 * math.pi) - math.pi
        return X, w, mean, cov, n_eff

    def _kernel_moments(self, X, w):
        """Weighted mean and a square root of the covariance of the kernel
        columns, before selection (yaw wrapped in the full mode)."""
        cols = self.kernel_cols
        Y = X[:, cols]
        mu = w @ Y
        if not self.translational:
            mu[8] = math.atan2(float(w @ np.sin(Y[:, 8])),
                               float(w @ np.cos(Y[:, 8])))
        D = Y - mu
        if not self.translational:
            D[:, 8] = (D[:, 8] + math.pi) % (2.0 * math.pi) - math.pi
        C = (D.T * w) @ D
        C.flat[::len(cols) + 1] += 1e-12 + 1e-9 * np.diag(C)
        try:
            L = np.linalg.cholesky(C)
        except np.linalg.LinAlgError:
            L = np.diag(np.sqrt(np.maximum(np.diag(C), 0.0)))
        return mu, L

    def _regularise(self, X, k, mu, L):
        """Liu-West kernel on the resampled rows (in place): x <- a x +
        (1 - a) mu + h L n, a = sqrt(1 - h^2), so that the cloud keeps its
        weighted mean and covariance while its duplicates separate."""
        h = self.params.kernel_bandwidth
        a = math.sqrt(1.0 - h * h)
        cols = self.kernel_cols
        d = len(cols)
        win = self.n * d
        off = int(self.kernel_uniforms.row(k)[0] * (len(self.pool) - win))
        noise = self.pool[off:off + win].reshape(self.n, d)
        D = X[:, cols] - mu
        if not self.translational:
            D[:, 8] = (D[:, 8] + math.pi) % (2.0 * math.pi) - math.pi
        X[:, cols] = mu + a * D + h * (noise @ L.T)

    def _roughen(self, X, k, spread):
        """Jitter of std K E N^(-1/d) on the sampled states (in place)."""
        d = self.dim
        std = self.params.roughening * spread * self.n ** (-1.0 / d)
        # a second window of the pool, shifted by half the pool
        off = (int(self.uniforms.row(k)[0] * (len(self.pool) - self.window))
               + len(self.pool) // 2) % (len(self.pool) - self.window)
        X[:, 0:d] += std * self.pool[off:off + self.window].reshape(self.n, d)

    def step(self, X, w, thrust, gamma, meas, k, copy=True):
        """One tick: (X+, w+, mean, cov, n_eff). ``X`` is changed in place
        unless ``copy=False``, which leaves it alone (the reference then
        works on a copy) and may return views of the kernel's buffers,
        valid until the next call."""
        attitude = attitude_std = None
        if self.translational:
            attitude, attitude_std, meas = split_attitude(meas)
        done = self._try_native(X, w, thrust, attitude, attitude_std, meas,
                                k, copy)
        if done is not None:
            return done
        if not copy:
            X = X.copy()
        X = self.predict(X, thrust, gamma, k, attitude)
        return self.update(X, w, meas, k, attitude, attitude_std)


def real_blocks(meas: Measurements):
    """(blocks, z, std) without the (3.15) pseudo-fix."""
    if not getattr(meas, "pseudo_fix", False) or "gps" not in meas.blocks:
        return meas.blocks, meas.z, meas.std
    g0 = block_rows(meas.blocks, "gps").start
    blocks = tuple(b for b in meas.blocks if b != "gps")
    if g0 + 3 == len(meas.z):  # stacked last (the adapter's order)
        return blocks, meas.z[:g0], meas.std[:g0]
    rows = np.r_[0:g0, g0 + 3:len(meas.z)]
    return blocks, meas.z[rows], meas.std[rows]


class MarginalParticleFilterCore(ParticleFilterCore):
    """The honest translational PF: velocity sampled, position (and the GPS
    bias) Rao-Blackwellised (Schoen, Gustafsson, Nordlund 2005).

    Given the IMU attitude (translational mode), the position enters the
    model linearly: xi+ = xi + Ts xi_dot, the ultrasonic range is
    z / (cos phi cos theta), the barometer z, the GPS xi (+ b). So each
    particle carries its velocity (sampled, weighted by the optic flow) and
    a Kalman filter on (xi, b) per axis whose covariance is the same for
    every particle (the attitude is shared), kept once per axis in columns
    15:24 (Pxx, Pxb, Pbb, replicated per row). Columns 0:3 hold the
    particles' conditional position means, 12:15 their bias means.

    Why: sampling the position with N = 100 loses its spread. The flow
    likelihood reweights the velocity every tick; with tens of effective
    particles its sample correlation with the position is ~1/sqrt(N_eff)
    even when the true one is ~0, and each reweighting removes that
    spurious share of the position variance: measured on a hover with
    flow only, the position std stays at 1-2 cm (N = 100) or 5 cm
    (N = 1000) where the Kalman filter's dead-reckoning std reaches 14 cm
    in 30 s. The conditional Kalman filter keeps that variance exactly.

    The velocity path's own share of the position variance (the integral
    of the velocity error) is carried by the spread of the particles'
    means, which the same reweighting shrinks; ``Ts^2 Var_w(xi_dot)`` is
    therefore added to Pxx each tick (the velocity error's correlation
    time under 60 Hz flow is about one tick, so this is the white-velocity
    approximation of that share; slightly conservative where the spread
    survives).
    """

    def __init__(self, model: FusionModel, process_std: np.ndarray,
                 params: ParticleFilterParams, gps: GpsNoise | None = None,
                 use_native: bool = True):
        super().__init__(model, process_std, params, gps, use_native=False)
        self.columns = 24
        self.position_q = np.asarray(process_std, float)[0:3] ** 2
        self.vel_std = np.asarray(process_std, float)[3:6]
        if not self.gps_bias:
            self.bias_decay, self.bias_q = 1.0, np.zeros(3)
            self.bias_std0 = np.zeros(3)
        self.kernel_cols = np.r_[0:6, 12:15] if self.gps_bias else \
            np.arange(6)
        self.window = self.n * 3
        self._nonlinear = {}
        self._native_step = self._bind_native() if use_native else None

    def _native_params(self):
        """The kernel's ``p`` (see particle_filter_kernels.c, mpf_step);
        None for a 15-state model (the adapter's is the 12-state one)."""
        fusion = self.model
        if fusion.has_bias:
            return None
        return "mpf_step", np.r_[
            fusion.dt, fusion.mass, fusion.gravity, self.vel_std,
            self.position_q, self.bias_decay, self.bias_q, self.threshold,
            self.params.kernel_bandwidth, self.params.likelihood_inflation,
            1.0 if self.gps_bias else 0.0]

    def initial_particles(self, chi0, std0) -> np.ndarray:
        rng = np.random.default_rng([self.params.seed, 803])
        X = np.zeros((self.n, 24))
        X[:, 0:12] = chi0
        X[:, 3:12] += std0[3:12] * rng.standard_normal((self.n, 9))
        X[:, 15:18] = np.asarray(std0[0:3], float) ** 2
        X[:, 21:24] = self.bias_std0 ** 2
        return X

    def predict(self, X, thrust, gamma, k, attitude=None, w=None):
        if attitude is None:  # no IMU sample: keep the last attitude
            attitude = X[0, 6:12].copy()
        vel_var = np.zeros(3)
        if w is not None:
            v = X[:, 3:6]
            vel_var = w @ (v - w @ v) ** 2
        self.model.f_translational_batch(X, thrust, attitude)
        X[:, 3:6] += self.vel_std * self.process_noise(k)
        a = self.bias_decay
        dt = self.model.dt
        X[:, 12:15] *= a
        pxx = X[0, 15:18] + self.position_q + dt * dt * vel_var
        pxb = a * X[0, 18:21]
        pbb = a * a * X[0, 21:24] + self.bias_q
        X[:, 15:18], X[:, 18:21], X[:, 21:24] = pxx, pxb, pbb
        return X

    @staticmethod
    def _linear_update(X, axis, h0, h1, z, r_var):
        """One scalar measurement z = h0 xi_axis + h1 b_axis + v of every
        particle's Kalman filter (in place); its log-likelihood."""
        pxx, pxb, pbb = X[0, 15 + axis], X[0, 18 + axis], X[0, 21 + axis]
        ph0 = h0 * pxx + h1 * pxb  # (P h)_x
        ph1 = h0 * pxb + h1 * pbb  # (P h)_b
        S = h0 * ph0 + h1 * ph1 + r_var
        y = z - h0 * X[:, axis]
        if h1:  # the bias's terms, skipped where they are zero
            y -= h1 * X[:, 12 + axis]
        k0, k1 = ph0 / S, ph1 / S
        X[:, axis] += k0 * y
        if k1:
            X[:, 12 + axis] += k1 * y
        X[:, 15 + axis] = pxx - k0 * ph0
        X[:, 18 + axis] = pxb - k0 * ph1
        X[:, 21 + axis] = pbb - k1 * ph1
        return -0.5 * (y * y / S + math.log(S))

    def _nonlinear_rows(self, blocks):
        """(the blocks other than range, baro, GPS, their rows in the
        stacked z), memoised per block tuple."""
        hit = self._nonlinear.get(blocks)
        if hit is None:
            rest, rows, row = [], [], 0
            for b in blocks:
                if b not in ("range", "baro", "gps"):
                    rest.append(b)
                    rows.extend(range(row, row + BLOCK_SIZE[b]))
                row += BLOCK_SIZE[b]
            hit = (tuple(rest), np.array(rows, dtype=int))
            self._nonlinear[blocks] = hit
        return hit

    def _linear_rows(self, blocks, attitude):
        """(row, axis, h0, h1) of the linear blocks in the stacked z."""
        rows, row = [], 0
        c = 1.0
        if attitude is not None:
            c = 1.0 / (math.cos(attitude[0]) * math.cos(attitude[1]))
        for b in blocks:
            if b == "range":
                rows.append((row, 2, c, 0.0))
            elif b == "baro":
                rows.append((row, 2, 1.0, 0.0))
            elif b == "gps":
                h1 = 1.0 if self.gps_bias else 0.0
                rows += [(row + i, i, 1.0, h1) for i in range(3)]
            row += BLOCK_SIZE[b]
        return rows

    def innovation_nis(self, X, w, meas: Measurements, attitude=None, *,
                       R=None, lin=None, with_prediction=False):
        """(NIS, dof) as the base's, the linear rows' Kalman variance
        added. ``R``: the attitude's rotation matrix, ``lin``: the
        `_linear_rows` of ``meas.blocks`` (when the caller has them);
        ``with_prediction`` also returns the predicted measurements of the
        real blocks, (N, m) (None when there is none)."""
        blocks, z, std = real_blocks(meas)
        if not blocks:
            return (math.nan, 0, None) if with_prediction else (math.nan, 0)
        zp = self.model.h_batch(X, blocks, attitude, R)
        if lin is None:
            lin = self._linear_rows(blocks, attitude)
        extra = np.zeros(len(z))
        m = len(z)
        for row, axis, h0, h1 in lin:
            if row >= m:  # the (3.15) pseudo-fix, stacked last
                continue
            if h1:
                zp[:, row] += X[:, 12 + axis]
            pxx, pxb, pbb = X[0, 15 + axis], X[0, 18 + axis], \
                X[0, 21 + axis]
            extra[row] = h0 * h0 * pxx + 2 * h0 * h1 * pxb + h1 * h1 * pbb
        zbar = w @ zp
        y = z - zbar
        D = zp - zbar
        S = (D.T * w) @ D
        S.flat[::len(z) + 1] += std ** 2 + extra
        try:
            nis = float(y @ np.linalg.solve(S, y)), len(z)
        except np.linalg.LinAlgError:
            nis = math.nan, 0
        return (*nis, zp) if with_prediction else nis

    def update(self, X, w, meas: Measurements, k, attitude=None,
               attitude_std=None):
        R = None
        if attitude is not None:
            R = rotation_matrix(float(attitude[0]), float(attitude[1]),
                                float(attitude[2]))
        lin = self._linear_rows(meas.blocks, attitude)
        *self.last_nis, zp = self.innovation_nis(
            X, w, meas, attitude, R=R, lin=lin, with_prediction=True)
        self.last_nis = tuple(self.last_nis)
        ll = np.zeros(self.n)
        flow_first = meas.blocks[0:1] == ("flow",)
        if lin:
            for row, axis, h0, h1 in lin:
                ll += self._linear_update(X, axis, h0, h1, meas.z[row],
                                          meas.std[row] ** 2)
            rest, rows = self._nonlinear_rows(meas.blocks)
            meas = Measurements(rest, meas.z[rows], meas.std[rows])
        if meas.blocks:
            predicted = None
            if (meas.blocks == ("flow",) and flow_first and zp is not None
                    and R is not None):
                # the flow rows of the NIS's prediction: the linear updates
                # left the velocities as they were, so h is the same
                predicted = zp[:, 0:2]
            ll += self.log_likelihood(X, meas, attitude, R=R,
                                      predicted=predicted)
        logw = np.log(np.maximum(w, 1e-300)) + ll
        logw -= logw.max()
        w = np.exp(logw)
        w /= w.sum()
        mean = np.empty(12)
        mean[0:6] = w @ X[:, 0:6]
        mean[6:12] = attitude if attitude is not None else X[0, 6:12]
        Xc = X[:, 0:6] - mean[0:6]
        cov = np.zeros((12, 12))
        cov[0:6, 0:6] = (Xc.T * w) @ Xc
        cov.flat[0:27:13] += X[0, 15:18]  # the diagonal of cov[0:3, 0:3]
        if attitude_std is not None:  # the diagonal of cov[6:12, 6:12]
            cov.flat[78::13] = attitude_std ** 2
        n_eff = effective_sample_size(w)
        if n_eff < self.threshold:
            kernel = (self._kernel_moments(X, w)
                      if self.params.kernel_bandwidth > 0 else None)
            idx = systematic_resample(w, self.uniforms.row(k)[1],
                                      self._grid)
            X = X[idx]
            w = np.full(self.n, 1.0 / self.n)
            if kernel is not None:
                self._regularise(X, k, *kernel)
        return X, w, mean, cov, n_eff

    def step(self, X, w, thrust, gamma, meas, k, copy=True):
        """As `ParticleFilterCore.step`."""
        attitude, attitude_std, meas = split_attitude(meas)
        done = self._try_native(X, w, thrust, attitude, attitude_std, meas,
                                k, copy)
        if done is not None:
            return done
        if not copy:
            X = X.copy()
        X = self.predict(X, thrust, gamma, k, attitude, w)
        return self.update(X, w, meas, k, attitude, attitude_std)

    def bias_mean(self, X, w):
        return w @ X[:, 12:15]


def make_core(model: FusionModel, process_std, params: ParticleFilterParams,
              gps: GpsNoise | None = None) -> ParticleFilterCore:
    """The honest translational PF is the marginal (Rao-Blackwellised)
    one; the literal preset and the full mode sample every state."""
    if params.honest and params.state == "translational":
        return MarginalParticleFilterCore(model, process_std, params, gps)
    return ParticleFilterCore(model, process_std, params, gps)


def split_attitude(meas: Measurements):
    """(IMU Phi and Phi_dot, their std, the other blocks); (None, None,
    meas) when the IMU sample is missing (the full model is used then)."""
    if meas.blocks[0:2] == ("rpy", "rates"):  # the adapter's order
        return (meas.z[0:6], meas.std[0:6],
                Measurements(meas.blocks[2:], meas.z[6:], meas.std[6:],
                             meas.pseudo_fix))
    if "rpy" not in meas.blocks or "rates" not in meas.blocks:
        return None, None, meas
    keep, z, std, row, att, att_std = [], [], [], 0, {}, {}
    for b in meas.blocks:
        n = BLOCK_SIZE[b]
        if b in ("rpy", "rates"):
            att[b] = meas.z[row:row + n]
            att_std[b] = meas.std[row:row + n]
        else:
            keep.append(b)
            z.append(meas.z[row:row + n])
            std.append(meas.std[row:row + n])
        row += n
    rest = Measurements(tuple(keep), np.concatenate(z) if z else np.zeros(0),
                        np.concatenate(std) if std else np.zeros(0),
                        meas.pseudo_fix)
    return (np.concatenate([att["rpy"], att["rates"]]),
            np.concatenate([att_std["rpy"], att_std["rates"]]), rest)


class ParticleFilter(FusionEstimatorSystem):
    """The thesis's PF as a Drake system; particles and weights in state.

    Extra outputs ``effective_sample_size`` (1): N_eff (3.22) of the last
    tick, before any resampling; ``gps_bias`` (3): the weighted mean GPS
    bias (zeros without ``pf.gps_bias``). With ``pf.gps_bias`` the filter
    uses real fixes only (as the bias EKF: the bias model carries the
    position between fixes), ``noise.gps`` must be the receiver's white std
    and ``gps`` its `GpsNoise` (bias std and time).
    """

    def __init__(self, *, model: FusionModel, noise: MeasurementNoise,
                 params: FusionParams = FusionParams(),
                 pf: ParticleFilterParams = ParticleFilterParams(),
                 initial_state, gps: GpsNoise | None = None):
        if model.has_bias:
            raise ValueError("ParticleFilter uses the 12-state model")
        self.pf = pf
        if pf.gps_bias:
            params = dataclasses.replace(params, gps_between_fixes="skip")
        self.core = make_core(model, pf.process_std(params), pf, gps)
        super().__init__(model=model, noise=noise, params=params,
                         initial_state=initial_state)
        self.DeclareVectorOutputPort(
            "gps_bias", 3, self._calc_bias,
            prerequisites_of_calc={self.xd_ticket()})

    def _declare_filter_state(self):
        X0 = self.core.initial_particles(self.chi0,
                                         self.params.initial_std())
        self._X = self.DeclareDiscreteState(X0.ravel())
        self._w = self.DeclareDiscreteState(
            np.full(self.pf.particles, 1.0 / self.pf.particles)
        )
        self._neff = self.DeclareDiscreteState([float(self.pf.particles)])
        self._scalars = np.zeros(3)  # n_eff, NIS, dof: set_value's source
        self.DeclareStateOutputPort("effective_sample_size", self._neff)
        self._gate = declare_gps_gate(self)  # uavlab.systems.estimators.gating
        self._gate_next = np.zeros(4)  # its GroupWriter source

    def _gate_gps(self, discrete_state, state, X, w, z, std, *,
                  staged: bool = False) -> bool:
        """Whether the fix (z, std) passes the gate; the gate's state
        written (`gating`), or with ``staged`` put in its GroupWriter
        source."""
        ratio = self.core.gps_test_ratio(X, w, z, std,
                                         self.params.gate_sigma)
        rejected = 1.0 if (ratio > 1.0
                           and gate_may_reject(state, self._gate)) else 0.0
        if staged:
            next_gps_gate(state.value(self._gate), ratio, rejected,
                          self._gate_next)
        else:
            write_gps_gate(discrete_state, state, self._gate, ratio,
                           rejected)
        return not rejected

    def _particles(self, context):
        return context.get_discrete_state(self._X).value().reshape(
            self.pf.particles, self.core.columns)

    def _calc_bias(self, context, output):
        if not self.core.gps_bias:
            output.SetFromVector(np.zeros(3))
            return
        w = context.get_discrete_state(self._w).value()
        output.SetFromVector(w @ self._particles(context)[:, 12:15])

    def _native_spec(self):
        core = self.core
        if core._native_step is None:
            return None
        out = core._nout
        self._nX_flat = core._nX.reshape(-1)
        # the gather's blocks into the adapter's buffers, packed into the
        # kernel's input by fusion_pf_input; the outputs read its mean and
        # covariance (thesis order)
        return dict(tg=np.zeros(4), codes=np.zeros(8), z=np.zeros(16),
                    std=np.zeros(16), chi=out[0:12], P=out[12:156], n=12,
                    pf_in=core._nin,
                    groups={self._X: self._nX_flat, self._w: core._nw,
                            self._neff: self._scalars[0:1],
                            self._nis: self._scalars[1:3],
                            self._gate: self._gate_next})

    def _native_step(self, context, discrete_state, state) -> bool:
        """`_step` through `ParticleFilterCore._try_native`'s kernel call
        on the gathered buffers; False (nothing written) without the IMU
        attitude (the Python filter runs then)."""
        flags = self._native_pf_input()
        if flags < 0:
            return False
        core = self.core
        k = int(state.value(self._tick)[0])
        self._nX_flat[:] = state.value(self._X)
        core._nw[:] = state.value(self._w)
        staged = self._writer is not None
        if staged:  # the gate as it was, unless a fix is tested below
            self._gate_next[:] = state.value(self._gate)
        if flags & 8 and not flags & 16 and self.params.gate_sigma > 0:
            # the fix: the last 3 of the in's z (from 14) and std (from 21)
            m, inp = int(self._info[1]), core._nin
            if not self._gate_gps(discrete_state, state, core._nX, core._nw,
                                  inp[5 + m:8 + m], inp[12 + m:15 + m],
                                  staged=staged):
                flags &= ~8
        u = core.uniforms.row(k)
        core._nin[13] = u[1]
        pool = len(core.pool)
        off = int(u[0] * (pool - core.window))
        koff = int(core.kernel_uniforms.row(k)[0]
                   * (pool - core._nkernel_win))
        core._native_step(core.n, flags, off, koff)
        out = core._nout
        dof = int(out[158])
        core.last_nis = (float(out[157]), dof) if dof else (math.nan, 0)
        # a finite sum: every entry finite (else each is asked)
        if not (math.isfinite(out[0:12].sum() + core._nw.sum())
                or (np.isfinite(out[0:12]).all()
                    and np.isfinite(core._nw).all())):
            # never poison the state: particles, weights, estimate kept
            discrete_state.set_value(self._nis, np.array([math.nan, 0.0]))
            if staged:
                discrete_state.set_value(self._gate, self._gate_next)
            return HELD
        value, dof = core.last_nis
        sc = self._scalars
        sc[0], sc[1], sc[2] = float(out[156]), value, dof
        if self._writer is None:
            discrete_state.set_value(self._X, self._nX_flat)
            discrete_state.set_value(self._w, core._nw)
            discrete_state.set_value(self._neff, sc[0:1])
            discrete_state.set_value(self._nis, sc[1:3])
        self._write_native(discrete_state)  # the writer: `_update`
        return True

    def _step(self, context, discrete_state, thrust, gamma, meas):
        k = int(context.get_discrete_state(self._tick).GetAtIndex(0))
        X = self._particles(context)
        w = context.get_discrete_state(self._w).value()
        rows = gps_rows(meas) if self.params.gate_sigma > 0 else None
        if rows is not None and not self._gate_gps(
                discrete_state, context.get_discrete_state(), X, w,
                meas.z[rows], meas.std[rows]):
            meas = without_gps(meas)
        # copy=False: X is left alone, the results are copied into the
        # state below (no array allocated for them)
        X_new, w_new, mean, cov, n_eff = self.core.step(
            X, w, thrust, gamma, meas, k, copy=False)
        if not (np.isfinite(mean).all() and np.isfinite(w_new).all()):
            # never poison the state: keep particles, weights, estimate
            discrete_state.set_value(self._nis, np.array([math.nan, 0.0]))
            est = context.get_discrete_state(self._est).value()
            cov = context.get_discrete_state(self._cov).value()
            idx = np.ix_(THESIS_FROM_PLANT, THESIS_FROM_PLANT)
            return to_thesis_order(est), cov.reshape(12, 12)[idx]
        discrete_state.set_value(self._X, X_new.ravel())
        discrete_state.set_value(self._w, w_new)
        value, dof = self.core.last_nis
        out = self._scalars
        out[0], out[1], out[2] = n_eff, value, dof
        discrete_state.set_value(self._neff, out[0:1])
        discrete_state.set_value(self._nis, out[1:3])
        return mean, cov
