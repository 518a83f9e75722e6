"""Drake adapter shared by the chapter-3 estimators (EKF, bias EKF, PF).

It owns the ports, the measurement bookkeeping and the GPS position update
(3.15); the filters supply only their state and one step.

Each tick (``rate_hz``, at ``phase_s`` after the sensors' ticks so that the
200 Hz IMU sample is fresh) the adapter gathers the blocks of (3.12):
IMU attitude and Euler rates every tick; optic flow, ultrasonic range and
barometer when a new sample arrived (its value changed) and is finite (and
flagged valid); the GPS when a new valid fix arrived. Between fixes and
while the GPS is lost, ``gps_between_fixes = "dead_reckoning"`` feeds the
pseudo-fix of (3.15), xi_GPS,k = xi_GPS,k-n + n Ts xi_dot, accumulated one
step at a time with the estimated velocity (the thesis's filters);
``"skip"`` uses real fixes only. NaN inputs are skipped: they never reach
the filter state.

.. pydrake_system::
    name: FusionEstimator
    input_ports:
    - thrust_torque (optional: hover thrust when unconnected)
    - imu_rpy
    - imu_euler_rates
    - optic_flow
    - altitude
    - altitude_valid (optional)
    - barometer (optional)
    - position_fix
    - position_fix_valid
    - sensor_readings (optional: the first seven inputs stacked, then
      whether altitude_valid and barometer exist)
    output_ports:
    - estimated_state
    - state_std
    - valid
    - position
    - covariance
    - nis

The port names and the first three outputs are the estimator contract of
:mod:`uavlab.systems.estimators.contract`; ``position_fix`` is the GPS fix of ch. 3
(or any absolute world position: motion capture, the visual chain).

``nis`` (2): the normalised innovation squared of the tick's real
measurements (the (3.15) pseudo-fix excluded) and its degrees of freedom,
[nan, 0] when nothing was measured; chi2(dof) for a consistent filter
(`uavlab.consistency` checks it when a run logs it as ``<est>_nis``).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.estimators.fusion_model import (
    PLANT_FROM_THESIS,
    FusionModel,
    MeasurementNoise,
    to_thesis_order,
    yaw_rows,
)
from uavlab.systems.sensors.noise import nonnegative, positive

# the native gather and outputs (fusion_kernel.c); the filters' own kernels
# take the tick in between
KERNEL = Path(__file__).with_name("fusion_kernel.c")


@dataclass(frozen=True)
class FusionParams:
    """Tuning shared by the fusion filters (rate, process noise, initial
    spread); every registered estimator of `uavlab.blocks.estimators` reads it.

    Process noise is continuous white noise on the accelerations that the
    model (3.13) misses (the unknown wind w, the attitude loop); the
    measurement noise is not here: it comes from the sensor models.

    ``rate_hz``: the thesis gives no filter rate. 100 Hz is the default
    because the indoor loops (the PD (5.13) and the sliding mode on the
    AR.Drone, 100 Hz, ch. 2.2.1) read the estimate at that rate: on
    tracking (``estimator=ekf``, 60 s, seed 0) 50 Hz raised the RMSE from
    2.24 to 2.54 cm and the position NEES from 3.61 (inside its band) to
    4.81 (outside). gps-fusion runs 50 Hz instead (its ``fusion``
    default, `uavlab.scenarios.gps_fusion`: the RMSEs within a few per cent at
    ~40 % less time).

    ``initial_position_std``: 0.05 m, the take-off point known to 5 cm
    (gps-fusion's pad; indoors the drone starts where the motion capture
    or the reference puts it): a 0.5 m prior made every gps-fusion filter's
    early NEES far below its band; on tracking 0.05 and 0.5 gave the same
    metrics to four digits.

    ``angular_accel_noise_std``: Gamma_bar = tau/J (3.14) held over one
    filter step misses the attitude loop's torque changes inside the step
    (a 150 Hz PD against a 50-100 Hz filter) and the IMU sample's age at
    the tick. Measured on gps-fusion seeds 0-9
    (``bench/consistency_tuning.py``): with 0.5 the Euler-rate innovations
    were ~3x their predicted std (that block's NIS/dof ~10, the EKFs' whole
    NIS/dof 3.6); 1.6 brings it to ~1.

    ``gps_gate``: the innovation gate of a GPS fix in the EKFs and the
    PF, ``always``, ``never`` or ``profile`` (the blocks resolve it: on with
    ``sensors.profile=realistic``, off with the thesis's, where it would
    change the bias EKF's log: it rejects 2 multipath fixes in gps-fusion's
    first 20 s; a system left with ``profile`` has it off).
    ``gps_gate_sigma``: its size [sigma] (PX4 EKF2's EKF2_GPS_P_GATE
    default, 5); a fix whose test ratio NIS / gate^2 exceeds 1 is rejected
    (`ekf.gps_test_ratio`).
    """

    rate_hz: float = 100.0  # filter ticks per second, see the doc [Hz]
    phase_s: float = 0.0025  # half an IMU period after the sensor ticks [s]
    accel_noise_std: float = 0.5  # the slow wind w/m [m/s^2/sqrt(Hz)]
    angular_accel_noise_std: float = 1.6  # see the doc [rad/s^2/sqrt(Hz)]
    position_noise_std: float = 0.02  # on the position rows [m/sqrt(s)]
    angle_noise_std: float = 0.02  # on the attitude rows [rad/sqrt(s)]
    # between GPS fixes: the (3.15) dead-reckoned pseudo-fix, or no update
    gps_between_fixes: Literal["dead_reckoning", "skip"] = "dead_reckoning"
    initial_position_std: float = 0.05  # known take-off point, see the doc [m]
    initial_velocity_std: float = 0.2  # starting at rest [m/s]
    initial_angle_std: float = 0.05  # level start, IMU attitude [rad]
    initial_rate_std: float = 0.1  # [rad/s]
    gps_gate: Literal["profile", "always", "never"] = "profile"
    gps_gate_sigma: float = 5.0  # GPS innovation gate [sigma]

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        positive("gps_gate_sigma", self.gps_gate_sigma)
        nonnegative("phase_s", self.phase_s)
        for name in ("accel_noise_std", "angular_accel_noise_std",
                     "position_noise_std", "angle_noise_std"):
            nonnegative(name, getattr(self, name))
        for name in ("initial_position_std", "initial_velocity_std",
                     "initial_angle_std", "initial_rate_std"):
            positive(name, getattr(self, name))

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def gate_sigma(self) -> float:
        """The GPS gate's size when on, else 0."""
        return self.gps_gate_sigma if self.gps_gate == "always" else 0.0

    def process_noise_std(self) -> np.ndarray:
        """Per-step std of the 12 states, thesis order (3.11)."""
        s = math.sqrt(self.period)
        return s * np.repeat(
            [self.position_noise_std, self.accel_noise_std,
             self.angle_noise_std, self.angular_accel_noise_std], 3
        )

    def initial_std(self) -> np.ndarray:
        return np.repeat(
            [self.initial_position_std, self.initial_velocity_std,
             self.initial_angle_std, self.initial_rate_std], 3
        )


# the optional ``sensor_readings`` input: these inputs, stacked in order,
# then one flag (1/0) per `READINGS_OPTIONAL` input saying whether its
# source exists (a missing one's slot is NaN)
SENSOR_READINGS = {"thrust_torque": 4, "imu_rpy": 3, "imu_euler_rates": 3,
                   "optic_flow": 2, "altitude": 1, "altitude_valid": 1,
                   "barometer": 1}
READINGS_OPTIONAL = ("altitude_valid", "barometer")
READINGS_SIZE = sum(SENSOR_READINGS.values()) + len(READINGS_OPTIONAL)

# `_native_step`'s answer for a tick that kept the filter's state
HELD = "held"
_ONE, _ZERO = np.ones(1), np.zeros(1)  # `valid`'s values (set_value copies)
_ONE.flags.writeable = _ZERO.flags.writeable = False


@dataclass
class Measurements:
    """The blocks available at one tick, stacked: names, values, stds."""

    blocks: tuple
    z: np.ndarray
    std: np.ndarray
    # the "gps" block is the (3.15) dead-reckoned pseudo-fix, not a fix
    pseudo_fix: bool = False


def gaussian_nis(model: FusionModel, prior, meas: Measurements,
                 predicted=None):
    """[NIS, dof] of this tick's real measurements (the (3.15)
    pseudo-fix left out) for a Gaussian filter: y^T S^-1 y with
    S = H P- H^T + R at the predicted ``prior`` = (chi-, P-).

    ``predicted`` (z-, H) of the real blocks when the caller has them.
    Used by the filters that keep a mean and a covariance (the EKF and
    the bias EKF); the PF computes its own in its ``_step``."""
    blocks, z, std = meas.blocks, meas.z, meas.std
    if meas.pseudo_fix:
        keep = [b for b in blocks if b != "gps"]
        z, std = z[:-3], std[:-3]  # the adapter appends the GPS last
        blocks = tuple(keep)
        predicted = None
    if not blocks:
        return [math.nan, 0.0]
    chi_p, P_p = prior
    z_pred, H = (model.h(chi_p, blocks) if predicted is None
                 else predicted)
    y = z - z_pred
    for r in yaw_rows(blocks):
        y[r] = math.remainder(y[r], 2.0 * math.pi)
    S = H @ P_p @ H.T
    S.flat[::len(y) + 1] += std ** 2
    try:
        value = float(y @ np.linalg.solve(S, y))
    except np.linalg.LinAlgError:
        return [math.nan, 0.0]
    return [value, float(len(y))]


class FusionEstimatorSystem(LeafSystem):
    """Base adapter: subclasses implement ``_filter_state`` declaration and
    ``_step(context, discrete_state, thrust, gamma, meas) -> (chi12, P12)``
    (thesis order), which also sets the ``_nis`` state.

    With the native kernels, a tick is the port reads, `fusion_gather`
    (`gather`'s and the (3.14) inputs' arithmetic, bit for bit), the
    filter's kernel and `fusion_outputs` (fusion_kernel.c), no Python
    object made per tick: a subclass gives its kernel's buffers
    (``_native_spec``) and its step on them (``_native_step``, False where
    the kernel cannot take the tick: the Python tick then runs, as
    without the kernels)."""

    REQUIRED_INPUTS = ("imu_rpy", "imu_euler_rates", "optic_flow",
                       "altitude", "position_fix", "position_fix_valid")

    def __init__(self, *, model: FusionModel, noise: MeasurementNoise,
                 params: FusionParams, initial_state):
        super().__init__()
        self.model = model
        self.noise = noise
        self.params = params
        self.dt = params.period
        self._hover = (model.mass * model.gravity, np.zeros(3))
        self.chi0 = to_thesis_order(np.asarray(initial_state, float))
        self._thrust_torque = self.DeclareVectorInputPort("thrust_torque", 4)
        self._rpy = self.DeclareVectorInputPort("imu_rpy", 3)
        self._rates = self.DeclareVectorInputPort("imu_euler_rates", 3)
        self._flow = self.DeclareVectorInputPort("optic_flow", 2)
        self._alt = self.DeclareVectorInputPort("altitude", 1)
        self._alt_valid = self.DeclareVectorInputPort("altitude_valid", 1)
        self._baro = self.DeclareVectorInputPort("barometer", 1)
        self._gps = self.DeclareVectorInputPort("position_fix", 3)
        self._gps_valid = self.DeclareVectorInputPort("position_fix_valid", 1)
        # optional: `SENSOR_READINGS` stacked (a C++ Multiplexer of the
        # same sources, `uavlab.blocks.estimators`): one read instead of seven,
        # shared by every filter on those sensors (the native path's)
        self._readings = self.DeclareVectorInputPort(
            "sensor_readings", READINGS_SIZE)
        # sample index last used of flow, range, baro, GPS; (3.15) anchor
        self._memo = self.DeclareDiscreteState([-1.0] * 4 + [math.nan] * 3)
        self._periods = (noise.flow_period, noise.range_period,
                         noise.baro_period, noise.gps_period)
        std = {b: noise.block_std(b, 0.0).tolist()
               for b in ("rpy", "rates", "range", "baro", "gps")}
        self._std = std
        self._dead_reckoning = params.gps_between_fixes == "dead_reckoning"
        x0_plant = self.chi0[PLANT_FROM_THESIS]
        self._est = self.DeclareDiscreteState(x0_plant)
        P0 = np.diag(params.initial_std() ** 2)
        # P (thesis order, 12x12) -> plant order, flattened, in one take
        self._cov_index = (PLANT_FROM_THESIS[:, None] * 12
                           + PLANT_FROM_THESIS[None, :]).ravel()
        self._cov = self.DeclareDiscreteState(
            P0.ravel()[self._cov_index]
        )
        self._tick = self.DeclareDiscreteState(1)
        # NIS of the last tick's real measurements and its dof (nan, 0)
        self._nis = self.DeclareDiscreteState([math.nan, 0.0])
        self._declare_filter_state()
        self.DeclareStateOutputPort("estimated_state", self._est)
        self.DeclareVectorOutputPort(
            "position", 3, self._calc_position,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("covariance", self._cov)
        # state_std and valid: functions of the estimate and covariance,
        # held beside them (set with them each tick), so that a read (the
        # logs, the ground station) is C++, not a Python call
        self._std_out = self.DeclareDiscreteState(self._std_of(P0.ravel()[
            self._cov_index]))
        self._valid_out = self.DeclareDiscreteState(self._valid_of(
            x0_plant, P0))
        self.DeclareStateOutputPort("state_std", self._std_out)
        self.DeclareStateOutputPort("valid", self._valid_out)
        self.DeclareStateOutputPort("nis", self._nis)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self.dt, params.phase_s, self._update
        )
        self._native_gather = None
        spec = self._native_spec()
        lib = native.load(KERNEL) if spec is not None else None
        if lib is not None:
            self._bind_native(lib, spec)

    def _native_spec(self):
        """None, or the buffers of the subclass's kernel that the native
        gather and outputs use: ``tg`` (4: T, Gamma_bar), ``codes``,
        ``z``, ``std`` (mode of the EKF kernel), ``chi`` and ``P`` (the
        new estimate, thesis order) and ``n`` (P is n x n); optionally
        ``groups`` (index -> array: the sources of the subclass's own
        groups, which `_native_step` then fills instead of writing them):
        every group written in one call (`native.GroupWriter`)."""
        return None

    def _native_step(self, context, discrete_state, state):
        """The filter's tick on the gathered buffers (``state``: the
        context's discrete state); False, nothing written, to run the
        Python tick instead; `HELD` when it kept its state and wrote only
        what changed (the memo and tick are then set one by one)."""
        raise NotImplementedError

    def _bind_native(self, lib, spec):
        noise = self.noise
        std = self._std
        self._raw = np.zeros(22)
        self._fmemo, self._fest = np.zeros(7), np.zeros(12)
        self._new_memo, self._info = np.zeros(7), np.zeros(3)
        self._tg, self._codes = spec["tg"], spec["codes"]
        self._z, self._zstd = spec["z"], spec["std"]
        self._cfg = np.array([
            *self._periods, *std["rpy"], *std["rates"], *std["range"],
            *std["baro"], *std["gps"], noise.flow_base, noise.flow_per_m,
            self.dt, 1.0 if self._dead_reckoning else 0.0, self._hover[0],
            *self.model.inv_inertia], dtype=float)
        self._out_est, self._out_cov = np.zeros(12), np.zeros(144)
        self._out_std, self._out_valid = np.zeros(12), np.zeros(1)
        self._native_gather = native.bind(lib, "fusion_gather", [
            self._raw, self._fmemo, self._fest, self._cfg, self._new_memo,
            self._tg, self._codes, self._z, self._zstd, self._info])
        self._native_outputs = native.bind(lib, "fusion_outputs", [
            spec["chi"], spec["P"], self._out_est, self._out_cov,
            self._out_std, self._out_valid], [ctypes.c_int])
        self._native_n = spec["n"]
        self._native_pf_input = native.bind(lib, "fusion_pf_input", [
            self._codes, self._z, self._zstd, self._info, self._tg,
            spec["pf_in"]], restype=ctypes.c_int) if "pf_in" in spec \
            else None
        # with the subclass's sources of its own groups (``groups``: index
        # -> array), every group of a tick written in one Drake call
        self._writer = None
        if "groups" in spec:
            self._tick_next = np.zeros(1)
            sources = {self._memo: self._new_memo, self._est: self._out_est,
                       self._cov: self._out_cov, self._tick: self._tick_next,
                       self._std_out: self._out_std,
                       self._valid_out: self._out_valid, **spec["groups"]}
            sources = {int(i): a for i, a in sources.items()}
            self._writer = native.GroupWriter(
                self, [sources[i] for i in range(len(sources))])

    def _gather_native(self, context, state):
        """The port reads and `fusion_gather` (the kernel's ``raw``
        layout): every input but the GPS fix each tick (their sources
        hold their samples: a read is a copy), the fix and its flag when
        its sample is new (the dropout's ports are computed)."""
        raw = self._raw
        raw[0] = t = context.get_time()
        if self._readings.HasValue(context):  # the seven inputs, muxed
            readings = self._readings.Eval(context)
            raw[1:16] = readings[0:15]
            raw[20:22] = readings[15:17]  # altitude_valid, baro connected
        else:
            self._read_inputs(context, raw)
        memo = state.value(self._memo)
        if math.floor(t / self._periods[3] + 1e-9) > memo[3]:
            raw[16:19] = self._gps.Eval(context)
            raw[19] = self._gps_valid.Eval(context)[0]
        self._fmemo[:] = memo
        self._fest[:] = state.value(self._est)
        self._native_gather()

    def _read_inputs(self, context, raw):
        """The ``sensor_readings`` inputs from their own ports (the
        kernel's ``raw`` layout)."""
        port = self._thrust_torque
        if port.HasValue(context):
            raw[1:5] = port.Eval(context)
        else:
            raw[1] = math.nan
        raw[5:8] = self._rpy.Eval(context)
        raw[8:11] = self._rates.Eval(context)
        raw[11:13] = self._flow.Eval(context)
        raw[13] = self._alt.Eval(context)[0]
        raw[20] = 0.0
        if self._alt_valid.HasValue(context):
            raw[14] = self._alt_valid.Eval(context)[0]
            raw[20] = 1.0
        raw[21] = 0.0
        if self._baro.HasValue(context):
            raw[15] = self._baro.Eval(context)[0]
            raw[21] = 1.0

    def _write_native(self, discrete_state):
        """`fusion_outputs` of the subclass's new estimate into the
        estimate, covariance, state_std and valid groups (with a
        ``_writer``: into their sources, `_update` writes them)."""
        self._native_outputs(self._native_n)
        if self._writer is not None:
            return
        discrete_state.set_value(self._est, self._out_est)
        discrete_state.set_value(self._cov, self._out_cov)
        discrete_state.set_value(self._std_out, self._out_std)
        discrete_state.set_value(self._valid_out, self._out_valid)

    # subclass hooks ------------------------------------------------------

    def _declare_filter_state(self):
        raise NotImplementedError

    def _step(self, context, discrete_state, thrust, gamma, meas):
        raise NotImplementedError

    # bookkeeping -----------------------------------------------------------

    def gather(self, context, discrete_state) -> Measurements:
        """The (3.12) blocks of this tick, with the (3.15) pseudo-fix.

        Plain-float bookkeeping in locals (this runs at the filter rate in
        every filter of a run, four in gps-fusion): a port is evaluated
        only when its block can enter the tick (a sensor's sample is new).
        """
        std = self._std
        memo = context.get_discrete_state(self._memo).value().tolist()
        new = memo[:]
        blocks, z, s = [], [], []
        # IMU attitude and Euler rates: every tick; a NaN or an inf
        # propagates through the sum
        rpy = self._rpy.Eval(context).tolist()
        if math.isfinite(rpy[0] + rpy[1] + rpy[2]):
            blocks.append("rpy")
            z += rpy
            s += std["rpy"]
        rates = self._rates.Eval(context).tolist()
        if math.isfinite(rates[0] + rates[1] + rates[2]):
            blocks.append("rates")
            z += rates
            s += std["rates"]
        t = context.get_time()
        p_flow, p_range, p_baro, p_gps = self._periods
        i = math.floor(t / p_flow + 1e-9)
        if i > memo[0]:  # a new optic-flow sample since the last tick
            new[0] = i
            flow = self._flow.Eval(context).tolist()
            if math.isfinite(flow[0] + flow[1]):
                est = context.get_discrete_state(self._est).value()
                f = self.noise.flow_std(float(est[2]))
                blocks.append("flow")
                z += flow
                s += (f, f)
        i = math.floor(t / p_range + 1e-9)
        if i > memo[1]:
            new[1] = i
            alt = self._alt.Eval(context)[0]
            ok = (not self._alt_valid.HasValue(context)
                  or self._alt_valid.Eval(context)[0] > 0.5)
            if ok and math.isfinite(alt):
                blocks.append("range")
                z.append(alt)
                s += std["range"]
        i = math.floor(t / p_baro + 1e-9)
        if i > memo[2] and self._baro.HasValue(context):
            new[2] = i
            baro = self._baro.Eval(context)[0]
            if math.isfinite(baro):
                blocks.append("baro")
                z.append(baro)
                s += std["baro"]
        fresh = False
        i = math.floor(t / p_gps + 1e-9)
        if i > memo[3]:
            new[3] = i
            gps = self._gps.Eval(context).tolist()
            fresh = (math.isfinite(gps[0] + gps[1] + gps[2])
                     and self._gps_valid.Eval(context)[0] > 0.5)
        if fresh:
            new[4:7] = gps
            blocks.append("gps")
            z += gps
            s += std["gps"]
        elif self._dead_reckoning and \
                math.isfinite(memo[4] + memo[5] + memo[6]):
            est = context.get_discrete_state(self._est).value()
            dt = self.dt
            anchor = [memo[4] + dt * est[6], memo[5] + dt * est[7],
                      memo[6] + dt * est[8]]  # (3.15)
            new[4:7] = anchor
            blocks.append("gps")
            z += anchor
            s += std["gps"]
        if new != memo:
            discrete_state.set_value(self._memo, np.array(new, dtype=float))
        return Measurements(tuple(blocks), np.array(z), np.array(s),
                            pseudo_fix=not fresh and "gps" in blocks)

    @staticmethod
    def _std_of(cov):
        """``state_std``: the square roots of the (plant-order, flat)
        covariance's diagonal, negative round-off clipped to 0."""
        return np.sqrt(np.maximum(cov[::13], 0.0))

    @staticmethod
    def _valid_of(x, cov):
        """``valid`` (1): 1 when the estimate and covariance are finite
        (a finite sum says so at once; an overflowing one asks each)."""
        ok = (math.isfinite(x.sum() + cov.sum())
              or (np.isfinite(x).all() and np.isfinite(cov).all()))
        return _ONE if ok else _ZERO

    def _calc_position(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self._est).value()[0:3])

    def _update(self, context, discrete_state):
        if self._native_gather is not None:
            # the reads from the update's buffer: Drake fills it with the
            # context's state before the handler (and it is written only
            # after them)
            state = discrete_state
            self._gather_native(context, state)
            done = self._native_step(context, discrete_state, state)
            if done:
                if self._writer is not None and done is not HELD:
                    # every group in one call
                    self._tick_next[0] = state.value(self._tick)[0] + 1.0
                    self._writer.write(discrete_state)
                    return
                discrete_state.set_value(self._memo, self._new_memo)
                discrete_state.get_mutable_value(self._tick)[0] += 1.0
                return
        thrust, gamma = self._hover
        port = self._thrust_torque
        if port.HasValue(context):
            tt = port.Eval(context).tolist()
            if math.isfinite(tt[0] + tt[1] + tt[2] + tt[3]):
                thrust, gamma = self.model.inputs(tt)
        meas = self.gather(context, discrete_state)
        chi, P = self._step(context, discrete_state, thrust, gamma, meas)
        x = chi[PLANT_FROM_THESIS]
        cov = P.ravel()[self._cov_index]
        discrete_state.set_value(self._est, x)
        discrete_state.set_value(self._cov, cov)
        discrete_state.set_value(self._std_out, self._std_of(cov))
        discrete_state.set_value(self._valid_out, self._valid_of(x, cov))
        # the update starts from the context's state (Drake copies it in)
        discrete_state.get_mutable_value(self._tick)[0] += 1.0
