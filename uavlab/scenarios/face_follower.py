"""Scenario ``face-follower``: the face-follower UAV, ch. 5 (Figs. 5-4..5-12).

A person walks the rectangle of Fig. 5-7 facing the AR.Drone, which keeps
2 m in front of the face using only its forward camera (Haar detection,
Kalman tracking, depth from the face size), its optic flow and its
ultrasonic altimeter; then the person lowers and raises the head to test the
altitude following. Bystanders and face posters give the detector other
faces; ``lighting`` and ``detection.noise_std`` test robustness.

``--set walker.speed=0.8``, ``--set walker.rectangle=[3,1]``,
``--set altitude_rate=chebyshev``, ``--set detection.rate=30``,
``--set detection.normalization=equalize``, ``--set lighting=0.6``.

Of the 30 Hz camera stream only the frames the detector reads are rendered
(every other one at its 15 Hz); ``--set windowed_camera=true`` renders of
each only the detector's ROI (2.2-2.4x faster in CPU time; its pixels differ from the full
frame's at a few edges, so the run differs: the README's face-follower row;
``python bench/speed.py face-follower face-windowed``).

Built by ``uavlab/diagrams/face_follower.py`` on the blocks: the drone camera
(``uavlab/blocks/camera_rig.py``), the face-tracking chain and the altitude-rate
estimators (``uavlab/blocks/face.py``), the optic flow and ultrasonic of
``uavlab/blocks/sensors.py``. ``--seed`` moves every noise source by the rule of
``uavlab/blocks/seeding.py``: the optic flow (stream 4), the ultrasonic (5) and the
detector's image noise (``detection.seed``, 0; only with
``detection.noise_std`` > 0).

Log groups: ``truth/*`` (100 Hz), ``walker/face_position`` (world, 30 Hz),
``vision/relative_position`` (estimated), ``vision/relative_position_true``
(ground truth sampled at the image's time, same axes), ``vision/detections``
(detections per pass, at the detection rate), ``vision/roi`` (the searched
window, ``[x0, y0, x1, y1, full_frame]``), ``tracker/state`` (6),
``tracker/acquired``, ``tracker/lost``, ``tracker/case``, ``tracker/measurement`` (zeta of (5.2)),
``altitude/*`` (Luenberger, Chebyshev, measured), ``command/*`` (100 Hz).

The default run's relative-position RMSE beside the thesis's: the README's
face-follower row (more in ``bench/RESULTS.md``). The vision samples'
truth is taken at the image's time: the RMSE is the vision algorithm's,
its ~70 ms latency shows in the following error instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from uavlab.blocks.block import RunConfig
from uavlab.blocks.face import TrackerTuning, chebyshev_for, luenberger_for
from uavlab.blocks.face import (
    relative_position_params as _relative_position_params,
)
from uavlab.blocks.logs import ARDRONE_COMMAND, log_command, log_truth
from uavlab.blocks.seeding import seeded
from uavlab.blocks.sensors import InertialSensorsConfig
from uavlab.blocks.vehicles import ArDroneConfig
from uavlab.config import require
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.systems.controllers.face_following import FaceFollowingParams
from uavlab.systems.plants.walker import WalkerParams
from uavlab.systems.sensors.altimeter import UltrasonicParams
from uavlab.systems.vision.face_detection import FaceDetectionParams

THESIS_RMSE = {"x": 0.1294, "y": 0.2392, "z": 0.1802}  # ch. 5.5.1 [m]


def _altimeter() -> UltrasonicParams:
    # The AR.Drone's own ultrasound (not the outdoor platform's LV-EZ4),
    # read through the navdata: 3 mm noise, 1 mm resolution, 75 Hz: the
    # rate at which the 8 Hz Chebyshev's ~54 ms delay is the "about 4
    # steps" the thesis reports (uavlab/systems/estimators/lowpass.py).
    return UltrasonicParams(rate_hz=75.0, noise_std=0.003, resolution=0.001)


@dataclass(frozen=True)
class FaceFollowerConfig(InertialSensorsConfig, ArDroneConfig, RunConfig):
    """The experiment of ch. 5.5: the run's fields, the AR.Drone's and its
    inertial sensors' sections (`uavlab.blocks.vehicles`, `uavlab.blocks.sensors`; the
    ultrasonic is the AR.Drone's own, `_altimeter`) and the face chain's
    fields below."""

    duration: float = 50.0  # the walker's whole programme (49 s)
    ultrasonic: UltrasonicParams = field(default_factory=_altimeter)
    walker: WalkerParams = field(default_factory=WalkerParams)
    camera_rate: float = 30.0  # forward camera [Hz] (ch. 2.2.1)
    # Only the frames the detector reads are rendered (every other one at
    # 15 Hz). windowed_camera: of each only the window the detector reads
    # (its ROI; faster, but not the full frame's pixels exactly: the run
    # differs, see bench/face.py).
    windowed_camera: bool = False  # render the detector's ROI, full frame when lost
    lighting: float = 1.0  # scales the room's lights
    detection: FaceDetectionParams = field(
        default_factory=FaceDetectionParams)
    tracker: TrackerTuning = field(default_factory=TrackerTuning)
    face_diameter: float = 0.16  # d_f assumed by (5.5) [m]
    control: FaceFollowingParams = field(default_factory=FaceFollowingParams)
    altitude_rate: Literal["luenberger", "chebyshev"] = "luenberger"
    luenberger_bandwidth: float = 8.0  # double pole of (5.20) [rad/s]
    chebyshev_ripple: float = 0.5  # [dB]
    chebyshev_cutoff: float = 8.0  # [Hz] (5.17)
    log_period: float = 0.01  # truth and command [s]
    frames_at: tuple[float, ...] = (4.0, 12.0, 20.0, 40.0)  # Fig. 5-4 [s]

    def __post_init__(self):
        super().__post_init__()
        require(self.camera_rate > 0, "camera_rate", "must be > 0 Hz")
        require(self.lighting > 0, "lighting", "must be > 0")
        require(self.face_diameter > 0, "face_diameter", "must be > 0 m")
        require(self.luenberger_bandwidth > 0, "luenberger_bandwidth",
                "must be > 0 rad/s")
        require(self.log_period > 0, "log_period", "must be > 0 s")
        ratio = self.camera_rate / self.detection.rate
        require(self.detection.rate <= self.camera_rate
                and abs(ratio - round(ratio)) < 1e-9, "detection.rate",
                f"must divide the camera rate {self.camera_rate} Hz "
                "(e.g. 30, 15, 10, 6)")
        require(self.chebyshev_cutoff < 0.5 * self.ultrasonic.rate_hz,
                "chebyshev_cutoff", "must be below half the altimeter rate")

    # --- the systems' parameters, derived -------------------------------
    def camera_params(self):
        from uavlab.systems.sensors.cameras import FORWARD_CAMERA

        return replace(FORWARD_CAMERA, rate=self.camera_rate)

    def detection_params(self) -> FaceDetectionParams:
        """The detector's parameters as the run's face block seeds them
        (``detection.seed`` is the stream id; for re-rendering the image
        noise the detector saw)."""
        return seeded(self.detection, self.seed)

    def relative_position_params(self, camera):
        return _relative_position_params(camera, self.face_diameter)

    def tracker_params(self, camera):
        """(5.1)-(5.3) at the detection period, chi_init the set-point
        circle."""
        return self.tracker.params(self.detection, camera,
                                   distance=self.control.distance,
                                   face_diameter=self.face_diameter)

    def luenberger_params(self):
        return luenberger_for(self.ultrasonic, self.luenberger_bandwidth)

    def chebyshev_params(self):
        return chebyshev_for(self.ultrasonic, cutoff=self.chebyshev_cutoff,
                             ripple=self.chebyshev_ripple)


def build(config: FaceFollowerConfig, session=None) -> BuiltRun:
    from uavlab.diagrams.face_follower import build_face_follower
    from uavlab.simulate import truth_check

    c = config
    camera = c.camera_params()
    h = build_face_follower(
        walker=c.walker, lighting=c.lighting, camera=camera,
        detection=c.detection, tracker=c.tracker_params(camera),
        face_diameter=c.face_diameter, vehicle=c, sensors=c,
        luenberger=c.luenberger_params(), chebyshev=c.chebyshev_params(),
        control=c.control, altitude_rate=c.altitude_rate, seed=c.seed,
        windowed_camera=c.windowed_camera)
    b, face = h.builder, h.face
    rec = SignalRecorder(b)
    log_truth(rec, h.plant.GetOutputPort("state"), c.log_period)
    rec.add("walker", h.walker.GetOutputPort("face_position"),
            {"face_position": slice(0, 3)}, period=1.0 / c.camera_rate)
    period = c.detection.period
    _log_mux(b, rec, "vision", [
        ("relative_position", face["relative_position"], 3),
        ("relative_position_true", h.truth["relative_position_true"], 3),
        ("detections", face["detection_count"], 1),
        ("roi", face["searched_roi"], 5)], period)
    _log_mux(b, rec, "tracker", [
        ("state", face["tracker_state"], 6),
        (("acquired", "lost", "case"), face["tracker_status"], 3),
        ("measurement", face["tracker_measurement"], 3)], period)
    _log_mux(b, rec, "altitude", [
        ("luenberger", h.altitude["altitude_state_luenberger"], 2),
        ("chebyshev", h.altitude["altitude_state_chebyshev"], 2),
        ("measured", h.sensors["altitude"], 1)], c.ultrasonic.period)
    log_command(rec, h.controller.GetOutputPort("command"), ARDRONE_COMMAND,
                c.log_period)
    diagram = b.Build()
    return BuiltRun(diagram=diagram, recorder=rec,
                    check=truth_check(h.plant), handles=h)


def _log_mux(builder, recorder, group: str, entries, period: float) -> None:
    """One log group from several ports on one clock (a C++ Multiplexer):
    ``entries`` are (name or names, port, size); a 1-entry name is logged
    as a scalar, a tuple of names as one scalar each."""
    from pydrake.systems.primitives import Multiplexer

    mux = builder.AddNamedSystem(f"{group}_log", Multiplexer(
        [size for _, _, size in entries]))
    signals, k = {}, 0
    for i, (name, port, size) in enumerate(entries):
        builder.Connect(port, mux.get_input_port(i))
        if isinstance(name, tuple):
            signals.update({n: k + j for j, n in enumerate(name)})
        else:
            signals[name] = k if size == 1 else slice(k, k + size)
        k += size
    recorder.add(group, mux.get_output_port(0), signals, period=period)


# --- metrics ---------------------------------------------------------------

def _rms(v) -> float:
    v = np.asarray(v, dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def tracking_samples(config: FaceFollowerConfig, log: dict) -> np.ndarray:
    """Boolean mask of the vision samples where the tracker holds a face
    (and the sample's image exists: the first pass has no frame yet)."""
    t = np.asarray(log["vision/t"])
    acquired = np.asarray(log["tracker/acquired"]).reshape(-1) > 0.5
    return acquired & (t > config.detection.period)


def face_assignment(config: FaceFollowerConfig, log: dict):
    """Per vision sample: 0 on the target, 1 on another face, 2 on neither
    (or not tracking). The tracked circle is on a face when within one
    face diameter of that face's projected circle."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from uavlab.systems.plants.walker import other_faces
    from uavlab.systems.sensors.cameras import world_to_camera
    from uavlab.systems.vision.relative_position import (
        camera_to_thesis,
        face_circle,
    )

    camera = config.camera_params()
    rp = config.relative_position_params(camera)
    t = np.asarray(log["vision/t"])
    chi = np.asarray(log["tracker/state"])[:, :3]
    true_rel = np.asarray(log["vision/relative_position_true"])
    tracking = tracking_samples(config, log)
    others = other_faces(config.walker)
    tt = np.asarray(log["truth/t"])
    pos = np.asarray(log["truth/position"])
    rpy = np.asarray(log["truth/rpy"])
    out = np.full(len(t), 2, dtype=int)
    image_delay = config.detection.period  # the estimate is one pass old
    for k in range(len(t)):
        if not tracking[k]:
            continue
        target = face_circle(*true_rel[k], rp)
        d = max(target[2], 1.0)
        if math.hypot(chi[k, 0] - target[0], chi[k, 1] - target[1]) < d:
            out[k] = 0
            continue
        ti = t[k] - image_delay
        state = [np.interp(ti, tt, pos[:, i]) for i in range(3)] + \
            [np.interp(ti, tt, rpy[:, i]) for i in range(3)]
        X_WB = RigidTransform(RollPitchYaw(*state[3:]), state[:3])
        for p in camera_to_thesis(world_to_camera(X_WB, camera, others)):
            if p[1] <= 0.1:
                continue
            c = face_circle(*p, rp)
            if math.hypot(chi[k, 0] - c[0], chi[k, 1] - c[1]) < c[2]:
                out[k] = 1
                break
    return out


def metrics(config: FaceFollowerConfig, log: dict) -> dict:
    from uavlab.systems.estimators.kalman import CASE_DETECTION

    est = np.asarray(log["vision/relative_position"])
    true = np.asarray(log["vision/relative_position_true"])
    tracking = tracking_samples(config, log)
    assignment = face_assignment(config, log)
    out = {}
    for i, axis in enumerate("xyz"):
        # Over every sample with a tracked face, on the target or not.
        out[f"rmse_{axis}"] = {
            "value": _rms(est[tracking, i] - true[tracking, i]),
            "thesis": THESIS_RMSE[axis], "unit": "m"}
    valid = np.asarray(log["vision/t"]) > config.detection.period
    distance = config.control.distance
    out["following_depth_rms"] = {
        "value": _rms(true[valid, 1] - distance), "unit": "m"}
    out["following_depth_max"] = {
        "value": float(np.max(np.abs(true[valid, 1] - distance))),
        "unit": "m"}
    out["following_lateral_rms"] = {"value": _rms(true[valid, 0]),
                                    "unit": "m"}
    out["following_vertical_rms"] = {"value": _rms(true[valid, 2]),
                                     "unit": "m"}
    case = np.asarray(log["tracker/case"]).reshape(-1)
    out["detection_rate"] = {
        "value": float(np.mean(case[valid] == CASE_DETECTION)),
        "unit": "fraction of passes with the tracked face detected"}
    out["detection_passes_per_s"] = {"value": config.detection.rate,
                                     "thesis": 6.0, "unit": "Hz"}
    detections = np.asarray(log["vision/detections"]).reshape(-1)
    out["mean_detections_per_pass"] = {
        "value": float(np.mean(detections[valid])), "unit": ""}
    full = np.asarray(log["vision/roi"])[:, 4] > 0.5
    out["full_frame_passes"] = {"value": int(np.sum(full[valid])),
                                "unit": "passes"}
    out["tracking_fraction"] = {"value": float(np.mean(tracking[valid])),
                                "unit": ""}
    out["wrong_face_frames"] = {"value": int(np.sum(assignment == 1)),
                                "thesis": 0, "unit": "frames"}
    out["off_face_frames"] = {
        "value": int(np.sum(tracking & (assignment == 2))), "unit": "frames"}
    # Fig. 5-6: the two altitude-speed estimates against the true speed.
    t_a = np.asarray(log["altitude/t"])
    zd = np.interp(t_a, np.asarray(log["truth/t"]),
                   np.asarray(log["truth/velocity"])[:, 2])
    settled = t_a > 1.0
    for name in ("luenberger", "chebyshev"):
        est_zd = np.asarray(log[f"altitude/{name}"])[:, 1]
        out[f"altitude_rate_rmse_{name}"] = {
            "value": _rms(est_zd[settled] - zd[settled]), "unit": "m/s"}
    return out


def plots(config: FaceFollowerConfig, log: dict, folder) -> list:
    from uavlab.blocks.face_figures import make_plots

    return make_plots(config, log, folder,
                      tracking=tracking_samples(config, log),
                      thesis_rmse=THESIS_RMSE)


def replay(config: FaceFollowerConfig, log: dict, rep) -> None:
    from uavlab.blocks.face_figures import make_replay

    make_replay(config, log, rep)


def phases_duration(config: FaceFollowerConfig) -> float:
    """The walker's whole programme (walks, pauses, head dips: the
    metrics of Figs. 5-7..5-12 look at all of it)."""
    return config.walker.duration


def has_randomness(config: FaceFollowerConfig) -> bool:
    """The IMU's, the optic flow's and the ultrasonic's noise (and the
    detector's image noise, when on) are seeded from the run's seed."""
    imu = any(v > 0 for k, v in vars(config.imu).items()
              if k.endswith("_std"))
    return (imu or config.optic_flow.noise_std > 0
            or config.ultrasonic.noise_std > 0
            or config.detection.noise_std > 0)


SCENARIO = Scenario(
    name="face-follower",
    description="Face-follower UAV: Haar + Kalman + PD, 2 m from a walking "
                "face (ch. 5, Figs. 5-4..5-12)",
    config_type=FaceFollowerConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="5.3-5.5, Figs. 5-4, 5-6 to 5-12",
    min_duration=phases_duration,
    randomness=has_randomness,
)

if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
