"""Inertial measurement unit (section 2.1.1, MicroStrain 3DM-GX3-45 class).

The unit reports its own attitude estimate (roll, pitch, yaw), the gyro's body
angular rates and the accelerometer's specific force, each with white noise
plus a slowly varying first-order Gauss-Markov bias, at 200 Hz. Euler rates,
the quantity the thesis's filters use in (3.12), are also output, derived
from the measured rates and attitude through the inverse of (1.6).

The accelerometer needs the body's acceleration: it is formed inside the IMU
by a finite difference of the true velocity between two IMU ticks (so it lags
one tick, 5 ms), which keeps the sensor a pure consumer of the 12-state
``"state"`` port. Specific force f_B = R^T (a_W + g e3).

That is the default, thesis-faithful model, drawn bit for bit as before.
Errors of a MEMS IMU in flight (each off by default;
``uavlab.systems.sensors.profiles`` turns them on together), for the MPU-6050 of
the AR.Drone 2.0's navigation board and BMI088-class parts:

- **Bias random walk** of the gyro (``gyro_bias_rw_std``, rad/s/sqrt(s))
  and of the accelerometer (``accel_bias_rw_std``, m/s^2/sqrt(s)), added to
  the Gauss-Markov bias above and starting at 0 (the AR.Drone calibrates
  its gyro offsets at start-up, "flat trim"): var b(t) = sigma^2 t, the
  rate random walk of an Allan plot. Datasheets give no random walk; the
  profile's figures come from the temperature drifts they do give, for a
  board that warms by a few kelvin over a flight:

  - MPU-6050 (InvenSense PS-MPU-6000A-00 rev. 3.4, table 6.1/6.2): gyro
    zero-rate output variation +-20 deg/s over -40..85 C (0.16 deg/s/K),
    rate noise density 0.005 deg/s/sqrt(Hz); accelerometer zero-g variation
    +-35 mg (x, y) over 0..70 C (0.5 mg/K), noise density 400 ug/sqrt(Hz);
    sensitivity (scale) tolerance +-3 % for both, cross-axis +-2 %.
  - BMI088 (Bosch BST-BMI088-DS001): gyro bias stability 2 deg/h, noise
    density 0.014 deg/s/sqrt(Hz), zero-rate offset +-1 deg/s; accelerometer
    noise density 175 ug/sqrt(Hz) (x, y), zero-g offset +-20 mg;
    sensitivity tolerance +-1 %.

  ``gyro_bias_rw_std`` = 2e-4 rad/s/sqrt(s) reaches 0.2 deg/s 1-sigma after
  300 s (about 1.3 K of warming at the MPU-6050's 0.16 deg/s/K);
  ``accel_bias_rw_std`` = 1e-3 m/s^2/sqrt(s) reaches 0.017 m/s^2 (1.8 mg,
  about 3.5 K at 0.5 mg/K). A bias-stability-only figure (BMI088's 2 deg/h)
  would be ~100x smaller: the random walk here stands for the thermal
  drift, the dominant slow error of an uncompensated consumer IMU.
- **Scale-factor error**, constant per run, per axis: ``gyro_scale_std``
  and ``accel_scale_std`` (relative, 1-sigma). The profile uses 1 %, the
  MPU-6050's +-3 % tolerance read as 3 sigma (BMI088: +-1 %).
- **Turn-on bias**, constant per run, per axis (``gyro_turn_on_std``
  rad/s, ``accel_turn_on_std`` m/s^2): what is left of the power-up offset
  after the AR.Drone's start-up calibration ("flat trim" on level
  ground). The profile takes the BMI088's zero-rate offset +-1 deg/s and
  zero-g offset +-20 mg (x, y), each read as 3 sigma: 0.0058 rad/s and
  0.065 m/s^2 (the MPU-6050's +-20 deg/s, +-50 mg initial tolerances are
  what the flat trim removes; the BMI088's are a calibrated part's).
- **Axis misalignment / cross-axis sensitivity**, constant per run: each
  off-diagonal entry of the sensor's axes matrix M (measured = (I + S +
  M) true, S the scale errors) drawn with std ``gyro_misalignment_std``
  and ``accel_misalignment_std`` (rad, small angles). The profile uses
  the MPU-6050's cross-axis sensitivity +-2 % (gyro and accelerometer,
  PS-MPU-6000A-00 tables 6.1/6.2) read as 3 sigma: 0.0067.

The attitude output keeps its own white noise + Gauss-Markov bias (the
unit's attitude filter); the random walk and scale error act on the gyro,
the derived Euler rates and the accelerometer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.sensors.kinematics import (
    body_rates_to_euler_rates,
    euler_rates_to_body_rates,
    rotation_columns,
)
from uavlab.systems.sensors.noise import (
    CounterNoise,
    gauss_markov_coefficients,
    nonnegative,
    positive,
    random_walk_step_std,
)
from uavlab.systems.validation import require

KERNEL = Path(__file__).with_name("imu_kernel.c")


@dataclass(frozen=True)
class ImuParams:
    """Noise of the IMU; every figure is a 1-sigma value (rad, rad/s, m/s^2).

    The filters read these (``rpy_noise_std``, ``gyro_noise_std``...) to set
    their measurement covariance: the noise comes from the sensor model.
    """

    # inf allowed here (a constant bias); uavlab.config rejects it elsewhere
    _ALLOW_INF = ("rpy_bias_tau_s", "gyro_bias_tau_s", "accel_bias_tau_s")

    rate_hz: float = 200.0  # issue 3; the 3DM-GX3-45 streams up to 150 Hz
    rpy_noise_std: float = math.radians(0.5)  # attitude white noise
    rpy_bias_std: float = math.radians(0.3)  # slow attitude bias
    rpy_bias_tau_s: float = 300.0
    gyro_noise_std: float = 0.01  # rad/s
    gyro_bias_std: float = 0.005  # rad/s
    gyro_bias_tau_s: float = 100.0
    accel_noise_std: float = 0.05  # m/s^2
    accel_bias_std: float = 0.02  # m/s^2
    accel_bias_tau_s: float = 300.0
    gravity: float = 9.81
    seed: int = 1
    # realistic MEMS errors (module docstring); 0 keeps the thesis's model
    gyro_bias_rw_std: float = 0.0  # rad/s/sqrt(s), var = sigma^2 t
    accel_bias_rw_std: float = 0.0  # m/s^2/sqrt(s)
    gyro_scale_std: float = 0.0  # relative, constant per run
    accel_scale_std: float = 0.0  # relative, constant per run
    gyro_turn_on_std: float = 0.0  # rad/s, constant per run
    accel_turn_on_std: float = 0.0  # m/s^2, constant per run
    gyro_misalignment_std: float = 0.0  # rad, off-diagonal, per run
    accel_misalignment_std: float = 0.0  # rad, off-diagonal, per run

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        for name in (
            "rpy_noise_std",
            "rpy_bias_std",
            "gyro_noise_std",
            "gyro_bias_std",
            "accel_noise_std",
            "accel_bias_std",
            "gyro_bias_rw_std",
            "accel_bias_rw_std",
            "gyro_scale_std",
            "accel_scale_std",
            "gyro_turn_on_std",
            "accel_turn_on_std",
            "gyro_misalignment_std",
            "accel_misalignment_std",
        ):
            nonnegative(name, getattr(self, name))
        for name in ("rpy_bias_tau_s", "gyro_bias_tau_s", "accel_bias_tau_s"):
            require(getattr(self, name) > 0, name,
                    "must be > 0 (inf: constant bias)")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def euler_rate_noise_std(self) -> float:
        """Std of the derived Euler rates (noise + bias, near level)."""
        return math.hypot(self.gyro_noise_std, self.gyro_bias_std)

    def rpy_total_std(self) -> float:
        """Std of the attitude error (noise + bias)."""
        return math.hypot(self.rpy_noise_std, self.rpy_bias_std)

    @property
    def realistic(self) -> bool:
        """Whether a random walk, scale, turn-on or axis error is on."""
        return (self.gyro_bias_rw_std > 0 or self.accel_bias_rw_std > 0
                or self.gyro_scale_std > 0 or self.accel_scale_std > 0
                or self.gyro_turn_on_std > 0 or self.accel_turn_on_std > 0
                or self.gyro_misalignment_std > 0
                or self.accel_misalignment_std > 0)

    def gyro_bias_total_std(self, t: float) -> float:
        """Std of the gyro bias after ``t`` s (Gauss-Markov + random walk
        + turn-on)."""
        return math.sqrt(self.gyro_bias_std**2 + self.gyro_turn_on_std**2
                         + self.gyro_bias_rw_std**2 * max(t, 0.0))

    def accel_bias_total_std(self, t: float) -> float:
        """Std of the accelerometer bias after ``t`` s."""
        return math.sqrt(self.accel_bias_std**2 + self.accel_turn_on_std**2
                         + self.accel_bias_rw_std**2 * max(t, 0.0))


class ImuModel:
    """Numerical core: one IMU tick from the true state, biases and noise.

    ``step(x, prev_velocity, bias, k)`` returns ``(rpy, gyro, euler_rates,
    accel, new_bias)``; ``bias`` is the 9-vector [rpy, gyro, accel] biases.
    With the realistic errors, ``drift_step(drift, k)`` advances the
    6-vector random walk [gyro, accel] and ``step(..., drift=d)`` adds it
    (and the constant scale errors ``gyro_scale``, ``accel_scale``, the
    turn-on biases ``turn_on`` [gyro (3), accel (3)] and the off-diagonal
    axis matrices ``gyro_axes``, ``accel_axes``, 3x3 with a zero diagonal).
    """

    def __init__(self, params: ImuParams):
        self.params = params
        dt = params.period
        self.dt = dt
        coef = [
            gauss_markov_coefficients(dt, params.rpy_bias_tau_s,
                                      params.rpy_bias_std),
            gauss_markov_coefficients(dt, params.gyro_bias_tau_s,
                                      params.gyro_bias_std),
            gauss_markov_coefficients(dt, params.accel_bias_tau_s,
                                      params.accel_bias_std),
        ]
        self.bias_a = np.repeat([c[0] for c in coef], 3)
        self.bias_s = np.repeat([c[1] for c in coef], 3)
        self.white = np.repeat(
            [params.rpy_noise_std, params.gyro_noise_std,
             params.accel_noise_std], 3
        )
        # the per-tick math runs on plain floats (9 numbers: faster than
        # numpy, and the same IEEE operations, so the same bits)
        self._coef = tuple(zip(self.bias_a.tolist(), self.bias_s.tolist(),
                               self.white.tolist()))
        self.noise = CounterNoise(params.seed, 101, 18)
        # realistic errors: own streams, so the thesis's draws are untouched
        self.realistic = params.realistic
        self.drift_noise = CounterNoise(params.seed, 103, 6)
        self.drift_s = np.repeat([
            random_walk_step_std(params.gyro_bias_rw_std, dt),
            random_walk_step_std(params.accel_bias_rw_std, dt)], 3)
        draws = np.random.default_rng([params.seed, 104]).standard_normal(6)
        self.gyro_scale = params.gyro_scale_std * draws[0:3]
        self.accel_scale = params.accel_scale_std * draws[3:6]
        # turn-on biases and misalignment: own draws (the above unchanged)
        more = np.random.default_rng([params.seed, 105]).standard_normal(18)
        self.turn_on = np.concatenate([params.gyro_turn_on_std * more[0:3],
                                       params.accel_turn_on_std * more[3:6]])
        off = ~np.eye(3, dtype=bool)
        self.gyro_axes = np.zeros((3, 3))
        self.gyro_axes[off] = params.gyro_misalignment_std * more[6:12]
        self.accel_axes = np.zeros((3, 3))
        self.accel_axes[off] = params.accel_misalignment_std * more[12:18]
        self._turn_on = self.turn_on.tolist()
        self._gm = self.gyro_axes.tolist()
        self._am = self.accel_axes.tolist()

    def drift_step(self, drift, k):
        """The random-walk biases [gyro (3), accel (3)] after tick ``k``."""
        return drift + self.drift_s * self.drift_noise.row(k)

    def initial_bias(self) -> np.ndarray:
        """Biases at t = 0, drawn from their stationary distribution."""
        p = self.params
        rng = np.random.default_rng([p.seed, 102])
        std = np.repeat(
            [p.rpy_bias_std, p.gyro_bias_std, p.accel_bias_std], 3
        )
        return std * rng.standard_normal(9)

    def step(self, x, prev_velocity, bias, k, drift=None):
        """Plain-float tick: returns (rpy, gyro, euler_rates, accel, bias),
        tuples of floats and ``bias`` a list of 9; ``x`` (12) and ``bias``
        (9) an array or a list.

        ``drift`` (6, optional): the random-walk biases to add (realistic
        model only; ``None`` is the thesis's model)."""
        n = self.noise.row(k).tolist()
        if isinstance(bias, np.ndarray):
            bias = bias.tolist()
        # b+ = a b + s n (Gauss-Markov), e = b+ + white n
        new_bias = [a * b + s * m for (a, s, _), b, m
                    in zip(self._coef, bias, n[9:])]
        e = [b + w * m for b, (_, _, w), m in zip(new_bias, self._coef, n)]
        if drift is not None:
            d = drift.tolist()
            e[3:9] = [v + dv + b0 for v, dv, b0
                      in zip(e[3:9], d, self._turn_on)]
        if isinstance(x, np.ndarray):
            x = x.tolist()
        phi, theta, psi = x[3], x[4], x[5]
        p, q, r = euler_rates_to_body_rates(phi, theta, x[9], x[10], x[11])
        rpy = (phi + e[0], theta + e[1], psi + e[2])
        if drift is not None:
            sg = self.gyro_scale
            m = self._gm
            p, q, r = ((1.0 + sg[0]) * p + m[0][1] * q + m[0][2] * r,
                       m[1][0] * p + (1.0 + sg[1]) * q + m[1][2] * r,
                       m[2][0] * p + m[2][1] * q + (1.0 + sg[2]) * r)
        gyro = (p + e[3], q + e[4], r + e[5])
        euler_rates = body_rates_to_euler_rates(rpy[0], rpy[1], *gyro)
        inv_dt = 1.0 / self.dt
        ax = (x[6] - prev_velocity[0]) * inv_dt
        ay = (x[7] - prev_velocity[1]) * inv_dt
        az = (x[8] - prev_velocity[2]) * inv_dt + self.params.gravity
        # f_B = R^T (a_W + g e3): the columns of R (1.5), plain floats
        c0, c1, c2 = rotation_columns(phi, theta, psi)
        f = (c0[0] * ax + c0[1] * ay + c0[2] * az,
             c1[0] * ax + c1[1] * ay + c1[2] * az,
             c2[0] * ax + c2[1] * ay + c2[2] * az)
        if drift is None:
            accel = (f[0] + e[6], f[1] + e[7], f[2] + e[8])
        else:
            sa, m = self.accel_scale, self._am
            accel = (
                (1.0 + sa[0]) * f[0] + m[0][1] * f[1] + m[0][2] * f[2] + e[6],
                m[1][0] * f[0] + (1.0 + sa[1]) * f[1] + m[1][2] * f[2] + e[7],
                m[2][0] * f[0] + m[2][1] * f[1] + (1.0 + sa[2]) * f[2] + e[8])
        return rpy, gyro, euler_rates, accel, new_bias


def kernel_coefficients(model: ImuModel) -> np.ndarray:
    """The native kernel's ``c`` (imu_kernel.c): (a, s, white std) of the
    9 bias entries, 1/dt and gravity."""
    return np.array([v for abc in model._coef for v in abc]
                    + [1.0 / model.dt, model.params.gravity], dtype=float)


class Imu(LeafSystem):
    """IMU sampled at ``rate_hz`` (200 Hz).

    .. pydrake_system::
        name: Imu
        input_ports:
        - state
        output_ports:
        - rpy
        - angular_velocity
        - euler_rates
        - acceleration

    ``rpy`` [rad], ``angular_velocity`` body gyro [rad/s], ``euler_rates``
    [rad/s] via (1.6), ``acceleration`` body specific force [m/s^2]. Outputs
    hold the last sample (zero before the first tick at t = 0). The
    thesis's model ticks in the native kernel ``imu_kernel.c`` (the
    operations of `ImuModel.step`, its fallback: the same bits).
    """

    def __init__(self, params: ImuParams = ImuParams()):
        super().__init__()
        self.params = params
        self.model = ImuModel(params)
        self._state = self.DeclareVectorInputPort("state", 12)
        self._rpy = self.DeclareDiscreteState(3)
        self._gyro = self.DeclareDiscreteState(3)
        self._euler = self.DeclareDiscreteState(3)
        self._accel = self.DeclareDiscreteState(3)
        # internal: biases (9), previous true velocity (3), tick count (1)
        self._internal = self.DeclareDiscreteState(
            np.concatenate([self.model.initial_bias(), np.zeros(4)]))
        # random-walk biases [gyro, accel], from 0 (realistic model only)
        self._drift = (self.DeclareDiscreteState(6) if self.model.realistic
                       else None)
        self.DeclareStateOutputPort("rpy", self._rpy)
        self.DeclareStateOutputPort("angular_velocity", self._gyro)
        self.DeclareStateOutputPort("euler_rates", self._euler)
        self.DeclareStateOutputPort("acceleration", self._accel)
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )
        # the native tick of the thesis's model (`KERNEL`; the realistic
        # errors run `ImuModel.step`): state, internal, normals, the
        # coefficients, the outputs and the next internal
        self._native = None
        lib = None if self.model.realistic else native.load(KERNEL)
        if lib is not None:
            self._x, self._in = np.zeros(12), np.zeros(13)
            self._n, self._out = np.zeros(18), np.zeros(25)
            self._c = kernel_coefficients(self.model)
            self._noise = self.model.noise
            # the state groups from their views of the kernel's output,
            # in one Drake call
            self._writer = native.GroupWriter(self, (
                self._out[0:3], self._out[3:6], self._out[6:9],
                self._out[9:12], self._out[12:25]))
            self._native = native.bind(
                lib, "imu_step",
                [self._x, self._in, self._n, self._c, self._out])

    def ticks(self, context) -> int:
        """How many samples the IMU has taken in ``context``."""
        return int(context.get_discrete_state(self._internal).GetAtIndex(12))

    def _update(self, context, discrete_state):
        if self._native is not None:  # the thesis's model, in C
            self._x[:] = self._state.Eval(context)
            # own state from the update's buffer: Drake fills it with the
            # context's state before the handler (one call, not two)
            internal = discrete_state.value(self._internal)
            self._in[:] = internal
            self._n[:] = self._noise.row(int(internal[12]))
            self._native()
            self._writer.write(discrete_state)
            return
        # plain floats throughout (12 + 13 numbers: cheaper than numpy)
        x = self._state.Eval(context).tolist()
        internal = context.get_discrete_state(self._internal).value().tolist()
        k = int(internal[12])
        # no acceleration history at the first tick
        prev_v = x[6:9] if k == 0 else internal[9:12]
        drift = None
        if self.model.realistic:
            drift = self.model.drift_step(
                context.get_discrete_state(self._drift).value(), k)
            discrete_state.set_value(self._drift, drift)
        rpy, gyro, eul, acc, new_bias = self.model.step(
            x, prev_v, internal[0:9], k, drift)
        # one array for the four 3-vectors: set_value copies from views
        out = np.array((*rpy, *gyro, *eul, *acc))
        discrete_state.set_value(self._rpy, out[0:3])
        discrete_state.set_value(self._gyro, out[3:6])
        discrete_state.set_value(self._euler, out[6:9])
        discrete_state.set_value(self._accel, out[9:12])
        # biases, previous velocity, tick count
        discrete_state.set_value(
            self._internal, np.array((*new_bias, *x[6:9], k + 1)))
