"""Scenario ``formation``: leader-follower flight by face following (7.4).

The thesis's future work 7.4: "attach the image of a face to another
quadrotor and use the developed system for formation flight". A leader
AR.Drone flies the 3 m lemniscate (or a rectangle, ``formation.path``)
with a face plate on its back; ``formation.followers`` AR.Drones keep a
slot behind the one ahead (``formation.shape=chain``) or beside and behind
the leader (``v``: followers alternate left and right; the third and
fourth follow the first and second) using only the ch. 5 chain on their
own rendered forward camera -- Haar detection, the Kalman tracker
(5.1)-(5.3), depth from the face size (5.5)-(5.6), the PD (5.13)-(5.15)
-- their own IMU (yaw), optic flow and ultrasonic (altitude rate,
Luenberger (5.18)-(5.21)). Every drone a follower follows carries a face
plate (a face is seen only from behind). The drones repel each other with
the saturated field (4.23)-(4.25) on their *estimated* separations (the
vision chains' relative positions and the IMUs, `FormationSeparations`),
and a follower that loses its leader hovers and reacquires with the
tracker's full-frame search (`FormationSlot`).

``--set formation.shape=v``, ``--set formation.followers=3``,
``--set formation.path=rectangle``, ``--set formation.period=30``,
``--set room.enabled=true`` (the textured room of ch. 4 around the flight).

Built by ``uavlab/diagrams/formation.py`` on the blocks (drone camera, face
tracking, altitude rate, inertial sensors); follower i's systems are
``follower<i>_*`` and its noise streams instance i (:mod:`uavlab.blocks.seeding`).

Each follower's camera is rendered only at the detection rate (6 Hz, the
rate the thesis's face node published at, ch. 5.2) and, while it tracks,
only the window its detector reads next (`WindowedColorCamera`: the ROI
around the tracker's prediction, the same pixels as that window of the
640x360 frame; the full frame while lost); ``bench/formation.py`` prints
what each part costs. Each follower's PD gets its leader's velocity as
the reference velocity of (5.13) (``feedforward``: from its own tracker's
circle rate, optic flow, altitude and yaw rates, low-passed 1 s; lateral
gain 1, forward 0.5), which removes most of the PD's lag k_d v / k_p.

The default run's following RMSE, min separation and real-time factor:
the README's formation row (other laps and ``shape=v``:
``bench/RESULTS.md``; costs: ``python bench/formation.py``).

Log groups: ``truth/*`` (the leader), ``follower<i>_truth/*``,
``reference/*``, ``follower<i>_vision/{relative_position,
relative_position_true, face_valid, hovering, detections}`` (at the
detection rate, thesis camera axes), ``follower<i>_feedforward/
face_velocity`` (the leader's velocity fed to the PD, thesis axes),
``follower<i>_command/*`` and
``command/*`` (the leader's), ``separations/estimated_<a><b>`` (the
vision-estimated centre-to-centre distance of pair a, b; NaN unknown).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Literal

import numpy as np

from uavlab.blocks.block import RunConfig
from uavlab.blocks.face import TrackerTuning, chebyshev_for, luenberger_for
from uavlab.blocks.logs import (
    ARDRONE_COMMAND,
    log_command,
    log_reference,
    log_truth,
)
from uavlab.blocks.sensors import InertialSensorsConfig
from uavlab.blocks.vehicles import ArDroneConfig
from uavlab.blocks.visual import RoomParams
from uavlab.config import require
from uavlab.metrics import metric
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.systems.controllers.face_following import FaceFollowingParams
from uavlab.systems.controllers.formation import (
    SeparationRepulsionParams,
    SeparationsParams,
    SlotParams,
)
from uavlab.systems.controllers.pd import PDGains
from uavlab.systems.plants.face_plate import FacePlateParams
from uavlab.systems.references import ReferenceConfig
from uavlab.systems.sensors.altimeter import UltrasonicParams
from uavlab.systems.vision.face_detection import FaceDetectionParams
from uavlab.systems.vision.relative_position import FaceVelocityParams

THESIS_RMSE = {"x": 0.1294, "y": 0.2392, "z": 0.1802}  # ch. 5.5.1 [m]
MIN_SEPARATION = 0.6  # target, centre to centre [m] (issue 15)


@dataclass(frozen=True)
class FormationParams:
    """The formation (``formation.*``).

    followers: how many followers (1-9: one noise instance each).
    shape: chain (each behind the one ahead) | v (alternately left and
        right of the leader; followers 3, 4 behind 1, 2).
    path: the leader's reference: lemniscate (``size`` long axis, ``period``
        per lap) | rectangle (``rectangle`` [long, short] m, ``segment_time``
        per side, ``dwell_time`` per corner).
    altitude: flight height [m].
    distance: camera -> face depth set-point y_w [m] (the centres are
        distance + 0.45 m apart: camera in the nose, plate behind the rotors).
    lateral: a V follower's sideways set-point x_w [m].
    """

    followers: int = 2
    _BOUNDS = {"followers": (1, 9)}  # uavlab.config: upper bounds
    shape: Literal["chain", "v"] = "chain"
    path: Literal["lemniscate", "rectangle"] = "lemniscate"
    altitude: float = 1.2
    size: float = 3.0
    period: float = 50.0
    rectangle: tuple[float, float] = (3.0, 1.5)
    segment_time: float = 8.0
    dwell_time: float = 2.0
    ramp_time: float = 6.0
    start_time: float = 2.0
    distance: float = 1.5
    lateral: float = 0.8

    def __post_init__(self):
        require(1 <= self.followers <= 9, "followers", "must be in 1..9")
        require(self.shape in ("chain", "v"), "shape", "must be chain|v")
        require(self.path in ("lemniscate", "rectangle"), "path",
                "must be lemniscate|rectangle")
        require(0.3 <= self.altitude <= 2.5, "altitude",
                "must be in [0.3, 2.5] m (the ultrasonic's range)")
        require(self.size > 0, "size", "must be > 0 m")
        require(self.period > 0, "period", "must be > 0 s")
        require(len(self.rectangle) == 2 and min(self.rectangle) > 0,
                "rectangle", "must be [long, short] > 0 m")
        require(self.segment_time > 0, "segment_time", "must be > 0 s")
        require(self.dwell_time >= 0, "dwell_time", "must be >= 0 s")
        require(self.ramp_time >= 0, "ramp_time", "must be >= 0 s")
        require(self.start_time >= 0, "start_time", "must be >= 0 s")
        require(0.6 <= self.distance <= 2.5, "distance",
                "must be in [0.6, 2.5] m (the face must stay > 20 px)")
        require(0 <= self.lateral <= self.distance, "lateral",
                "must be in [0, distance] m (inside the camera's view)")

    def targets(self) -> tuple:
        """The drone each follower sees (0: the leader)."""
        if self.shape == "chain":
            return tuple(range(self.followers))
        return tuple(0 if i <= 2 else i - 2
                     for i in range(1, self.followers + 1))

    def slots(self) -> tuple:
        """Each follower's `SlotParams`: in a V, odd followers sit to the
        leader's left (the face to the image's right, x_w > 0)."""
        if self.shape == "chain":
            return (SlotParams(self.distance),) * self.followers
        return tuple(SlotParams(self.distance,
                                self.lateral if i % 2 else -self.lateral)
                     for i in range(1, self.followers + 1))

    def reference(self) -> ReferenceConfig:
        if self.path == "lemniscate":
            return ReferenceConfig(
                shape="lemniscate", size=self.size, period=self.period,
                altitude=self.altitude, ramp_time=self.ramp_time,
                start_time=self.start_time)
        a, b = 0.5 * self.rectangle[0], 0.5 * self.rectangle[1]
        z = self.altitude
        # Long side across the followers' view (world y), from the centre.
        corners = ((0.0, 0.0, z), (0.0, a, z), (b, a, z), (b, -a, z),
                   (0.0, -a, z), (0.0, 0.0, z))
        return ReferenceConfig(
            shape="waypoints", waypoints=corners, loop=True,
            segment_time=self.segment_time, dwell_time=self.dwell_time,
            start_time=self.start_time, altitude=z)


@dataclass(frozen=True)
class RoomConfig:
    """The textured room of ch. 4 (``uavlab/systems/plants/world.py``) around the
    formation. Off by default, as face-follower's walls: under llvmpipe its
    textured walls and floor cost ~2.5x the render of the lit grey room
    (the renderer's clear colour and lights, ``add_room_renderer``), which
    every camera sees with the other drones either way."""

    enabled: bool = False
    wall_distance: float = 4.5
    obstacles: bool = False
    texture_seed: int = 7

    def params(self) -> RoomParams | None:
        if not self.enabled:
            return None
        return RoomParams(wall_distance=self.wall_distance,
                          obstacles=self.obstacles,
                          texture_seed=self.texture_seed)


def _altimeter() -> UltrasonicParams:
    # The AR.Drone's ultrasound through the navdata, as in face-follower.
    return UltrasonicParams(rate_hz=75.0, noise_std=0.003, resolution=0.001)


def _detection() -> FaceDetectionParams:
    # The face-follower's pipeline at the thesis's 6 Hz (ch. 5.2).
    return FaceDetectionParams(rate=6.0)


def _tracker() -> TrackerTuning:
    # n of (5.2): 3 passes at 6 Hz, 0.5 s without a face before chi_init
    # (face-follower: 8 at 15 Hz).
    return TrackerTuning(lost_trigger=3)


def _follower_gains() -> PDGains:
    return FaceFollowingParams().pd


@dataclass(frozen=True)
class FormationConfig(InertialSensorsConfig, ArDroneConfig, RunConfig):
    """Formation flight on the face chain (7.4): the run's fields, every
    drone's AR.Drone and inertial-sensor sections (`uavlab.blocks.vehicles`,
    `uavlab.blocks.sensors`; the ultrasonic is the AR.Drone's own, `_altimeter`)
    and the formation's fields below."""

    duration: float = 50.0  # one lemniscate lap
    ultrasonic: UltrasonicParams = field(default_factory=_altimeter)
    formation: FormationParams = field(default_factory=FormationParams)
    plate: FacePlateParams = field(default_factory=FacePlateParams)
    room: RoomConfig = field(default_factory=RoomConfig)
    lighting: float = 1.0
    # The forward camera streams 640x360 at 30 fps (ch. 2.2.1); only the
    # frames the detector reads are rendered (6 Hz: the rate the thesis's
    # face node published at, ch. 5.2), and of each only the window the
    # detector reads next (the ROI around the tracker's prediction).
    camera_rate: float = 6.0  # rendered frames: the detection rate [Hz]
    windowed_camera: bool = True  # render the detector's ROI, full frame when lost
    detection: FaceDetectionParams = field(
        default_factory=_detection)
    tracker: TrackerTuning = field(default_factory=_tracker)
    face_diameter: float = 0.16  # d_f assumed by (5.5) [m]
    follower_gains: PDGains = field(default_factory=_follower_gains)
    # The leader's velocity from each follower's own tracker (circle
    # rate), optic flow, altitude and yaw rates, fed to its PD (5.13) as
    # the reference velocity (gains 0: none, the thesis's PD alone).
    feedforward: FaceVelocityParams = field(
        default_factory=FaceVelocityParams)
    leader_gains: PDGains = field(default_factory=PDGains)
    altitude_rate: Literal["luenberger", "chebyshev"] = "luenberger"
    luenberger_bandwidth: float = 8.0  # [rad/s]
    chebyshev_ripple: float = 0.5  # [dB]
    chebyshev_cutoff: float = 8.0  # [Hz]
    separations: SeparationsParams = field(
        default_factory=SeparationsParams)
    repulsion: SeparationRepulsionParams = field(
        default_factory=SeparationRepulsionParams)
    log_period: float = 0.02  # truth and command [s]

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
                f"must divide the camera rate {self.camera_rate} Hz")
        require(self.chebyshev_cutoff < 0.5 * self.ultrasonic.rate_hz,
                "chebyshev_cutoff", "must be below half the altimeter rate")
        require(abs(self.plate.face_diameter - self.face_diameter) < 1e-12,
                "plate.face_diameter", "must equal face_diameter (d_f of "
                "(5.5) is the plate's face)")

    def camera_params(self):
        from uavlab.systems.sensors.cameras import FORWARD_CAMERA

        return replace(FORWARD_CAMERA, rate=self.camera_rate)

    def tracker_params(self, camera):
        return self.tracker.params(self.detection, camera,
                                   distance=self.formation.distance,
                                   face_diameter=self.face_diameter)

    def luenberger_params(self):
        return luenberger_for(self.ultrasonic, self.luenberger_bandwidth)

    def chebyshev_params(self):
        return chebyshev_for(self.ultrasonic, cutoff=self.chebyshev_cutoff,
                             ripple=self.chebyshev_ripple)


def build(config: FormationConfig, session=None) -> BuiltRun:
    from uavlab.diagrams.formation import build_formation
    from uavlab.simulate import truth_check

    c = config
    camera = c.camera_params()
    h = build_formation(
        reference=c.formation.reference(), slots=c.formation.slots(),
        targets=c.formation.targets(), plate=c.plate, room=c.room.params(),
        lighting=c.lighting, camera=camera, detection=c.detection,
        tracker=c.tracker_params(camera), face_diameter=c.face_diameter,
        vehicle=c, leader_gains=c.leader_gains, sensors=c,
        luenberger=c.luenberger_params(), chebyshev=c.chebyshev_params(),
        control=FaceFollowingParams(c.formation.distance, c.follower_gains),
        altitude_rate=c.altitude_rate, separations=c.separations,
        repulsion=c.repulsion, seed=c.seed,
        windowed_camera=c.windowed_camera, feedforward=c.feedforward)
    b = h.builder
    rec = SignalRecorder(b)
    log_truth(rec, h.leader.GetOutputPort("state"), c.log_period)
    log_reference(rec, h.reference.GetOutputPort("reference"), c.log_period)
    log_command(rec, h.leader_repulsion.GetOutputPort("command"),
                ARDRONE_COMMAND, c.log_period)
    for f in h.followers:
        log_truth(rec, f.plant.GetOutputPort("state"), c.log_period,
                  group=f"{f.name}_truth")
        log_command(rec, f.repulsion.GetOutputPort("command"),
                    ARDRONE_COMMAND, c.log_period, group=f"{f.name}_command")
        _log_mux(b, rec, f"{f.name}_vision", [
            ("relative_position", f.face["relative_position"], 3),
            ("relative_position_true", f.truth["relative_position_true"], 3),
            ("face_valid", f.face["face_valid"], 1),
            ("hovering", f.slot_system.GetOutputPort("hovering"), 1),
            ("detections", f.face["detection_count"], 1)],
            c.detection.period)
        if f.face_velocity is not None:
            rec.add(f"{f.name}_feedforward",
                    f.face_velocity.GetOutputPort("face_velocity"),
                    {"face_velocity": slice(0, 3)}, period=c.log_period)
    pairs = list(combinations(range(len(h.followers) + 1), 2))
    rec.add("separations", h.separations.GetOutputPort("separations"),
            {f"estimated_{a}{b_}": k for k, (a, b_) in enumerate(pairs)},
            period=c.log_period)
    checks = [truth_check(p, name=n) for p, n in zip(
        h.plants, ["leader"] + [f.name for f in h.followers])]

    def check(root_context):
        for one in checks:
            reason = one(root_context)
            if reason:
                return reason
        return None

    return BuiltRun(diagram=b.Build(), recorder=rec, check=check, handles=h)


def _log_mux(builder, recorder, group: str, entries, period: float) -> None:
    """One log group from several ports on one clock (one Multiplexer)."""
    from pydrake.systems.primitives import Multiplexer

    mux = builder.AddNamedSystem(f"{group}_log", Multiplexer(
        [size for _, _, size in entries]))
    signals, k = {}, 0
    for i, (name, port, size) in enumerate(entries):
        builder.Connect(port, mux.get_input_port(i))
        signals[name] = k if size == 1 else slice(k, k + size)
        k += size
    recorder.add(group, mux.get_output_port(0), signals, period=period)


# --- metrics ---------------------------------------------------------------

def _rms(v) -> float:
    v = np.asarray(v, dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def follower_names(config: FormationConfig) -> list:
    return [f"follower{i}" for i in range(1, config.formation.followers + 1)]


def drone_groups(config: FormationConfig) -> list:
    """The truth group of every drone, the leader first."""
    return ["truth"] + [f"{n}_truth" for n in follower_names(config)]


def true_separations(config: FormationConfig, log: dict) -> dict:
    """{(a, b): centre-to-centre distance (n,)} on the common truth clock."""
    pos = [np.asarray(log[f"{g}/position"]) for g in drone_groups(config)]
    n = min(len(p) for p in pos)
    return {(a, b): np.linalg.norm(pos[a][:n] - pos[b][:n], axis=1)
            for a, b in combinations(range(len(pos)), 2)}


def _vision_samples(config: FormationConfig, log: dict, name: str):
    t = np.asarray(log[f"{name}_vision/t"])
    return t > config.detection.period  # the first pass has no image yet


def metrics(config: FormationConfig, log: dict) -> dict:
    out = {}
    slots = config.formation.slots()
    for name, slot in zip(follower_names(config), slots):
        g = f"{name}_vision"
        keep = _vision_samples(config, log, name)
        est = np.asarray(log[f"{g}/relative_position"])[keep]
        true = np.asarray(log[f"{g}/relative_position_true"])[keep]
        valid = np.asarray(log[f"{g}/face_valid"]).reshape(-1)[keep] > 0.5
        err = true - slot.set_point
        for i, axis in enumerate("xyz"):
            out[f"{name}_offset_rmse_{axis}"] = metric(
                _rms(err[:, i]), "m", thesis=THESIS_RMSE[axis],
                note="true relative position of the face vs the slot's "
                     "set-point, every detection pass")
        for i, axis in enumerate("xyz"):
            out[f"{name}_vision_rmse_{axis}"] = metric(
                _rms(est[valid, i] - true[valid, i]), "m",
                thesis=THESIS_RMSE[axis],
                note="vision estimate vs truth while tracked")
        out[f"{name}_lost_frames"] = metric(
            int(np.sum(~valid)), "frames",
            note="detection passes with the leader not tracked")
        out[f"{name}_tracking_fraction"] = metric(
            float(np.mean(valid)) if valid.size else math.nan, "")
    seps = true_separations(config, log)
    min_pair = min(seps, key=lambda k: float(np.min(seps[k])))
    out["min_separation"] = metric(
        float(np.min(seps[min_pair])), "m", thesis=MIN_SEPARATION,
        note=f"true, centre to centre, any pair (closest: drones "
             f"{min_pair[0]} and {min_pair[1]}); target > 0.6 m")
    est = [np.asarray(log[k]) for k in log
           if k.startswith("separations/estimated_")]
    est = np.concatenate(est) if est else np.array([])
    est = est[np.isfinite(est)]
    out["min_estimated_separation"] = metric(
        float(np.min(est)) if est.size else math.nan, "m",
        note="the vision chains' estimate the repulsion acts on")
    return out


# --- plots and replay ---------------------------------------------------------

def plots(config: FormationConfig, log: dict, folder) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    names = ["leader"] + follower_names(config)

    fig, ax = plt.subplots(figsize=(7, 6))
    ref = np.asarray(log["reference/position"])
    ax.plot(ref[:, 0], ref[:, 1], "k:", lw=1, label="leader reference")
    for g, n in zip(drone_groups(config), names):
        p = np.asarray(log[f"{g}/position"])
        ax.plot(p[:, 0], p[:, 1], lw=1.2, label=n)
        ax.plot(p[0, 0], p[0, 1], "o", ms=4, color=ax.lines[-1].get_color())
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"formation ({config.formation.shape}, "
                 f"{config.formation.path}): top view")
    paths.append(_save(fig, folder / "formation_top_view.png"))

    slots = config.formation.slots()
    fig, axes = plt.subplots(3, len(slots), figsize=(5 * len(slots), 7),
                             sharex=True, squeeze=False)
    labels = ("x_w lateral [m]", "y_w depth [m]", "z_w vertical [m]")
    for j, (n, slot) in enumerate(zip(follower_names(config), slots)):
        g = f"{n}_vision"
        t = np.asarray(log[f"{g}/t"])
        est = np.asarray(log[f"{g}/relative_position"])
        true = np.asarray(log[f"{g}/relative_position_true"])
        for i in range(3):
            a = axes[i, j]
            a.plot(t, true[:, i], lw=1.2, label="true")
            a.plot(t, est[:, i], lw=0.8, alpha=0.8, label="vision")
            a.axhline(slot.set_point[i], color="k", ls="--", lw=0.8,
                      label="offset")
            a.set_ylabel(labels[i])
            a.grid(True, alpha=0.3)
        axes[0, j].set_title(f"{n}: relative position of its leader's face")
        axes[-1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8)
    paths.append(_save(fig, folder / "formation_relative_position.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    t = np.asarray(log["truth/t"])
    for (a, b), d in true_separations(config, log).items():
        line, = ax.plot(t[:len(d)], d, lw=1.2,
                        label=f"{names[a]}-{names[b]} true")
        key = f"separations/estimated_{a}{b}"
        if key in log:
            ts = np.asarray(log["separations/t"])
            ax.plot(ts, np.asarray(log[key]), ls=":", lw=1,
                    color=line.get_color(), label="estimated")
    ax.axhline(MIN_SEPARATION, color="r", ls="--", lw=1, label="0.6 m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("centre-to-centre separation [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    paths.append(_save(fig, folder / "formation_separation.png"))
    return paths


def _save(fig, path):
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def replay(config: FormationConfig, log: dict, rep) -> None:
    from uavlab.replay import BLUE, GREEN, ORANGE, RED

    colors = [BLUE, ORANGE, GREEN, RED]
    rep.add_trajectory_line("reference", log["reference/position"],
                            (0.3, 0.3, 0.3, 1.0), width=1.0)
    for k, g in enumerate(drone_groups(config)):
        color = colors[k % len(colors)]
        rep.add_trajectory_line(f"{g}_path", log[f"{g}/position"], color)
        rep.add_drone(g, log[f"{g}/t"], log[f"{g}/position"],
                      log[f"{g}/rpy"], arm_length=config.ardrone.arm_length,
                      body_color=color)


def phases_duration(config: FormationConfig) -> float:
    """One lap of the leader's path: the lemniscate's period, or the
    rectangle's five legs (each side flown and dwelt at) after the start."""
    f = config.formation
    if f.path == "lemniscate":
        return f.period
    return f.start_time + 5 * (f.segment_time + f.dwell_time)


def has_randomness(config: FormationConfig) -> bool:
    """The followers' IMU, optic flow and ultrasonic noise (and the
    detector's image noise) are seeded: any noise makes the seed matter."""
    imu = any(v > 0 for k, v in vars(config.imu).items()
              if k.endswith("_std"))
    return (imu or config.optic_flow.noise_std > 0
            or config.ultrasonic.noise_std > 0
            or config.detection.noise_std > 0)


SCENARIO = Scenario(
    name="formation",
    description="Formation flight by face following: a leader with a face "
                "plate, followers on the ch. 5 chain, repulsion (4.23) on "
                "estimated separations (7.4)",
    config_type=FormationConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="7.4 (future work), 5.3-5.5, (4.23)-(4.25)",
    min_duration=phases_duration,
    randomness=has_randomness,
)

if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
