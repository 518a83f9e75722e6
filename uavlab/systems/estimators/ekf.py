"""Extended Kalman filter data fusion, (3.5)-(3.15).

The state (3.11), the process (3.13) and the measurement (3.12) are those of
:mod:`uavlab.systems.estimators.fusion_model`; the GPS is modelled as white noise
of the receiver's declared total std, and between fixes and in outages the
position is updated by dead reckoning (3.15), as in the thesis.

``EkfCore`` is the plain numpy filter (predict/update on arrays, usable and
benchmarkable without a diagram); ``ExtendedKalmanFilter`` the Drake
adapter (ports in :mod:`uavlab.systems.estimators.fusion_system`). A whole tick
(``EkfCore.tick``: predict, update, NIS) runs the native kernel
``ekf_kernel.c`` (`uavlab.systems.native`) when it is available: the numpy
reference's algorithm, its sums in a fixed order instead of BLAS's, so the
same result to round-off (~1e-14 relative on random inputs, tests bound it
at 1e-12; gps-fusion's metrics move by < 1e-5 relative), not the same bits;
``UAVLAB_NATIVE=0`` or no compiler runs the reference.

Gating (issue 26): before the update a GPS fix (not the (3.15)
pseudo-fix) passes an innovation test, `gps_test_ratio` (in C:
``gps_test_ratio`` of ekf_kernel.c, the same formula), and is left out of
the update when its test ratio exceeds 1. The filters output the last
fix's test ratio, whether it was rejected, the rejections so far and in a
row (``gps_gate``, `uavlab.systems.estimators.gating`).
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np

from uavlab.systems import native
from uavlab.systems.estimators.fusion_model import (
    FusionModel,
    MeasurementNoise,
    ekf_predict,
    ekf_update,
    without_block,
    yaw_rows,
)
from uavlab.systems.estimators.fusion_system import (
    FusionEstimatorSystem,
    FusionParams,
    Measurements,
    gaussian_nis,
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

KERNEL_MAX_STATES = 15  # ekf_kernel.c's NMAX


def gps_test_ratio(model: FusionModel, prior, z_gps, std_gps,
                   gate_sigma: float) -> float:
    """The GPS fix's test ratio at the prior (chi-, P-): NIS / gate^2 with
    NIS = y^T S^-1 y, y = z - h_gps(chi-), S = H P- H^T + R of the GPS
    block alone (PX4 EKF2's innovation test ratio; reject when > 1). NaN
    when S is singular (the fix is then kept)."""
    chi_p, P_p = prior
    z_pred, H = model.h(chi_p, ("gps",))
    S = H @ P_p @ H.T
    S.flat[::4] += np.asarray(std_gps, float) ** 2
    return test_ratio(np.asarray(z_gps, float) - z_pred, S, gate_sigma)


def gate_gps(model: FusionModel, prior, meas: Measurements,
             gate_sigma: float, may_reject: bool = True):
    """(meas, test ratio, rejected): ``meas`` without its GPS fix when the
    fix fails `gps_test_ratio` (and ``may_reject``: `gating`'s
    rejections-in-a-row rule); the ratio NaN without a fix (or the
    pseudo-fix) or with the gate off (``gate_sigma`` 0)."""
    rows = gps_rows(meas) if gate_sigma > 0 else None
    if rows is None:
        return meas, math.nan, False
    ratio = gps_test_ratio(model, prior, meas.z[rows], meas.std[rows],
                           gate_sigma)
    if not (ratio > 1.0 and may_reject):
        return meas, ratio, False
    return without_gps(meas), ratio, True
KERNEL = Path(__file__).with_name("ekf_kernel.c")
BLOCK_CODE = {"rpy": 0, "rates": 1, "flow": 2, "range": 3, "baro": 4,
              "gps": 5}


class EkfCore:
    """Predict (3.5)-(3.7) and update (3.8)-(3.10) on a FusionModel.

    The update (Joseph form, symmetrised) uses the ultrasonic range only
    where its flat-ground model z / (cos phi cos theta) of (3.12) can hold
    at the prior: the ground below (z > 0), within the sonar's beam
    (tilt under ``range_max_tilt``, past which the sensor flags its own
    readings invalid) and within its reach (a predicted range under twice
    ``range_max``). Elsewhere the block is left out: its Jacobian
    (z sin phi / (cos^2 phi cos theta), ...) grows without bound there, and
    one such update gave the attitude a variance of ~1e-17 against a
    largest eigenvalue of 0.6, a covariance numerically singular (an
    eigenvalue of -1.8e-20 after 300 s of a run away estimate in
    ``test_covariance_stays_symmetric_positive_definite_over_a_long_run``):
    information no sonar can give, not round-off of the update. Q (every
    state, `ekf_process_noise`) keeps the predicted covariance positive.
    """

    def __init__(self, model: FusionModel, Q_diag: np.ndarray,
                 range_max_tilt: float = math.radians(40.0),
                 range_max: float = 6.45, use_native: bool = True,
                 gps_gate_sigma: float = 0.0):
        self.model = model
        self.gps_gate_sigma = float(gps_gate_sigma)
        # the last tick's GPS test: (test ratio, 1 if rejected); whether
        # this tick's may reject (the adapter's rejections-in-a-row rule)
        self.gate = (math.nan, 0.0)
        self.gate_may_reject = True
        self.Q = np.diag(Q_diag)
        self._range_cos = math.cos(range_max_tilt)
        self._range_reach = 2.0 * range_max
        self._kernel = None
        # the kernel's matrices are fixed-size (NMAX 15 states, ekf_kernel.c)
        fits = model.n <= KERNEL_MAX_STATES
        lib = native.load(KERNEL) if use_native and fits else None
        if lib is not None:
            self._bind(lib, np.asarray(Q_diag, float))

    def _bind(self, lib, q_diag):
        """`tick`'s kernel on preallocated buffers (ekf_kernel.c)."""
        n, m = self.model.n, self.model
        # mass, gravity, dt, bias_decay, range_cos, range_reach, T, gamma,
        # the GPS gate
        self._p = np.array([m.mass, m.gravity, m.dt, m.bias_decay,
                            self._range_cos, self._range_reach,
                            0.0, 0.0, 0.0, 0.0, self.gps_gate_sigma, 0.0])
        self._q = q_diag.copy()
        self._codes = np.zeros(8)
        self._z, self._std = np.zeros(16), np.zeros(16)
        self._chi, self._P = np.zeros(n), np.zeros(n * n)
        self._chi_out, self._P_out = np.zeros(n), np.zeros(n * n)
        self._out = np.zeros(5)
        self._blocks = ()
        self._kernel = native.bind(
            lib, "ekf_tick",
            [self._p, self._q, self._codes, self._z, self._std, self._chi,
             self._P, self._chi_out, self._P_out, self._out],
            [ctypes.c_int] * 3, restype=ctypes.c_int)

    @property
    def native(self) -> bool:
        """True when `tick` runs the C kernel."""
        return self._kernel is not None

    def usable(self, chi, meas: Measurements) -> Measurements:
        """``meas`` without the range block where the sonar cannot see the
        flat ground at ``chi`` (see the class docstring)."""
        if "range" not in meas.blocks:
            return meas
        c = math.cos(chi[6]) * math.cos(chi[7])
        if 0.0 < chi[2] <= self._range_reach * c and c >= self._range_cos:
            return meas
        return without_block(meas, "range")

    def predict(self, chi, P, thrust, gamma):
        return ekf_predict(chi, P, self.model, thrust, gamma, self.Q)

    def update(self, chi, P, meas: Measurements, predicted=None):
        """``predicted``: (z-, H) of ``meas.blocks`` at ``chi``, when the
        caller has them (`model.h`)."""
        valid = self.usable(chi, meas)
        if valid is not meas:
            meas, predicted = valid, None
        if not meas.blocks:
            return chi, P
        z_pred, H = (self.model.h(chi, meas.blocks) if predicted is None
                     else predicted)
        chi_new, P_new, _ = ekf_update(chi, P, meas.z, z_pred, H,
                                       meas.std**2, yaw_rows(meas.blocks))
        chi_new[8] = math.remainder(chi_new[8], 2.0 * math.pi)
        return chi_new, P_new

    def step(self, chi, P, thrust, gamma, meas: Measurements):
        chi, P = self.predict(chi, P, thrust, gamma)
        return self.update(chi, P, meas)

    def tick(self, chi, P, thrust, gamma, meas: Measurements, copy=True):
        """One filter tick: (chi+, P+, [NIS, dof]), the NIS of the real
        blocks at the prior (`gaussian_nis`); chi+, P+ None when not
        finite (the caller keeps its state). The native kernel when
        loaded, else (and where S is not numerically positive definite)
        `tick_reference`. ``copy=False``: chi+, P+ may be views of the
        kernel's buffers, valid until the next call (the adapter copies
        them into its state at once)."""
        if self._kernel is not None:
            n, m = len(chi), len(meas.z)
            self._chi[:] = chi
            self._P[:] = P.ravel()
            self._z[:m] = meas.z
            self._std[:m] = meas.std
            if meas.blocks != self._blocks:  # the codes of a new block set
                self._blocks = tuple(meas.blocks)
                self._codes[:len(meas.blocks)] = [BLOCK_CODE[b]
                                                  for b in meas.blocks]
            p = self._p
            p[6] = thrust
            p[7:10] = gamma
            p[11] = 0.0 if self.gate_may_reject else 1.0
            rc = self._kernel(n, len(meas.blocks), int(meas.pseudo_fix))
            nis = [float(self._out[0]), float(self._out[1])]
            if rc != -1:
                self.gate = (float(self._out[3]), float(self._out[4]))
            if rc == 0:
                if not copy:
                    return self._chi_out, self._P_out.reshape(n, n), nis
                return (self._chi_out.copy(),
                        self._P_out.reshape(n, n).copy(), nis)
            if rc == 1:
                return None, None, nis
        return self.tick_reference(chi, P, thrust, gamma, meas)

    def tick_reference(self, chi, P, thrust, gamma, meas: Measurements):
        """`tick` in numpy (the kernel's reference)."""
        prior = self.predict(chi, P, thrust, gamma)
        meas = self.usable(prior[0], meas)
        meas, ratio, rejected = gate_gps(self.model, prior, meas,
                                         self.gps_gate_sigma,
                                         self.gate_may_reject)
        self.gate = (ratio, 1.0 if rejected else 0.0)
        # one h(chi-) serves the NIS and the update when no pseudo-fix
        predicted = (self.model.h(prior[0], meas.blocks)
                     if meas.blocks and not meas.pseudo_fix else None)
        nis = gaussian_nis(self.model, prior, meas, predicted)
        chi_new, P_new = self.update(*prior, meas, predicted)
        if not math.isfinite(float(chi_new.sum()) + float(P_new.sum())):
            return None, None, nis
        return chi_new, P_new, nis


def ekf_process_noise(params: FusionParams) -> np.ndarray:
    """Q diagonal (12) of the kinematic states, per step."""
    return params.process_noise_std() ** 2


class ExtendedKalmanFilter(FusionEstimatorSystem):
    """The thesis's EKF (3.5)-(3.15) as a Drake system (ports: see base).

    ``model`` without bias states; ``noise.gps`` the receiver's total std.
    """

    def __init__(self, *, model: FusionModel, noise: MeasurementNoise,
                 params: FusionParams = FusionParams(), initial_state):
        self.core = EkfCore(model, self._q_diag(model, params),
                            noise.range_max_tilt, noise.range_max,
                            gps_gate_sigma=params.gate_sigma)
        super().__init__(model=model, noise=noise, params=params,
                         initial_state=initial_state)

    def _q_diag(self, model, params):
        return ekf_process_noise(params)

    def _initial_filter(self):
        P0 = np.diag(self.params.initial_std() ** 2)
        return self.chi0.copy(), P0

    def _declare_filter_state(self):
        chi0, P0 = self._initial_filter()
        self._chi = self.DeclareDiscreteState(chi0)
        self._P = self.DeclareDiscreteState(P0.ravel())
        self._gate = declare_gps_gate(self)  # uavlab.systems.estimators.gating
        self._gate_next = np.zeros(4)  # its GroupWriter source

    def _write_gate(self, discrete_state, state):
        write_gps_gate(discrete_state, state, self._gate, *self.core.gate)

    def _native_spec(self):
        core = self.core
        if not core.native:
            return None
        # the gather writes T, Gamma_bar and the blocks into the kernel's
        # own inputs; the outputs read its results
        return dict(tg=core._p[6:10], codes=core._codes, z=core._z,
                    std=core._std, chi=core._chi_out, P=core._P_out,
                    n=self.model.n,
                    groups={self._nis: core._out[0:2],
                            self._chi: core._chi_out, self._P: core._P_out,
                            self._gate: self._gate_next})

    def _native_step(self, context, discrete_state, state) -> bool:
        """`_step` on the gathered buffers (`EkfCore.tick`'s kernel call);
        False (nothing written) where the kernel passes the tick to the
        numpy reference."""
        core = self.core
        core._chi[:] = state.value(self._chi)
        core._P[:] = state.value(self._P)
        core._blocks = None  # the codes buffer holds the gather's blocks
        core._p[11] = 0.0 if gate_may_reject(state, self._gate) else 1.0
        info = self._info
        rc = core._kernel(self.model.n, int(info[0]), int(info[2]))
        if rc == -1:
            return False
        core.gate = (float(core._out[3]), float(core._out[4]))
        if self._writer is not None:  # the sources: nis, chi/P_out, gate
            if rc != 0:  # not finite: the state kept, its outputs
                core._chi_out[:] = core._chi
                core._P_out[:] = core._P
            next_gps_gate(state.value(self._gate), *core.gate,
                          self._gate_next)
            self._write_native(discrete_state)
            return True
        discrete_state.set_value(self._nis, core._out[0:2])
        self._write_gate(discrete_state, state)
        if rc == 0:
            discrete_state.set_value(self._chi, core._chi_out)
            discrete_state.set_value(self._P, core._P_out)
        else:  # not finite: the state is kept, the outputs of the old one
            core._chi_out[:] = core._chi
            core._P_out[:] = core._P
        self._write_native(discrete_state)
        return True

    def _step(self, context, discrete_state, thrust, gamma, meas):
        n = self.model.n
        chi = context.get_discrete_state(self._chi).value()
        P = context.get_discrete_state(self._P).value().reshape(n, n)
        self.core.gate_may_reject = gate_may_reject(
            context.get_discrete_state(), self._gate)
        chi_new, P_new, nis = self.core.tick(chi, P, thrust, gamma, meas,
                                             copy=False)
        discrete_state.set_value(self._nis, np.array(nis))
        self._write_gate(discrete_state, context.get_discrete_state())
        if chi_new is None:
            chi_new, P_new = chi, P  # never poison the state
        discrete_state.set_value(self._chi, chi_new)
        discrete_state.set_value(self._P, P_new.ravel())
        return chi_new[:12], P_new[:12, :12]
