"""Scenario ``haptic-teleop``: collision-free haptic teleoperation, 4.5.2.

A pilot flies the AR.Drone through a Novint Falcon and tries repeatedly to
crash it into a frontal wall, slowly first and then fast (Figs. 4-9 to
4-11). The wall distance feeds the repulsive force of (4.27) back to the
pilot's hand, which gives way and so stops the drone. ``--set
feedback=false`` removes the repulsive force and shows the crash it
prevents. ``--live`` lets a person fly it from the browser (Meshcat keys or
gamepad standing in for the handle, `uavlab.systems.operators.meshcat_handle`).

Log groups: ``truth/*`` (100 Hz), ``haptic/position`` (encoder, N x 3),
``haptic/force`` (applied, N x 3), ``haptic/repulsive_force``,
``haptic/hand_force``, ``pilot/intent`` (the goal, N x 3),
``pilot/segment``, ``pilot/wanted_velocity``, ``pilot/hand_point``,
``command/*`` (Fig. 4-11), ``obstacle/distance_true``,
``obstacle/distance_estimate``, ``obstacle/valid`` (30 Hz); with
``obstacle.source=vision`` also ``visual_ekf/*`` (`uavlab.blocks.logs.log_estimate`),
``slam/*``, ``vision/*`` and ``map/points`` (`uavlab.blocks.visual`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uavlab.blocks.logs import (
    ARDRONE_COMMAND,
    log_command,
    log_estimate,
    log_truth,
)
from uavlab.blocks.seeding import seeded
from uavlab.blocks.sensors import SensorsConfig
from uavlab.blocks.visual import (
    ForwardCameraParams,
    VisualLocalizationParams,
    log_visual_localization,
)
from uavlab.config import require
from uavlab.diagrams.haptic_teleop import (
    OBSTACLE_SOURCES,
    VisionSourceParams,
    build_haptic_teleop,
)
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario, live_capable
from uavlab.simulate import truth_check
from uavlab.systems.controllers.haptic import HapticTeleopParams
from uavlab.systems.operators.haptic_device import FalconParams
from uavlab.systems.operators.pilot import PilotParams
from uavlab.systems.plants.wall_contact import WallContactParams
from uavlab.systems.sensors.altimeter import UltrasonicParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams
from uavlab.systems.sensors.profiles import profile_params
from uavlab.systems.sensors.wall_distance import FrontalWall
from uavlab.systems.vision.obstacle_distance import ObstacleDistanceParams


@dataclass(frozen=True)
class ObstacleConfig:
    """Where the frontal distance d comes from."""

    # "true": the true distance to the wall; "vision": (4.22) on the sparse
    # map of the monocular SLAM on the rendered forward camera (chapter 4).
    # A str, not a Literal, so that ``--set obstacle.source=true`` (which
    # YAML reads as a boolean) is accepted.
    source: str = "true"
    rate: float = 30.0  # sampling, the forward camera's rate [Hz]
    # vision only: the SLAM + visual EKF (`uavlab.blocks.visual`), the (4.22)
    # window, and whether the camera renders only the frames the SLAM reads
    # (false: every frame, held; the setting the vision source was tuned on)
    slam: VisualLocalizationParams = field(
        default_factory=VisualLocalizationParams)
    distance: ObstacleDistanceParams = field(
        default_factory=ObstacleDistanceParams)
    camera_on_demand: bool = False

    def __post_init__(self):
        object.__setattr__(self, "source", str(self.source).lower())
        require(self.source in OBSTACLE_SOURCES, "source",
                f"got {self.source!r}; allowed: {'|'.join(OBSTACLE_SOURCES)}")
        require(math.isfinite(self.rate) and self.rate > 0, "rate",
                "must be > 0 Hz")


@dataclass(frozen=True)
class HapticTeleopConfig:
    """The experiment of 4.5.2; Table 4.1 gains in ``haptic``."""

    duration: float = 28.0
    seed: int = 0  # the pilot's variability and the vision's noise
    feedback: bool = True  # false: no repulsive force (PD centring kept)
    start: tuple[float, float, float] = (0.0, 0.0, 1.0)  # hovering [m]
    wall: FrontalWall = field(default_factory=FrontalWall)
    contact: WallContactParams = field(default_factory=WallContactParams)
    device: FalconParams = field(default_factory=FalconParams)
    haptic: HapticTeleopParams = field(default_factory=HapticTeleopParams)
    pilot: PilotParams = field(default_factory=PilotParams)
    obstacle: ObstacleConfig = field(default_factory=ObstacleConfig)
    # the vision source's inertial sensors (obstacle.source=vision)
    imu: ImuParams = field(default_factory=ImuParams)
    optic_flow: OpticFlowParams = field(default_factory=OpticFlowParams)
    ultrasonic: UltrasonicParams = field(default_factory=UltrasonicParams)
    # the error profile of the device's encoders and the vision's sensors
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    log_period: float = 0.01  # [s]
    min_distance_target: float = 0.2  # the target, for metrics [m]

    def __post_init__(self):
        require(math.isfinite(self.log_period) and self.log_period > 0,
                "log_period", "must be > 0 s")
        require(all(math.isfinite(v) for v in self.start), "start",
                "must be 3 finite numbers [m]")
        require(self.wall.face_x - self.start[0] > self.contact.hull_radius,
                "start", "must be in front of the wall (x < wall.face_x)")


@live_capable
def build(config: HapticTeleopConfig, session) -> BuiltRun:
    operator = None
    if session is not None and session.live:
        from uavlab.systems.operators.meshcat_handle import add_live_handle

        live = add_live_handle(config, session.meshcat)
        operator = live.handle
    c, o = config, config.obstacle
    profile = c.sensors.profile
    vision = None
    if o.source == "vision":
        vision = VisionSourceParams(
            camera=ForwardCameraParams(rate=o.rate,
                                       on_demand=o.camera_on_demand),
            visual=o.slam, distance=o.distance,
            imu=profile_params(profile, params=c.imu),
            optic_flow=profile_params(profile, params=c.optic_flow),
            ultrasonic=profile_params(profile, params=c.ultrasonic))
    # the encoders' noise (realistic profile), seeded by the run
    device = seeded(profile_params(profile, params=c.device), c.seed)
    h = build_haptic_teleop(
        start=c.start, feedback=c.feedback, wall=c.wall, contact=c.contact,
        device=device, haptic=c.haptic, pilot=c.pilot,
        obstacle_source=o.source, obstacle_rate=o.rate, vision=vision,
        seed=c.seed, operator=operator)
    page = None
    if session is not None and session.live:
        from uavlab.scenarios._haptic_teleop_station import (
            add_haptic_ground_station,
        )

        live.connect(h)
        page, _ = add_haptic_ground_station(h.builder, session.meshcat, h,
                                            live, config=config)
    rec = SignalRecorder(h.builder)
    period = config.log_period
    log_truth(rec, h.plant.GetOutputPort("state"), period)
    rec.add("haptic", h.haptic_signals.get_output_port(0),
            {"position": slice(0, 3), "force": slice(3, 6),
             "repulsive_force": 6, "hand_force": slice(7, 10)},
            period=period)
    if h.pilot.HasOutputPort("intent"):  # the scripted pilot
        rec.add("pilot", h.pilot.GetOutputPort("intent"),
                {"segment": 0, "intent": slice(1, 4),
                 "wanted_velocity": slice(4, 7), "hand_point": slice(7, 10)},
                period=period)
    else:  # a person at the browser
        rec.add("pilot", h.pilot.GetOutputPort("hand_point"),
                {"hand_point": slice(0, 3)}, period=period)
    log_command(rec, h.controller.GetOutputPort("command"), ARDRONE_COMMAND,
                period)
    rec.add("obstacle", h.obstacle_signals.get_output_port(0),
            {"distance_true": 0, "distance_estimate": 1, "valid": 2},
            period=1.0 / config.obstacle.rate)
    collect = None
    if h.vision is not None:
        visual = h.vision.visual
        log_estimate(h.builder, rec, "visual_ekf", visual, period)
        collect = log_visual_localization(h.builder, rec, visual,
                                          estimate_period=1.0 / o.rate)
    diagram = h.builder.Build()
    initialize = None
    if page is not None:  # $UAVLAB_GROUND_STATION_WAIT
        initialize = lambda context: page.wait_for_page()  # noqa: E731
    return BuiltRun(diagram=diagram, recorder=rec, collect=collect,
                    check=truth_check(h.plant), handles=h,
                    initialize=initialize)


def _aims_at_wall(config, segment) -> bool:
    return segment.target[0] >= config.wall.face_x


def segment_starts(config: HapticTeleopConfig, log=None) -> list:
    """When each intent segment began: from the log's ``pilot/segment``
    (the pilot's own, jittered start, `uavlab.systems.operators.pilot`:
    ``intent_timing_std``), None for a segment the run did not reach;
    without that log, the scripted starts before the run's end."""
    intent = config.pilot.intent
    if log is None or "pilot/segment" not in log:
        return [s.start if s.start < config.duration else None
                for s in intent]
    t = np.asarray(log["pilot/t"], float)
    seg = np.asarray(log["pilot/segment"], float)
    out = []
    for i in range(len(intent)):
        hit = np.flatnonzero(np.isfinite(seg) & (np.round(seg) == i))
        out.append(float(t[hit[0]]) if hit.size else None)
    return out


def attempt_windows(config: HapticTeleopConfig, log=None):
    """(start, end) of every attempt: from the start of an intent segment
    that aims at or past the wall to the next such start (or the end of
    the run). With a log, the pilot's actual starts (`segment_starts`);
    without, the scripted ones."""
    starts = [t for seg, t in zip(config.pilot.intent,
                                  segment_starts(config, log))
              if _aims_at_wall(config, seg) and t is not None]
    end = config.duration
    if log is not None and "truth/t" in log and len(log["truth/t"]):
        end = float(np.asarray(log["truth/t"])[-1]) + 1e-9
    return list(zip(starts, starts[1:] + [end]))


def true_wall_distance(config, log) -> tuple[np.ndarray, np.ndarray]:
    """Times and true centre-to-face distances from ``truth/position``."""
    t = np.asarray(log["truth/t"])
    x = np.asarray(log["truth/position"])[:, 0]
    return t, config.wall.face_x - x


def metrics(config: HapticTeleopConfig, log: dict) -> dict:
    t, d = true_wall_distance(config, log)
    out = {}
    # The scripted intent's attempts; a live run (no "pilot/intent") has none.
    windows = attempt_windows(config, log) if "pilot/intent" in log else []
    out["attempts"] = {"value": len(windows), "thesis": 4, "unit": ""}
    minima, speeds = [], []
    vx = np.asarray(log["truth/velocity"])[:, 0]
    for k, (a, b) in enumerate(windows):
        inside = (t >= a) & (t < b)
        if not np.any(inside):
            continue
        i = np.argmin(np.where(inside, d, np.inf))
        minima.append(float(d[i]))
        speeds.append(float(np.max(np.where(inside, vx, -np.inf))))
        out[f"attempt{k + 1}_min_distance"] = {
            "value": float(d[i]), "unit": "m"}
        out[f"attempt{k + 1}_max_speed"] = {
            "value": speeds[-1], "unit": "m/s"}
    out["min_wall_distance"] = {
        "value": float(np.min(d)) if d.size else math.nan, "unit": "m"}
    hull = config.contact.hull_radius
    out["collisions"] = {
        "value": int(sum(m < hull for m in minima)), "thesis": 0,
        "unit": "attempts"}
    contact = d < hull
    out["impact_speed"] = {
        "value": float(np.max(vx[contact])) if np.any(contact) else 0.0,
        "unit": "m/s"}
    out["below_target_attempts"] = {
        "value": int(sum(m < config.min_distance_target for m in minima)),
        "thesis": 0, "unit": "attempts"}
    valid = np.asarray(log["obstacle/valid"]) > 0.5
    err = (np.asarray(log["obstacle/distance_estimate"])
           - np.asarray(log["obstacle/distance_true"]))[valid]
    out["distance_valid_fraction"] = {
        "value": float(np.mean(valid)) if valid.size else 0.0, "unit": ""}
    out["distance_estimate_rmse"] = {
        "value": float(np.sqrt(np.mean(err ** 2))) if err.size else math.nan,
        "unit": "m"}
    force = np.asarray(log["haptic/force"])
    norms = np.linalg.norm(force, axis=1) if force.size else np.zeros(1)
    out["max_hand_force"] = {"value": float(np.max(norms)),
                             "thesis": config.device.max_force, "unit": "N"}
    out["max_repulsive_force"] = {
        "value": float(np.max(log["haptic/repulsive_force"])), "unit": "N"}
    return out


def _approach_segments(config, log):
    """(start, end) of the intent segments that aim at the wall (shaded),
    at the pilot's actual times (`segment_starts`)."""
    if "pilot/intent" not in log:
        return []
    starts = segment_starts(config, log)
    out = []
    for i, seg in enumerate(config.pilot.intent):
        if not _aims_at_wall(config, seg) or starts[i] is None:
            continue
        later = [t for t in starts[i + 1:] if t is not None]
        out.append((starts[i], min(later[0] if later else config.duration,
                                   config.duration)))
    return out


def _shade_attempts(ax, segments):
    for k, (a, b) in enumerate(segments):
        ax.axvspan(a, b, color="0.92", zorder=0)
        ax.text(a + 0.1, 0.97, f"attempt {k + 1}",
                transform=ax.get_xaxis_transform(), va="top", fontsize=7,
                color="0.4")


def plots(config: HapticTeleopConfig, log: dict, folder) -> list:
    """Figs. 4-9 (position toward the wall), 4-10 (feedback forces), 4-11
    (control inputs) and the handle with the wall distance."""
    from pathlib import Path

    import matplotlib.pyplot as plt

    folder = Path(folder)
    windows = _approach_segments(config, log)
    t = log["truth/t"]
    pos = log["truth/position"]
    face = config.wall.face_x
    hull = config.contact.hull_radius
    paths = []

    fig, ax = plt.subplots(figsize=(8, 4))
    _shade_attempts(ax, windows)
    ax.plot(t, pos[:, 0], label="drone x (the thesis's y)")
    if "pilot/intent" in log:
        goal = np.clip(log["pilot/intent"][:, 0], None, face + 0.5)
        ax.plot(log["pilot/t"], goal, "--", color="0.5", lw=0.8,
                label="pilot's goal (clipped)")
    ax.axhline(face, color="k", lw=2, label="wall face")
    ax.axhline(face - hull, color="r", ls=":", label="hull touches the wall")
    ax.axhline(face - config.min_distance_target, color="m", ls="-.",
               lw=0.8, label=f"{config.min_distance_target} m from the wall")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position toward the wall [m]")
    title = "with" if config.feedback else "without"
    ax.set_title(f"Fig. 4-9: position toward the wall, {title} force feedback")
    ax.legend(loc="lower right", fontsize=7)
    ax.grid(alpha=0.3)
    paths.append(folder / "fig4_9_position.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    th = log["haptic/t"]
    force = log["haptic/force"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for i, name in enumerate(("F_x (toward the wall)", "F_y", "F_z")):
        _shade_attempts(axes[i], windows)
        axes[i].plot(th, force[:, i], label=f"applied {name}")
        if i == 0:
            axes[i].plot(th, -log["haptic/repulsive_force"], "--", lw=0.8,
                         label="repulsive term (unsaturated)")
            axes[i].set_ylim(-1.2 * config.device.max_force,
                             0.6 * config.device.max_force)
        for lim in (-1, 1):
            axes[i].axhline(lim * config.device.max_force, color="r",
                            ls=":", lw=0.8)
        axes[i].set_ylabel("[N]")
        axes[i].legend(loc="lower left", fontsize=7)
        axes[i].grid(alpha=0.3)
    axes[0].set_title("Fig. 4-10: haptic feedback forces (limit 8.9 N)")
    axes[-1].set_xlabel("t [s]")
    paths.append(folder / "fig4_10_forces.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    tc = log["command/t"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for ax, key, label in zip(axes, ("theta_d", "phi_d", "zdot_d"),
                              ("θ_d [deg] (toward the wall)", "φ_d [deg]",
                               "ż_d [m/s]")):
        _shade_attempts(ax, windows)
        value = log[f"command/{key}"]
        ax.plot(tc, value if key == "zdot_d" else np.degrees(value))
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title("Fig. 4-11: UAV control inputs")
    axes[-1].set_xlabel("t [s]")
    paths.append(folder / "fig4_11_commands.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    _shade_attempts(axes[0], windows)
    axes[0].plot(th, 100 * log["haptic/position"][:, 0], label="handle x_h")
    if "pilot/hand_point" in log:
        axes[0].plot(log["pilot/t"], 100 * log["pilot/hand_point"][:, 0],
                     "--", lw=0.8, label="pilot's intended hand point")
    half = 100 * config.device.half_width
    for lim in (-half, half):
        axes[0].axhline(lim, color="k", ls=":", lw=0.8)
    axes[0].set_ylabel("[cm]")
    axes[0].legend(loc="lower left", fontsize=7)
    axes[0].grid(alpha=0.3)
    axes[0].set_title("Handle (end stops dotted) and wall distance")
    _shade_attempts(axes[1], windows)
    to = log["obstacle/t"]
    axes[1].plot(to[1:], log["obstacle/distance_true"][1:], label="true d")
    estimate = np.where(log["obstacle/valid"] > 0.5,
                        log["obstacle/distance_estimate"], np.nan)
    axes[1].plot(to, estimate, "--",
                 label=f"d used ({config.obstacle.source}), when valid")
    axes[1].axhline(hull, color="r", ls=":", label="hull radius")
    axes[1].axhline(config.haptic.safe_distance, color="g", ls=":",
                    label="d_s")
    axes[1].set_ylim(0, min(config.haptic.safe_distance + 0.5,
                            face - config.start[0] + 1.0))
    axes[1].set_ylabel("[m]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(loc="upper right", fontsize=7)
    axes[1].grid(alpha=0.3)
    paths.append(folder / "handle_and_distance.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths


def replay(config: HapticTeleopConfig, log: dict, rep) -> None:
    """The drone, the wall, the flown path and the feedback force arrow."""
    from pydrake.math import RigidTransform

    from uavlab.systems.operators.meshcat_handle import record_force_arrow

    wall = config.wall
    rep.add_box("wall", wall.size, RigidTransform(list(wall.center)),
                (0.75, 0.7, 0.65, 1.0))
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"], arm_length=0.18)
    rep.add_trajectory_line("path", log["truth/position"])
    if "map/points" in log:  # the sparse map of the vision source
        rep.add_points("map", log["map/points"])
    record_force_arrow(rep, "force_arrow", log["haptic/t"],
                       log["truth/position"], log["haptic/force"],
                       t_positions=log["truth/t"])
    mid = 0.5 * (config.start[0] + wall.face_x)
    rep.set_camera([mid, -4.0, 2.5], [mid, 0.0, 1.0])


def phases_duration(config: HapticTeleopConfig) -> float:
    """The end of the last attempt at the wall (the next segment's start,
    or 4 s after its own), plus three spreads of the pilot's timing (the
    attempt metrics need every attempt's closest approach)."""
    intent = config.pilot.intent
    last = max((i for i, seg in enumerate(intent)
                if _aims_at_wall(config, seg)), default=None)
    if last is None:
        return 0.0
    end = (intent[last + 1].start if last + 1 < len(intent)
           else intent[last].start + 4.0)
    return end + 3.0 * config.pilot.intent_timing_std


def is_random(config: HapticTeleopConfig) -> bool:
    """The seed moves the pilot's reaction delay, timing and tremor, and
    the vision source's sensor noise; with none of them it moves
    nothing."""
    p = config.pilot
    return (p.reaction_delay_std > 0 or p.intent_timing_std > 0
            or p.tremor_amplitude > 0 or config.obstacle.source == "vision")


SCENARIO = Scenario(
    name="haptic-teleop",
    description="Haptic teleoperation toward a wall, 4.5.2 (Figs. 4-9..4-11)",
    config_type=HapticTeleopConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="4.4, 4.5.2, Figs. 4-9 to 4-11",
    min_duration=phases_duration,
    randomness=is_random,
)

if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
