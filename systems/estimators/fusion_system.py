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
    output_ports:
    - estimated_state
    - state_std
    - valid
    - position
    - covariance
    - nis

The port names and the first three outputs are the estimator contract of
:mod:`systems.estimators.contract`; ``position_fix`` is the GPS fix of ch. 3
(or any absolute world position: motion capture, the visual chain).

``nis`` (2): the normalised innovation squared of the tick's real
measurements (the (3.15) pseudo-fix excluded) and its degrees of freedom,
[nan, 0] when nothing was measured; chi2(dof) for a consistent filter
(`uavlab.consistency` checks it when a run logs it as ``<est>_nis``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydrake.systems.framework import LeafSystem

from systems.estimators.fusion_model import (
    PLANT_FROM_THESIS,
    FusionModel,
    MeasurementNoise,
    to_thesis_order,
    yaw_rows,
)
from systems.sensors.noise import nonnegative, positive


@dataclass(frozen=True)
class FusionParams:
    """Tuning shared by the fusion filters (rate, process noise, initial
    spread); every registered estimator of `blocks.estimators` reads it.

    Process noise is continuous white noise on the accelerations that the
    model (3.13) misses (the unknown wind w, the attitude loop); the
    measurement noise is not here: it comes from the sensor models.

    ``rate_hz``: the thesis gives no filter rate. 100 Hz is the default
    because the indoor loops (the PD (5.13) and the sliding mode on the
    AR.Drone, 100 Hz, ch. 2.2.1) read the estimate at that rate: on
    tracking (``estimator=ekf``, 60 s, seed 0) 50 Hz raised the RMSE from
    2.24 to 2.54 cm and the position NEES from 3.61 (inside its band) to
    4.81 (outside). gps-fusion runs 50 Hz instead (its ``fusion``
    default, `scenarios.gps_fusion`: the RMSEs within a few per cent at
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

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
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


def _finite(values) -> bool:
    """All finite (NaN and inf propagate through the sum)."""
    return math.isfinite(sum(values))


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
    (thesis order), which also sets the ``_nis`` state."""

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
        # sample index last used of flow, range, baro, GPS; (3.15) anchor
        self._memo = self.DeclareDiscreteState([-1.0] * 4 + [math.nan] * 3)
        self._periods = (noise.flow_period, noise.range_period,
                         noise.baro_period, noise.gps_period)
        std = {b: noise.block_std(b, 0.0).tolist()
               for b in ("rpy", "rates", "range", "baro", "gps")}
        self._std = std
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
        self.DeclareVectorOutputPort(
            "state_std", 12, self._calc_std,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "valid", 1, self._calc_valid,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("nis", self._nis)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self.dt, params.phase_s, self._update
        )

    # subclass hooks ------------------------------------------------------

    def _declare_filter_state(self):
        raise NotImplementedError

    def _step(self, context, discrete_state, thrust, gamma, meas):
        raise NotImplementedError

    # bookkeeping -----------------------------------------------------------

    def gather(self, context, discrete_state) -> Measurements:
        """The (3.12) blocks of this tick, with the (3.15) pseudo-fix.

        Plain-float bookkeeping (this runs at 100 Hz in three filters).
        """
        std = self._std
        memo = context.get_discrete_state(self._memo).value().tolist()
        new = list(memo)
        blocks, z, s = [], [], []
        rpy = self._rpy.Eval(context).tolist()
        if _finite(rpy):
            blocks.append("rpy")
            z += rpy
            s += std["rpy"]
        rates = self._rates.Eval(context).tolist()
        if _finite(rates):
            blocks.append("rates")
            z += rates
            s += std["rates"]
        t = context.get_time()
        idx = [math.floor(t / p + 1e-9) for p in self._periods]
        if idx[0] > memo[0]:  # a new optic-flow sample since the last tick
            new[0] = idx[0]
            flow = self._flow.Eval(context).tolist()
            if _finite(flow):
                est = context.get_discrete_state(self._est).value()
                f = self.noise.flow_std(float(est[2]))
                blocks.append("flow")
                z += flow
                s += [f, f]
        if idx[1] > memo[1]:
            new[1] = idx[1]
            alt = self._alt.Eval(context)[0]
            ok = (not self._alt_valid.HasValue(context)
                  or self._alt_valid.Eval(context)[0] > 0.5)
            if ok and math.isfinite(alt):
                blocks.append("range")
                z.append(alt)
                s += std["range"]
        if idx[2] > memo[2] and self._baro.HasValue(context):
            new[2] = idx[2]
            baro = self._baro.Eval(context)[0]
            if math.isfinite(baro):
                blocks.append("baro")
                z.append(baro)
                s += std["baro"]
        fresh = False
        if idx[3] > memo[3]:
            new[3] = idx[3]
            gps = self._gps.Eval(context).tolist()
            fresh = _finite(gps) and self._gps_valid.Eval(context)[0] > 0.5
        if fresh:
            new[4:7] = gps
            blocks.append("gps")
            z += gps
            s += std["gps"]
        elif self.params.gps_between_fixes == "dead_reckoning" and \
                _finite(memo[4:7]):
            est = context.get_discrete_state(self._est).value()
            dt = self.dt
            anchor = [memo[4] + dt * est[6], memo[5] + dt * est[7],
                      memo[6] + dt * est[8]]  # (3.15)
            new[4:7] = anchor
            blocks.append("gps")
            z += anchor
            s += std["gps"]
        discrete_state.set_value(self._memo, np.array(new, dtype=float))
        return Measurements(tuple(blocks), np.array(z), np.array(s),
                            pseudo_fix=("gps" in blocks and not fresh))

    def _calc_std(self, context, output):
        P = context.get_discrete_state(self._cov).value().reshape(12, 12)
        output.SetFromVector(np.sqrt(np.maximum(np.diag(P), 0.0)))

    def _calc_valid(self, context, output):
        x = context.get_discrete_state(self._est).value()
        P = context.get_discrete_state(self._cov).value()
        output.SetAtIndex(0, 1.0 if np.isfinite(x).all()
                          and np.isfinite(P).all() else 0.0)

    def _calc_position(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self._est).value()[0:3])

    def _update(self, context, discrete_state):
        tt = (self._thrust_torque.Eval(context).tolist()
              if self._thrust_torque.HasValue(context) else (math.nan,))
        if _finite(tt):
            thrust, gamma = self.model.inputs(tt)
        else:
            thrust, gamma = self._hover
        meas = self.gather(context, discrete_state)
        chi, P = self._step(context, discrete_state, thrust, gamma, meas)
        x = chi[PLANT_FROM_THESIS]
        discrete_state.set_value(self._est, x)
        discrete_state.set_value(self._cov, P.ravel()[self._cov_index])
        k = context.get_discrete_state(self._tick).GetAtIndex(0)
        discrete_state.get_mutable_value(self._tick)[0] = k + 1
