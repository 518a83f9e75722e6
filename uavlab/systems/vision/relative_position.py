"""Relative position of a face from its circle on the image, (5.4)-(5.6).

The thesis's image model (5.4) uses its own axes for a point P_w relative to
the camera: ``x_w`` lateral (to the image right), ``y_w`` depth (along the
optical axis) and ``z_w`` altitude (up). Its pinhole projection is
``x_im = f_x x_w / y_w + c_x`` and ``y_im = f_y z_w / y_w + c_y``. Because
image rows grow downwards while the thesis's z grows upwards, this module
writes the vertical projection as ``y_im = c_y - f_y z_w / y_w`` so that a
face above the optical axis has z_w > 0 (the thesis's figures plot z up).

From a face circle ``(x_im, y_im, d)`` [px] and the diameter ``d_f`` [m] of
an average adult face's enclosing circle:

* depth (5.5): ``y_w = f d_f / d`` (f = F s_x in pixels),
* offsets (5.6): ``x_w = (x_im - c_x) d_f / d``,
  ``z_w = (c_y - y_im) d_f / d`` (the s_x, s_y of (5.6) cancel once d and
  the offsets are both in pixels; f_y / f_x rescales the vertical axis for
  non-square pixels).

These are the same axes in which ``vision/relative_position`` and
``vision/relative_position_true`` are logged; :func:`camera_to_thesis` maps a
point in Drake's camera frame C (+x right, +y down, +z optical axis) to them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from uavlab.systems.validation import ConfigError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics [px]: focal lengths f_x = F s_x, f_y = F s_y and the
    principal point (c_x, c_y) of (5.4). Defaults: the AR.Drone 2.0 forward
    camera, 640x360 behind a 92 deg diagonal lens (f = 354.6 px, see
    ``uavlab/systems/sensors/cameras.py``)."""

    fx: float = 354.6
    fy: float = 354.6
    cx: float = 319.5
    cy: float = 179.5

    def __post_init__(self):
        if not (self.fx > 0 and self.fy > 0):
            raise ConfigError("fx", "fx and fy must be > 0 [px]")

    @classmethod
    def from_camera(cls, camera) -> "Intrinsics":
        """From a ``uavlab.systems.sensors.cameras.CameraParams``."""
        K = camera.intrinsic_matrix()
        return cls(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]),
                   cy=float(K[1, 2]))


@dataclass(frozen=True)
class RelativePositionParams:
    """face_diameter: d_f of (5.5), the enclosing-circle diameter of an average
    adult face as the Haar cascade frames it (eyebrows to mouth, cheek to
    cheek) [m]. The thesis gives no number; 0.16 m is an adult's face width
    and the size of the face texture of ``uavlab/systems/plants/walker.py``."""

    face_diameter: float = 0.16
    intrinsics: Intrinsics = Intrinsics()

    def __post_init__(self):
        if not self.face_diameter > 0:
            raise ConfigError("face_diameter", "must be "
                             "> 0 [m]")


def relative_position(x_im: float, y_im: float, d: float,
                      params: RelativePositionParams) -> tuple:
    """(x_w, y_w, z_w) [m] of the face centre from its circle, (5.5)-(5.6).
    Returns NaNs for a non-positive or non-finite diameter."""
    if not d > 0 or not math.isfinite(d):
        return (math.nan, math.nan, math.nan)
    k = params.intrinsics
    scale = params.face_diameter / d
    return ((x_im - k.cx) * scale,
            k.fx * scale,
            (k.cy - y_im) * scale * k.fx / k.fy)


def face_circle(x_w: float, y_w: float, z_w: float,
                params: RelativePositionParams) -> tuple:
    """The inverse: circle (x_im, y_im, d) [px] of a face at (x_w, y_w, z_w),
    the pinhole projection (5.4) with d = f d_f / y_w."""
    k = params.intrinsics
    return (k.fx * x_w / y_w + k.cx,
            k.cy - k.fy * z_w / y_w,
            k.fx * params.face_diameter / y_w)


def camera_to_thesis(p_C) -> np.ndarray:
    """Drake camera frame (x right, y down, z optical) -> the thesis's
    (x_w right, y_w depth, z_w up); works on (3,) or (N, 3)."""
    p = np.asarray(p_C, dtype=float)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


class RelativePositionEstimator(LeafSystem):
    """Face circle on the image -> relative position, (5.5)-(5.6).

    .. pydrake_system::
        name: RelativePositionEstimator
        input_ports:
        - face_circle
        output_ports:
        - relative_position

    ``face_circle`` (3): the tracked ``(x_im, y_im, d)`` [px] from the face
    tracker; ``relative_position`` (3): ``(x_w, y_w, z_w)`` [m] in the
    thesis's camera axes (lateral right, depth, up). A direct-feedthrough
    algebraic map, cheap enough to evaluate at any rate.
    """

    def __init__(self,
                 params: RelativePositionParams = RelativePositionParams()):
        super().__init__()
        self._params = params
        self._circle = self.DeclareVectorInputPort("face_circle", 3)
        self.DeclareVectorOutputPort("relative_position", 3, self._calc)

    def _calc(self, context, output: BasicVector):
        c = self._circle.Eval(context)
        output.SetFromVector(relative_position(float(c[0]), float(c[1]),
                                               float(c[2]), self._params))


class TrueRelativePosition(LeafSystem):
    """Ground truth of (5.5)-(5.6), as the thesis's OptiTrack gave it.

    .. pydrake_system::
        name: TrueRelativePosition
        input_ports:
        - state
        - face_position
        output_ports:
        - relative_position_true

    ``state`` (12): the drone's true state; ``face_position`` (3): the
    face centre in the world; ``relative_position_true`` (3): the face
    relative to the camera in the same thesis axes as
    ``RelativePositionEstimator``'s output. ``camera`` is a
    ``uavlab.systems.sensors.cameras.CameraParams`` (its mount X_BC). With
    ``period`` it samples the truth at ``period``/``offset`` (discrete),
    otherwise it is continuous (direct feedthrough).
    """

    def __init__(self, camera, *, period: float | None = None,
                 offset: float = 0.0):
        super().__init__()
        self._X_BC = camera.X_BC
        self._state = self.DeclareVectorInputPort("state", 12)
        self._face = self.DeclareVectorInputPort("face_position", 3)
        if period is None:
            self.DeclareVectorOutputPort("relative_position_true", 3,
                                         self._calc)
        else:
            # Sampled like the vision pipeline (at the image's time), so the
            # logged truth and estimate refer to the same frame.
            sample = self.DeclareDiscreteState(3)
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset,
                                                    self._sample)
            self.DeclareStateOutputPort("relative_position_true", sample)

    def _relative(self, context):
        from pydrake.math import RigidTransform, RollPitchYaw

        x = self._state.Eval(context)
        X_WB = RigidTransform(RollPitchYaw(x[3], x[4], x[5]), x[0:3])
        p_C = (X_WB @ self._X_BC).inverse() @ self._face.Eval(context)
        return camera_to_thesis(p_C)

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self._relative(context))

    def _sample(self, context, discrete_state):
        discrete_state.get_mutable_vector(0).SetFromVector(
            self._relative(context))


# --------------------------------------------------------------------------
# The face's velocity from the tracker's circle rate (feed-forward)
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class FaceVelocityParams:
    """The feed-forward of the face's velocity to the face follower's PD.

    gain: share of the lateral (x_w) velocity fed forward (0 none, 1 all)
    forward_gain: share of the forward (y_w) velocity fed forward
    vertical_gain: share of the vertical (z_w) velocity fed forward
    time_constant: first-order low-pass on the estimate [s]
    period: the low-pass's update period [s]
    max_speed: the estimate's norm is limited to this [m/s]

    The sum relative + own velocity is the face's only at low frequency:
    unfiltered (or with the depth rate, from the circle's noisy size rate,
    at full gain) the tracker's lag against the optic flow cancels the
    PD's damping and a chain of followers oscillates in depth
    (``uavlab/scenarios/formation.py`` gives the measured effect of each).
    """

    gain: float = 1.0
    forward_gain: float = 0.5
    vertical_gain: float = 0.0
    time_constant: float = 1.0
    period: float = 0.01
    max_speed: float = 1.0

    def __post_init__(self):
        if not 0.0 <= self.gain <= 1.5:
            raise ConfigError("gain", "must be in [0, 1.5]")
        if not 0.0 <= self.forward_gain <= 1.5:
            raise ConfigError("forward_gain", "must be in [0, 1.5]")
        if not 0.0 <= self.vertical_gain <= 1.5:
            raise ConfigError("vertical_gain", "must be in [0, 1.5]")
        if not self.time_constant >= 0:
            raise ConfigError("time_constant", "must be >= 0 [s]")
        if not self.period > 0:
            raise ConfigError("period", "must be > 0 [s]")
        if not self.max_speed > 0:
            raise ConfigError("max_speed", "must be > 0 [m/s]")


def relative_velocity(chi, chi_rate, params: RelativePositionParams
                      ) -> np.ndarray:
    """d/dt of (5.5)-(5.6): the face's velocity relative to the camera
    (x_w, y_w, z_w axes) [m/s] from its circle chi = (x_im, y_im, d) and the
    circle's rate (the tracker's V of (5.1)) [px/s]:

        y_w' = -y_w d'/d,  x_w' = d_f x_im'/d - x_w d'/d,
        z_w' = -(f_x/f_y) d_f y_im'/d - z_w d'/d.
    NaN for a non-positive diameter."""
    x_im, y_im, d = (float(v) for v in chi)
    vx, vy, vd = (float(v) for v in chi_rate)
    if not d > 0 or not math.isfinite(d):
        return np.full(3, math.nan)
    x_w, y_w, z_w = relative_position(x_im, y_im, d, params)
    k = params.intrinsics
    g = vd / d
    s = params.face_diameter / d
    return np.array([s * vx - x_w * g, -y_w * g,
                     -s * vy * k.fx / k.fy - z_w * g])


def face_velocity(relative, relative_rate, velocity_body, altitude_rate,
                  yaw_rate, params: FaceVelocityParams) -> np.ndarray:
    """The face's velocity over the ground in the camera's heading frame,
    thesis axes (lateral right, forward, up) [m/s]: its velocity relative
    to the camera, plus the drone's own (optic flow v_x forward, v_y left;
    the altitude rate), plus the yaw's transport term psi' e_z x r (a yaw
    moves a still face across the image), limited to ``max_speed``
    (unfiltered, gains not applied). Zero when an input is not finite."""
    x_w, y_w = float(relative[0]), float(relative[1])
    rx, ry, rz = np.asarray(relative_rate, dtype=float).reshape(3).tolist()
    yaw = float(yaw_rate)
    v = [(rx - float(velocity_body[1])) + -yaw * y_w,
         (ry + float(velocity_body[0])) + yaw * x_w,
         (rz + float(altitude_rate)) + 0.0]
    if not all(math.isfinite(c) for c in v):
        return np.zeros(3)
    # Clearly below max_speed (the squared norm, summed in any order, below
    # max_speed^2 by far more than rounding): no limit, no norm needed.
    limit = params.max_speed
    below = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < limit * limit * (
        1.0 - 1e-9)
    v = np.array(v)
    if below:
        return v
    n = float(np.linalg.norm(v))
    if n > limit:
        v *= limit / n
    return v


class FaceVelocityEstimator(LeafSystem):
    """The tracked face's velocity over the ground, for the PD's
    feed-forward (a face follower following a moving face, e.g. a leader
    drone in formation).

    .. pydrake_system::
        name: FaceVelocityEstimator
        input_ports:
        - tracker_state
        - face_valid
        - velocity_body
        - altitude_rate
        - imu_euler_rates
        output_ports:
        - face_velocity
        - face_velocity_raw

    ``tracker_state`` (6): the Kalman tracker's [chi, V] of (5.1) [px,
    px/s]; ``face_valid`` (1): 1 while tracked; ``velocity_body`` (2): the
    optic flow (forward, left) [m/s]; ``altitude_rate`` (1) [m/s];
    ``imu_euler_rates`` (3): psi' is read [rad/s]. ``face_velocity`` (3):
    `face_velocity` [m/s] in the thesis's camera axes (lateral right,
    forward, up) low-passed (``time_constant``, discrete state updated
    every ``period``) and times ``gain`` (horizontal) / ``vertical_gain``;
    ``face_velocity_raw`` (3): unfiltered, no gains. While the face is not
    tracked the filter decays to zero (no feed-forward while hovering).
    """

    def __init__(self, params: RelativePositionParams,
                 velocity: FaceVelocityParams = FaceVelocityParams()):
        super().__init__()
        self._params = params
        self._velocity = velocity
        self._tracker = self.DeclareVectorInputPort("tracker_state", 6)
        self._valid = self.DeclareVectorInputPort("face_valid", 1)
        self._flow = self.DeclareVectorInputPort("velocity_body", 2)
        self._rate = self.DeclareVectorInputPort("altitude_rate", 1)
        self._rates = self.DeclareVectorInputPort("imu_euler_rates", 3)
        self._filtered = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(velocity.period, 0.0,
                                                self._update)
        self._gains = np.array([velocity.gain, velocity.forward_gain,
                                velocity.vertical_gain])
        self.DeclareVectorOutputPort(
            "face_velocity", 3, lambda c, o: o.SetFromVector(
                self._gains * c.get_discrete_state(self._filtered).value()),
            prerequisites_of_calc={
                self.discrete_state_ticket(self._filtered)})
        self.DeclareVectorOutputPort("face_velocity_raw", 3, self._calc)

    def _update(self, context, discrete_state):
        v = np.asarray(context.get_discrete_state(self._filtered).value())
        raw = self._raw(context)
        tau = self._velocity.time_constant
        a = 1.0 if tau <= 0 else min(self._velocity.period / tau, 1.0)
        discrete_state.get_mutable_vector(self._filtered).SetFromVector(
            v + a * (raw - v))

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self._raw(context))

    def _raw(self, context) -> np.ndarray:
        if not self._valid.Eval(context)[0] > 0.5:
            return np.zeros(3)
        s = self._tracker.Eval(context)
        chi, rate = s[0:3], s[3:6]
        rel = relative_position(float(chi[0]), float(chi[1]), float(chi[2]),
                                self._params)
        return face_velocity(
            rel, relative_velocity(chi, rate, self._params),
            self._flow.Eval(context), float(self._rate.Eval(context)[0]),
            float(self._rates.Eval(context)[2]), self._velocity)
