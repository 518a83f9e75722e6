"""Motion-capture ground truth (section 2.3, Optitrack/TrackingTools).

The lab's 12 Prime 13 infrared cameras run at 240 FPS; TrackingTools streams
the rigid body's pose over VRPN at 120 Hz, "with a precision within
millimeters, if at least three cameras detect the same three markers". The
thesis uses it only as ground truth (chs. 5-6), never in the loop.

Model, per 120 Hz sample:

- pose = true position + white noise (``position_noise_std``, 0.5 mm) and
  true roll, pitch, yaw + white noise (``rpy_noise_std``, 0.1 deg); angles
  follow the plant's state (not wrapped);
- the pose is *valid* only inside the tracking volume (a box, where enough
  cameras see the markers), outside random occlusions, and for a finite
  input; an invalid sample says ``valid = 0`` and holds the last valid pose
  (NaN before the first valid sample; never a fake zero);
- the stream arrives ``latency_samples`` samples late: a sample-and-delay
  buffer in the discrete state.

Realistic stream timing (off by default; ``uavlab.systems.sensors.profiles``):
``jitter_prob`` is the probability that a sample arrives one tick late
(network and VRPN scheduling), so the receiver holds the previous pose
for that tick and the late sample is superseded by the next one. The
stream's latency stays ``latency_samples``: the thesis's one 120 Hz
sample (8.3 ms) is of the order OptiTrack publishes for Prime 13 cameras
plus Motive's processing (camera latency 4.2 ms, Prime 13 spec sheet);
no source gives the lab's network jitter, so the profile's 5 % late
samples is an assumption, stated as such, and the profile adds one
sample of latency (``latency_samples`` 2: 16.7 ms, for the VRPN hop over
the lab's network, again an assumption).

Occlusions are a two-state Markov chain per sample: an occlusion lasts a
geometric number of samples of mean ``dropout_mean_s``, and occlusions start
at ``dropout_rate_hz`` per second on average, so the stationary fraction of
occluded samples is ``dropout_rate_hz * dropout_mean_s``.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems import native
from uavlab.systems.sensors.noise import CounterNoise, nonnegative, positive
from uavlab.systems.validation import require

KERNEL = Path(__file__).with_name("mocap_kernel.c")

_SLOT = 7  # one buffered sample: position (3), rpy (3), valid (1)
_NO_POSE = (math.nan,) * 6  # before the first valid sample


@dataclass(frozen=True)
class MocapParams:
    """Optitrack pose stream (section 2.3); noise figures are 1-sigma."""

    rate_hz: float = 120.0  # VRPN stream rate, 2.3
    position_noise_std: float = 0.0005  # "within millimeters" [m]
    rpy_noise_std: float = math.radians(0.1)  # [rad]
    latency_samples: int = 1  # delay of the stream, in 1/rate_hz samples
    # tracking volume where >= 3 cameras see the markers (the thesis gives
    # no figure: an 8 m x 8 m x 3 m room, the floor included) [m]
    volume_min: tuple[float, float, float] = (-4.0, -4.0, -0.1)
    volume_max: tuple[float, float, float] = (4.0, 4.0, 3.0)
    dropout_rate_hz: float = 0.0  # occlusions per second (0: none)
    dropout_mean_s: float = 0.05  # mean occlusion length [s]
    seed: int = 9
    jitter_prob: float = 0.0  # per sample: arrives a tick late (held)

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        nonnegative("position_noise_std", self.position_noise_std)
        nonnegative("rpy_noise_std", self.rpy_noise_std)
        require(
            isinstance(self.latency_samples, (int, np.integer))
            and 0 <= self.latency_samples <= 1000,
            "latency_samples",
            "must be an integer in [0, 1000]",
        )
        for name in ("volume_min", "volume_max"):
            v = getattr(self, name)
            require(
                len(v) == 3 and all(math.isfinite(a) for a in v),
                name,
                "must be 3 finite numbers [x, y, z] in m",
            )
        require(
            all(a < b for a, b in zip(self.volume_min, self.volume_max)),
            "volume_max",
            "must exceed volume_min on every axis",
        )
        nonnegative("dropout_rate_hz", self.dropout_rate_hz)
        require(0.0 <= self.jitter_prob < 1.0, "jitter_prob",
                "must be in [0, 1)")
        require(
            math.isfinite(self.dropout_mean_s)
            and self.dropout_mean_s >= self.period - 1e-12,
            "dropout_mean_s",
            f"must be finite and >= one sample ({self.period:.4g} s)",
        )
        require(
            self.dropout_rate_hz * (self.dropout_mean_s + self.period) < 1.0,
            "dropout_rate_hz",
            "times (dropout_mean_s + one sample) must be < 1",
        )

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def latency_s(self) -> float:
        return self.latency_samples * self.period

    def dropout_fraction(self) -> float:
        """Stationary fraction of occluded samples."""
        return self.dropout_rate_hz * self.dropout_mean_s


def occlusion_probabilities(params: MocapParams) -> tuple[float, float]:
    """(p_start, p_end) per sample of the occlusion Markov chain.

    p_end = dt / mean gives a geometric length of mean ``dropout_mean_s``;
    p_start = r dt / (1 - r mean) makes starts arrive at r per second of
    total time, hence the occluded fraction r * mean.
    """
    dt = params.period
    r = params.dropout_rate_hz
    p_end = min(1.0, dt / params.dropout_mean_s)
    return r * dt / (1.0 - r * params.dropout_mean_s), p_end


def measure_pose(pose, hold, visible, noise, pos_std, rpy_std, lo, hi):
    """One sample (x, y, z, phi, theta, psi, valid) as a tuple of floats.

    ``pose``: true (x, y, z, phi, theta, psi); ``hold``: the last valid
    sample's six values; ``noise``: six standard normals; ``lo``/``hi``:
    the tracking volume's corners. Invalid (occluded, outside ``lo..hi``
    or non-finite ``pose``) returns ``(*hold, 0.0)``.
    """
    x, y, z, phi, theta, psi = pose
    if not (
        visible
        and lo[0] <= x <= hi[0]
        and lo[1] <= y <= hi[1]
        and lo[2] <= z <= hi[2]
        and math.isfinite(phi)
        and math.isfinite(theta)
        and math.isfinite(psi)
    ):
        return (*hold, 0.0)
    return (
        x + pos_std * noise[0],
        y + pos_std * noise[1],
        z + pos_std * noise[2],
        phi + rpy_std * noise[3],
        theta + rpy_std * noise[4],
        psi + rpy_std * noise[5],
        1.0,
    )


class MocapModel:
    """Numerical core: noise, occlusions and the delay buffer, plain floats.

    ``step(pose, output, buffer, occluded, k)`` -> ``(output, buffer,
    occluded)``: ``output`` is the 7-tuple delivered at tick ``k``;
    ``buffer`` the ``7 * latency_samples`` floats still in flight, oldest
    first.
    """

    def __init__(self, params: MocapParams):
        self.params = params
        self.delay = params.latency_samples
        self.lo = tuple(float(a) for a in params.volume_min)
        self.hi = tuple(float(a) for a in params.volume_max)
        self.p_start, self.p_end = occlusion_probabilities(params)
        self.normals = CounterNoise(params.seed, 901, 6)
        self.uniforms = CounterNoise(params.seed, 902, 1, kind="uniform")
        self.jitter = CounterNoise(params.seed, 903, 1, kind="uniform")

    def initial_output(self) -> tuple:
        return (*_NO_POSE, 0.0)

    def initial_buffer(self) -> list:
        return list(self.initial_output()) * self.delay

    def late(self, k) -> bool:
        """Whether tick ``k``'s sample arrives late (jitter)."""
        return (self.params.jitter_prob > 0.0
                and float(self.jitter.row(k)[0]) < self.params.jitter_prob)

    def step(self, pose, output, buffer, occluded, k):
        if self.p_start > 0.0:
            u = float(self.uniforms.row(k)[0])
            occluded = u >= self.p_end if occluded else u < self.p_start
        newest = buffer[-_SLOT:] if self.delay else output
        m = measure_pose(
            pose,
            newest[:6],
            not occluded,
            self.normals.row(k).tolist(),
            self.params.position_noise_std,
            self.params.rpy_noise_std,
            self.lo,
            self.hi,
        )
        if not self.delay:
            return m, buffer, occluded
        return tuple(buffer[:_SLOT]), [*buffer[_SLOT:], *m], occluded


def kernel_coefficients(model: MocapModel) -> np.ndarray:
    """The native kernel's ``c`` (mocap_kernel.c): the two noise stds,
    the tracking volume's corners and the occlusion chain's p_start,
    p_end."""
    p = model.params
    return np.array([p.position_noise_std, p.rpy_noise_std, *model.lo,
                     *model.hi, model.p_start, model.p_end], dtype=float)


class Mocap(LeafSystem):
    """Optitrack ground truth streamed at ``rate_hz`` (120 Hz), section 2.3.

    .. pydrake_system::
        name: Mocap
        input_ports:
        - state
        output_ports:
        - position
        - rpy
        - valid

    ``state`` (12) is the plant's true state; ``position`` (3, world m) and
    ``rpy`` (3, rad) hold the sample delivered at the last tick, which was
    measured ``latency_samples`` ticks earlier; ``valid`` (1) is 1 when
    that sample was tracked, else 0 with the last valid pose held.
    A tick runs the native kernel ``mocap_kernel.c`` (the operations of
    `MocapModel.step`, its fallback without a C compiler: the same bits).
    """

    def __init__(self, params: MocapParams = MocapParams()):
        super().__init__()
        self.params = params
        self.model = MocapModel(params)
        init = self.model.initial_output()
        self._state = self.DeclareVectorInputPort("state", 12)
        self._position = self.DeclareDiscreteState(np.array(init[0:3]))
        self._rpy = self.DeclareDiscreteState(np.array(init[3:6]))
        self._valid = self.DeclareDiscreteState(1)
        self._buffer = (
            self.DeclareDiscreteState(np.array(self.model.initial_buffer()))
            if self.model.delay
            else None
        )
        self._counters = self.DeclareDiscreteState(2)  # [tick k, occluded]
        self.DeclareStateOutputPort("position", self._position)
        self.DeclareStateOutputPort("rpy", self._rpy)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )
        # the native tick (`KERNEL`): true pose, samples in flight (or the
        # held output), counters, normals, uniform, coefficients, and out:
        # the delivered sample, the next buffer, the next counters
        d = self.model.delay
        self._pose, self._buf = np.zeros(6), np.zeros(max(6, _SLOT * d))
        self._ctr, self._n, self._u = np.zeros(2), np.zeros(6), np.zeros(1)
        self._out = np.zeros(_SLOT * (d + 1) + 2)
        lib = native.load(KERNEL)
        self._native = None if lib is None else native.bind(
            lib, "mocap_step",
            [self._pose, self._buf, self._ctr, self._n, self._u,
             kernel_coefficients(self.model), self._out], [ctypes.c_int])
        # the groups (position, rpy, valid, buffer, counters) from their
        # views of the kernel's output, in one Drake call
        parts = [slice(0, 3), slice(3, 6), slice(6, 7)]
        parts += [slice(_SLOT, _SLOT * (d + 1))] if d else []
        parts += [slice(_SLOT * (d + 1), None)]
        self._writer = None if lib is None else native.GroupWriter(
            self, [self._out[part] for part in parts])

    def _update(self, context, discrete_state):
        if self._native is not None:
            self._native_update(context, discrete_state)
            return
        pose = self._state.Eval(context)[0:6].tolist()
        k, occluded = context.get_discrete_state(self._counters).value()
        late = self.model.late(int(k))
        if self._buffer is None:
            buffer = ()
            output = (
                *context.get_discrete_state(self._position).value().tolist(),
                *context.get_discrete_state(self._rpy).value().tolist(),
            )
        else:
            buffer = context.get_discrete_state(self._buffer).value().tolist()
            output = ()
        out, buffer, occluded = self.model.step(
            pose, output, buffer, occluded > 0.5, int(k)
        )
        # set_value copies an array (or a view of one) faster than a tuple
        out = np.array(out)
        if not late:  # a late sample: the previous one is held this tick
            discrete_state.set_value(self._position, out[0:3])
            discrete_state.set_value(self._rpy, out[3:6])
            discrete_state.set_value(self._valid, out[6:7])
        if self._buffer is not None:
            discrete_state.set_value(self._buffer, np.array(buffer))
        discrete_state.set_value(
            self._counters, np.array((k + 1.0, 1.0 if occluded else 0.0))
        )

    def _native_update(self, context, discrete_state):
        model, d = self.model, self.model.delay
        self._pose[:] = self._state.Eval(context)[0:6]
        # own state from the update's buffer (Drake fills it with the
        # context's state before the handler: one call, not two)
        ctr = discrete_state.value(self._counters)
        self._ctr[:] = ctr
        k = int(ctr[0])
        if d:
            self._buf[:] = discrete_state.value(self._buffer)
        else:
            self._buf[0:3] = discrete_state.value(self._position)
            self._buf[3:6] = discrete_state.value(self._rpy)
        self._n[:] = model.normals.row(k)
        if model.p_start > 0.0:
            self._u[0] = model.uniforms.row(k)[0]
        self._native(d)
        self._writer.write(discrete_state)
