"""The face-tracking chain of ch. 5 and the altitude-rate estimators.

`add_face_tracking` takes a camera's ``color_image`` port (a drone camera
from :func:`uavlab.blocks.camera_rig.add_drone_camera`, or any ImageRgba8U source)
and adds, at the detection rate::

    color_image --> FaceDetection (Fig. 5-3) <------ predicted_circle
                         | detections                      |
                    FaceTracker (5.1)-(5.3) ---------------+
                         | face_circle
                    RelativePositionEstimator (5.4)-(5.6) --> relative_position

Taking the image port (rather than adding the camera) keeps the chain free
of the scene: several drones in one SceneGraph each add their camera, then
one chain per camera with its own ``prefix`` (system names) and
``instance`` (noise stream, :mod:`uavlab.blocks.seeding`).

Event order within a detection pass: the camera's hold samples the render
at t_k, the detector reads it `DETECTION_OFFSET` later, the tracker
`TRACKER_OFFSET` later (so a loop sees a ground station's few ms of
processing plus the controller's own period).

`add_true_relative_position` is the ground truth of (5.5)-(5.6) (the
thesis's OptiTrack), `add_altitude_rate_estimators` the Luenberger observer
(5.18)-(5.21) and the Euler + Chebyshev I filter (5.16)-(5.17) on the
ultrasonic altitude.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pydrake.systems.primitives import Demultiplexer

from uavlab.blocks.block import Block
from uavlab.blocks.seeding import seeded
from uavlab.systems.estimators.kalman import FaceTracker, FaceTrackerParams
from uavlab.systems.estimators.lowpass import (
    ChebyshevAltitudeRate,
    ChebyshevParams,
)
from uavlab.systems.estimators.luenberger import (
    AltitudeObserver,
    LuenbergerParams,
)
from uavlab.systems.sensors.cameras import CameraParams
from uavlab.systems.validation import ConfigError
from uavlab.systems.vision.face_detection import (
    FaceDetection,
    FaceDetectionParams,
)
from uavlab.systems.vision.relative_position import (
    Intrinsics,
    RelativePositionEstimator,
    RelativePositionParams,
    TrueRelativePosition,
    face_circle,
)

DETECTION_OFFSET = 0.001  # after the camera hold's sample [s]
TRACKER_OFFSET = 0.002  # after the detector [s]
ALTITUDE_RATE_ESTIMATORS = ("luenberger", "chebyshev")


def relative_position_params(camera: CameraParams,
                             face_diameter: float = 0.16
                             ) -> RelativePositionParams:
    """(5.5)-(5.6) for ``camera``'s intrinsics and the face diameter d_f."""
    return RelativePositionParams(face_diameter,
                                  Intrinsics.from_camera(camera))


def set_point_circle(distance: float, camera: CameraParams,
                     face_diameter: float = 0.16) -> tuple:
    """chi_init of (5.2): the circle of a centred face ``distance`` m ahead,
    the projection (5.4) with d = f d_f / distance."""
    return face_circle(0.0, distance, 0.0,
                       relative_position_params(camera, face_diameter))


def frames_read_every(camera: CameraParams,
                      detection: FaceDetectionParams) -> int:
    """n: the detector reads every n-th frame of ``camera``'s stream
    (``camera.rate / detection.rate``, which must be an integer), the
    ``read_every`` of a camera that renders only the frames it reads."""
    ratio = camera.rate / detection.rate
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9:
        raise ConfigError("detection.rate", f"must divide the camera rate "
                          f"{camera.rate:g} Hz, got {detection.rate:g} Hz")
    return n


def face_tracker_params(detection: FaceDetectionParams, camera: CameraParams,
                        *, distance: float, face_diameter: float = 0.16,
                        **tuning) -> FaceTrackerParams:
    """`FaceTrackerParams` consistent with the detector and the set-point:
    period = the detection period, chi_init = `set_point_circle`;
    ``tuning``: the other `FaceTrackerParams` fields."""
    return FaceTrackerParams(
        period=detection.period,
        chi_init=set_point_circle(distance, camera, face_diameter), **tuning)


@dataclass(frozen=True)
class TrackerTuning:
    """Tuning of the Kalman tracker (5.1)-(5.3); its period is the
    detection period and chi_init the set-point circle."""

    acceleration_std: tuple[float, float, float] = (200.0, 200.0, 50.0)
    measurement_std: tuple[float, float, float] = (2.0, 2.0, 2.0)
    lost_trigger: int = 8
    gate: float = 1.0
    size_gate: float = 1.4

    def params(self, detection: FaceDetectionParams, camera: CameraParams,
               *, distance: float, face_diameter: float) -> FaceTrackerParams:
        """`face_tracker_params` with this tuning."""
        return face_tracker_params(
            detection, camera, distance=distance,
            face_diameter=face_diameter, **dataclasses.asdict(self))


def luenberger_for(altimeter, bandwidth: float) -> LuenbergerParams:
    """The observer (5.18)-(5.21) at the altimeter's period, double pole at
    ``bandwidth`` [rad/s]."""
    return LuenbergerParams.from_bandwidth(altimeter.period, bandwidth)


def chebyshev_for(altimeter, *, cutoff: float,
                  ripple: float) -> ChebyshevParams:
    """The Chebyshev I filter (5.16)-(5.17) at the altimeter's rate."""
    return ChebyshevParams(cutoff=cutoff, ripple=ripple,
                           rate=altimeter.rate_hz)


def add_face_tracking(builder, camera_image_port, *, camera: CameraParams,
                      detection: FaceDetectionParams = FaceDetectionParams(),
                      tracker: FaceTrackerParams | None = None,
                      face_diameter: float = 0.16, run_seed: int,
                      prefix: str = "", instance: int = 0,
                      image_window_port=None) -> Block:
    """Haar detection, Kalman tracking and relative position on the frames
    of ``camera_image_port`` (ImageRgba8U, taken by ``camera``).

    ``detection.seed`` is its noise stream id, reseeded by the run's rule;
    ``tracker`` must run at the detection period (default:
    `face_tracker_params` for a 2 m set-point); the intrinsics of (5.5)-(5.6)
    are ``camera``'s, d_f is ``face_diameter``.

    Systems: ``detector``, ``tracker``, ``relative_position``,
    ``tracker_status`` (``<prefix>face_detection``, ``<prefix>face_tracker``,
    ``<prefix>relative_position``, ``<prefix>face_tracker_status``).
    Signals: ``detections`` (abstract (N, 3) circles [px]),
    ``detection_count``, ``searched_roi``, ``face_circle`` (chi of (5.1)),
    ``predicted_circle`` ([chi one period ahead, acquired]),
    ``tracker_state`` ([chi, V]), ``tracker_status`` ([acquired, I_lost,
    case of (5.2)]), ``tracker_measurement`` (zeta of (5.2)),
    ``face_valid`` (1 while a face is tracked, 0 on chi_init) and
    ``relative_position`` ((x_w, y_w, z_w) [m], thesis camera axes),
    ``render_window`` ([x0, y0, x1, y1, valid]: the pixels the next pass
    reads, for a windowed camera's ``window``: `uavlab.blocks.camera_rig.
    connect_window`). ``image_window_port`` (4): where the camera's image
    lies in the frame (a windowed camera's ``image_window``); None: the
    image is the full frame.
    ``params``: ``camera``, ``detection`` (seeded), ``tracker``,
    ``relative_position``.
    """
    if tracker is None:
        tracker = face_tracker_params(detection, camera, distance=2.0,
                                      face_diameter=face_diameter)
    if abs(tracker.period - detection.period) > 1e-12:
        raise ConfigError(
            "tracker.period", f"must equal the detection period "
            f"1/detection.rate = {detection.period:.6g} s, got "
            f"{tracker.period:.6g} s")
    detection = seeded(detection, run_seed, instance)
    rp = relative_position_params(camera, face_diameter)
    detector = builder.AddNamedSystem(f"{prefix}face_detection", FaceDetection(
        detection, offset=DETECTION_OFFSET,
        image_size=(camera.width, camera.height)))
    track = builder.AddNamedSystem(f"{prefix}face_tracker", FaceTracker(
        tracker, offset=TRACKER_OFFSET))
    relative = builder.AddNamedSystem(f"{prefix}relative_position",
                                      RelativePositionEstimator(rp))
    status = builder.AddNamedSystem(f"{prefix}face_tracker_status",
                                    Demultiplexer([1, 1, 1]))
    builder.Connect(camera_image_port, detector.GetInputPort("color_image"))
    if image_window_port is not None:
        builder.Connect(image_window_port,
                        detector.GetInputPort("image_window"))
    builder.Connect(track.GetOutputPort("predicted_circle"),
                    detector.GetInputPort("predicted_circle"))
    builder.Connect(detector.GetOutputPort("detections"),
                    track.GetInputPort("detections"))
    builder.Connect(track.GetOutputPort("face_circle"),
                    relative.GetInputPort("face_circle"))
    builder.Connect(track.GetOutputPort("status"), status.get_input_port())
    out = {name: detector.GetOutputPort(name) for name in
           ("detections", "detection_count", "searched_roi",
            "render_window")}
    out.update({name: track.GetOutputPort(name) for name in
                ("face_circle", "predicted_circle", "tracker_state")})
    out.update(tracker_status=track.GetOutputPort("status"),
               tracker_measurement=track.GetOutputPort("measurement"),
               face_valid=status.get_output_port(0),
               relative_position=relative.GetOutputPort("relative_position"))
    return Block(
        systems={"detector": detector, "tracker": track,
                 "relative_position": relative, "tracker_status": status},
        outputs=out,
        params={"camera": camera, "detection": detection, "tracker": tracker,
                "relative_position": rp})


def add_true_relative_position(builder, state_port, face_position_port, *,
                               camera: CameraParams,
                               prefix: str = "") -> Block:
    """Ground truth of (5.5)-(5.6) from the drone's true ``state`` and the
    face's world position, in the estimate's axes: signal
    ``relative_position_true`` (system ``<prefix>relative_position_true``)."""
    truth = builder.AddNamedSystem(f"{prefix}relative_position_true",
                                   TrueRelativePosition(camera))
    builder.Connect(state_port, truth.GetInputPort("state"))
    builder.Connect(face_position_port, truth.GetInputPort("face_position"))
    return Block(systems={"truth": truth}, outputs={
        "relative_position_true": truth.GetOutputPort(
            "relative_position_true")})


def add_altitude_rate_estimators(builder, altitude_port, *,
                                 luenberger: LuenbergerParams,
                                 chebyshev: ChebyshevParams,
                                 initial_altitude: float,
                                 select: str = "luenberger",
                                 prefix: str = "") -> Block:
    """Both altitude-speed estimators of ch. 5.3 on ``altitude_port`` (the
    ultrasonic altitude, at the rate both params assume): the Luenberger
    observer (5.18)-(5.21) started at ``initial_altitude`` and the Euler
    derivative + Chebyshev I low-pass (5.16)-(5.17).

    Systems ``luenberger``, ``chebyshev`` (``<prefix>luenberger``,
    ``<prefix>chebyshev``). Signals: ``altitude_rate_luenberger``,
    ``altitude_rate_chebyshev``, their ``altitude_state_*`` ([z, zdot]) and
    ``altitude_rate``: the one named by ``select``.
    """
    if select not in ALTITUDE_RATE_ESTIMATORS:
        raise ConfigError("altitude_rate", "must be "
                          f"{'|'.join(ALTITUDE_RATE_ESTIMATORS)}, got "
                          f"{select!r}")
    systems = {
        "luenberger": builder.AddNamedSystem(
            f"{prefix}luenberger", AltitudeObserver(
                luenberger, initial_altitude=float(initial_altitude))),
        "chebyshev": builder.AddNamedSystem(
            f"{prefix}chebyshev", ChebyshevAltitudeRate(chebyshev))}
    out = {}
    for name, system in systems.items():
        builder.Connect(altitude_port, system.GetInputPort("altitude"))
        out[f"altitude_rate_{name}"] = system.GetOutputPort("altitude_rate")
        out[f"altitude_state_{name}"] = system.GetOutputPort(
            "estimated_state")
    out["altitude_rate"] = out[f"altitude_rate_{select}"]
    return Block(systems=systems, outputs=out, params={"select": select})
