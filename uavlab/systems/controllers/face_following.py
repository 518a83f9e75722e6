"""Relative-position PD control of the face follower, (5.13)-(5.15).

A thin adapter of :mod:`uavlab.systems.controllers.pd` (its core
:func:`~uavlab.systems.controllers.pd.pd_position_command` is reused, not copied):
the face follower controls the drone *relative to the face* (ch. 5.4.1),
with the references from the camera and the speeds from the embedded
sensors, so the inputs are not a world state and a world reference:

* the face's relative position (x_w, y_w, z_w) in the thesis's camera axes
  (lateral right, depth, up; ``uavlab/systems/vision/relative_position.py``);
* the body-frame horizontal speeds (v_x forward, v_y left) of the optic flow;
* the altitude speed zdot from the Luenberger observer (5.20) or the
  Chebyshev-filtered Euler derivative (5.16)-(5.17);
* the yaw psi and its rate (IMU / magnetometer).

In the drone's yaw frame the position error of (5.12) is, with the set-point
``distance`` m in front of the face, ``e_B = (y_w - distance, -x_w)``
(forward, left: a face on the image's right, x_w > 0, lies towards body -y)
and the altitude error of (5.15) is z_w. The adapter places the drone at the
origin, rotates ``e_B`` and the optic-flow speeds by psi into the world
axes that (5.13) expects, and hands (state, reference) to the PD core, whose
rotation by psi undoes it: so (5.13) acts on the body-frame errors exactly,
(5.14) on the measured yaw, and (5.15) becomes
``zdot_d = k_pz z_w - k_dz zdot``. The face's own speed is unknown (the
thesis: "unknown dynamics"): the reference speed and acceleration are 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pydrake.systems.framework import LeafSystem

from uavlab.systems.controllers.pd import PDGains, pd_position_command
from uavlab.systems.validation import ConfigError


def _default_gains() -> PDGains:
    # Softer than the tracking scenario's: the references are 15 Hz vision
    # estimates with ~0.1 m noise in depth. omega ~1.26 rad/s, zeta ~0.63
    # horizontally; without the face's speed (unknown dynamics) a face
    # walking at 0.5 m/s lags by k_d v / k_p ~ 0.5 m.
    return PDGains(k_px=1.6, k_py=1.6, k_dx=1.6, k_dy=1.6, k_pz=1.2,
                   k_dz=0.2, k_ppsi=1.0, k_dpsi=0.1, max_tilt=0.21)


@dataclass(frozen=True)
class FaceFollowingParams:
    """distance: y_w set-point in front of the face [m] (ch. 5.5: 2 m);
    pd: the gains of (5.13)-(5.15) (``PDGains``)."""

    distance: float = 2.0
    pd: PDGains = field(default_factory=_default_gains)

    def __post_init__(self):
        if not self.distance > 0:
            raise ConfigError("distance", "must be > 0 [m]")


def face_following_command(relative_position, velocity_body, altitude_rate,
                           psi, psi_rate, params: FaceFollowingParams,
                           face_velocity=None):
    """(phi_d, theta_d, zdot_d, psidot_d): (5.13)-(5.15) via the PD core.

    A NaN relative position commands no motion (as chi_init does); NaN
    speeds count as zero. ``face_velocity`` (3, thesis axes: lateral
    right, forward, up [m/s]), when given, is the face's velocity over the
    ground: the reference velocity of (5.13) and (5.15) (feed-forward: the
    follower moves with the face instead of trailing it by k_d v / k_p);
    None or NaN: zero, the thesis's unknown dynamics."""
    x_w, y_w, z_w = (float(v) for v in relative_position)
    if not (math.isfinite(x_w) and math.isfinite(y_w) and math.isfinite(z_w)):
        x_w, y_w, z_w = 0.0, params.distance, 0.0
    vx, vy = float(velocity_body[0]), float(velocity_body[1])
    if not (math.isfinite(vx) and math.isfinite(vy)):
        vx = vy = 0.0
    zd = float(altitude_rate)
    if not math.isfinite(zd):
        zd = 0.0
    ex, ey = y_w - params.distance, -x_w  # e_B: (forward, left)
    c, s = math.cos(psi), math.sin(psi)
    state = (0.0, 0.0, 0.0, 0.0, 0.0, psi,
             c * vx - s * vy, s * vx + c * vy, zd, 0.0, 0.0, psi_rate)
    rvx = rvy = rvz = 0.0
    if face_velocity is not None:
        fx, fy, fz = (float(v) for v in face_velocity)
        if math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz):
            # (forward, left) = (fy, -fx), turned by psi like e_B.
            rvx, rvy, rvz = c * fy + s * fx, s * fy - c * fx, fz
    reference = (c * ex - s * ey, s * ex + c * ey, z_w,
                 rvx, rvy, rvz, 0.0, 0.0, 0.0)
    return pd_position_command(state, reference, params.pd)


class FaceFollowingController(LeafSystem):
    """The face follower's PD (5.13)-(5.15) at the 100 Hz command rate.

    .. pydrake_system::
        name: FaceFollowingController
        input_ports:
        - relative_position
        - velocity_body
        - altitude_rate
        - imu_rpy
        - imu_euler_rates
        - face_velocity (optional)
        output_ports:
        - command

    ``relative_position`` (3): vision's (x_w, y_w, z_w) [m];
    ``velocity_body`` (2): optic flow [m/s]; ``altitude_rate`` (1): the
    selected zdot estimate [m/s]; ``imu_rpy`` (3) and ``imu_euler_rates``
    (3): the IMU's, of which psi and psidot are read (the controller never
    sees the true state); ``face_velocity`` (3, optional): the face's
    velocity over the ground (``uavlab.systems.vision.relative_position.
    FaceVelocityEstimator``), the feed-forward of `face_following_command`;
    unconnected: none (the thesis); ``command`` (4): ``[phi_d, theta_d, zdot_d, psidot_d]``, held in
    discrete state between updates.
    """

    def __init__(self, params: FaceFollowingParams = FaceFollowingParams()):
        super().__init__()
        self._params = params
        self._relative = self.DeclareVectorInputPort("relative_position", 3)
        self._velocity = self.DeclareVectorInputPort("velocity_body", 2)
        self._rate = self.DeclareVectorInputPort("altitude_rate", 1)
        self._rpy = self.DeclareVectorInputPort("imu_rpy", 3)
        self._rates = self.DeclareVectorInputPort("imu_euler_rates", 3)
        self._face_velocity = self.DeclareVectorInputPort("face_velocity", 3)
        self._command = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(params.pd.period, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("command", self._command)

    def _update(self, context, discrete_state):
        u = face_following_command(
            self._relative.Eval(context), self._velocity.Eval(context),
            float(self._rate.Eval(context)[0]),
            float(self._rpy.Eval(context)[2]),
            float(self._rates.Eval(context)[2]), self._params,
            self._face_velocity.Eval(context)
            if self._face_velocity.HasValue(context) else None)
        discrete_state.get_mutable_vector(self._command).SetFromVector(u)
