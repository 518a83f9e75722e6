"""`payload-transport`: swing-free transport of a rod-suspended load (ch. 6).

The AR.Drone-sized quadrotor carries a 0.05 kg load on a rigid rod through
the corners of a 2 m square at 0.8 m (Fig. 6-4), each corner reached by a
fast minimum-jerk transfer and then held. The plant is the 3D
MultibodyPlant of :mod:`uavlab.systems.plants.cable_payload`; the controller sees
the quadrotor's true state only (``estimator=truth``), never the swing;
``--set estimator=slam|ekf|bias_ekf|pf|pf_bias`` flies it on the visual
EKF's estimate or on a registered chapter-3 filter (`uavlab.blocks.estimators`)
fed by the visual chain instead.

``--set controller=ida_pbc|baseline|swing_free_3d`` picks IDA-PBC (6.5)-(6.6)
one plane at a time, the load-blind PD (5.13) + autopilot baseline, or the
coupled 3D controller (beyond the thesis); ``--set square.diagonal=true``
flies the square turned 45 deg so every transfer moves both planes at once.

``--set payload.cable=flexible --set payload.links=N`` hangs the load on a
chain of N damped links (future work 7.5, same length and mass; the
controllers still assume the rigid rod): the log gains ``first_link/swing``
and ``cable/points`` (attachment, joints, load), the metrics the first
link's max swing in transfers / holding, Fig. 6-8 its swing beside the
load's and the replay draws the chain link by link.

    python -m uavlab.scenarios.payload_transport --set controller=baseline
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from uavlab.blocks.block import RunConfig
from uavlab.blocks.estimators import estimator_choice
from uavlab.blocks.fusion import FusionConfig
from uavlab.blocks.logs import (
    STATE_SIGNALS,
    log_estimate,
    log_reference,
    log_truth,
)
from uavlab.blocks.sensors import InertialSensorsConfig
from uavlab.blocks.visual import (
    ForwardCameraParams,
    RoomParams,
    VisualLocalizationParams,
    log_visual_localization,
)
from uavlab.config import require
from uavlab.diagrams.payload_transport import build_payload_transport
from uavlab.metrics import metric, not_reached
from uavlab.plotting import figure, interp_rows, save
from uavlab.recording import SignalRecorder
from uavlab.replay import BLUE, ORANGE, RED
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check
from uavlab.systems.controllers.ida_pbc import IdaPbcGains, IdaPbcParams
from uavlab.systems.controllers.payload_baseline import PayloadBaselineParams
from uavlab.systems.controllers.pd import PDGains
from uavlab.systems.controllers.swing_free_3d import SwingFree3dParams
from uavlab.systems.plants.ardrone import ArDroneParams
from uavlab.systems.plants.cable_payload import CablePayloadParams
from uavlab.systems.references import Waypoints, square_corners

THESIS_HOLD_DEG = 10.0  # ch. 6.4: "less than 10 deg if there are not
THESIS_TRANSFER_DEG = 15.0  # reference changes, until 15 deg otherwise"


@dataclass(frozen=True)
class SquareConfig:
    """The path of Fig. 6-4.

    size: side [m] (2 m). height: flight altitude [m] (0.8 m).
    center: XY centre [m]. diagonal: turn the square 45 deg about its
        centre, so each side moves x and y together.
    segment_time: minimum-jerk transfer between corners [s] ("fast").
    dwell_time: hold at each corner [s] (the thesis held ~18 s; shorter
        here to keep the run brief).
    """

    size: float = 2.0
    height: float = 0.8
    center: tuple[float, float] = (0.0, 0.0)
    diagonal: bool = False
    segment_time: float = 2.0
    dwell_time: float = 6.0

    def __post_init__(self):
        require(self.size > 0, "size", f"must be > 0 m, got {self.size}")
        require(self.height > 0.1 + 0.0, "height",
                f"must be > 0.1 m, got {self.height}")
        require(self.segment_time > 0, "segment_time", "must be > 0 s")
        require(self.dwell_time > 0, "dwell_time", "must be > 0 s")


@dataclass(frozen=True)
class PayloadConfig:
    """mass: the load m [kg] (0.05, ch. 6.3). rod_length: l [m] (0.4,
    assumed). rod_mass [kg]. attachment: joint in the body frame [m].
    cable: rigid (the rod of (6.1)-(6.4)) | flexible (a chain of ``links``
    rigid links on damped universal joints, same length and mass; the
    controllers still assume the rigid rod; see
    :mod:`uavlab.systems.plants.cable_payload`). links: the flexible cable's."""

    mass: float = 0.05
    rod_length: float = 0.4
    rod_mass: float = 0.0
    attachment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cable: Literal["rigid", "flexible"] = "rigid"
    links: int = 5
    _BOUNDS = {"links": (1, 50)}  # uavlab.config: upper bounds

    def __post_init__(self):
        require(self.mass > 0, "mass", f"must be > 0 kg, got {self.mass}")
        require(self.rod_length > 0, "rod_length",
                f"must be > 0 m, got {self.rod_length}")
        require(self.rod_mass >= 0, "rod_mass", "must be >= 0 kg")
        require(1 <= self.links <= 50, "links", "must be in 1..50")


# the controller's feedback: truth, the visual EKF or any registered estimator
EstimatorChoice = estimator_choice("truth", "slam")


@dataclass(frozen=True)
class PayloadTransportConfig(FusionConfig, InertialSensorsConfig,
                             RunConfig):
    """`payload-transport` configuration: the run's fields, the
    localization chain's sections (`uavlab.blocks.sensors`, `uavlab.blocks.fusion`) and
    the transport's own fields.

    duration: one lap of the square and a final hold [s].
    seed: unused (deterministic), kept for uniformity.
    estimator: feedback: truth; slam (as the thesis flew it, ch.
        4.3.2 / 6.3: forward camera in a textured room, monocular SLAM and
        visual EKF; ~2x real time); or a registered chapter-3 fusion
        filter (ekf | bias_ekf | pf | pf_bias) on the IMU, optic flow,
        ultrasonic, the controller's thrust and the visual EKF's position
        as its position fix. The
        visual EKF's prediction integrates the IMU's specific force, which
        senses the load's pull, so it follows the drone's swing-frequency
        motion (a constant-velocity model did not: the swing grew past the
        thesis's bounds); the estimate/* group logs what the controller was
        told, <estimator>/* every estimator, slam/* and vision/* the chain.
    controller: ida_pbc (6.5)-(6.6) | baseline (PD (5.13) + autopilot, no
        energy shaping) | swing_free_3d (coupled 3D, beyond the thesis).
    square, payload: path and load.
    drone: the AR.Drone's mass, inertia and (for the baseline) autopilot.
    ida_pbc: the nine constants of (6.5)-(6.6).
    ida_pbc_max_position_error: clip of the position error in (6.6) [m]
        (.inf: the thesis's law; e.g. 0.7 bounds the tilt asked for by a
        far set-point, gentler on near-step reference changes but slower).
    baseline_pd: PD gains of the baseline (the `tracking` defaults).
    swing_free_3d: LQR weights and observer noise of the 3D controller.
    transfer_margin: a transfer's swing window runs until this long after
        the reference reaches the corner; the rest of the rest is "holding"
        [s].
    corner_tolerance: "corner reached" radius [m] (0.1 m).
    compare_controllers: the plots also fly the other two controllers on
        the same path for ``swing_comparison.png`` (about 1 s each).
    log_period: logging period [s].
    time_step: MultibodyPlant step (0: continuous, error-controlled).
    slam, world, camera: the localization chain for ``estimator`` other
        than truth (`uavlab.blocks.visual`; the room's front wall 3 m ahead of
        the square's centre).
    imu, optic_flow, ultrasonic, barometer, sensors, fusion, pf: the
        chain's inertial sensors and fusion filter (`uavlab.blocks.sensors`,
        `uavlab.blocks.estimators`), unused with ``estimator=truth``.
    bias_ekf: the bias EKF's own process noise (``estimator=bias_ekf``).
    """

    # inf allowed here (none); uavlab.config rejects it elsewhere
    _ALLOW_INF = ("ida_pbc_max_position_error",)

    duration: float = 38.0
    estimator: EstimatorChoice = "truth"
    controller: Literal["ida_pbc", "baseline", "swing_free_3d"] = "ida_pbc"
    square: SquareConfig = field(default_factory=SquareConfig)
    payload: PayloadConfig = field(default_factory=PayloadConfig)
    drone: ArDroneParams = field(default_factory=ArDroneParams)
    ida_pbc: IdaPbcGains = field(default_factory=IdaPbcGains)
    ida_pbc_max_position_error: float = math.inf
    baseline_pd: PDGains = field(default_factory=PDGains)
    swing_free_3d: SwingFree3dParams = field(
        default_factory=SwingFree3dParams)
    transfer_margin: float = 2.0
    corner_tolerance: float = 0.1
    compare_controllers: bool = True
    log_period: float = 0.01
    time_step: float = 0.0
    slam: VisualLocalizationParams = field(
        default_factory=VisualLocalizationParams)
    world: RoomParams = field(
        default_factory=lambda: RoomParams(wall_distance=3.0))
    camera: ForwardCameraParams = field(default_factory=ForwardCameraParams)

    def __post_init__(self):
        super().__post_init__()
        require(self.ida_pbc_max_position_error > 0,
                "ida_pbc_max_position_error", "must be > 0 m (.inf: none)")
        require(self.transfer_margin >= 0, "transfer_margin", "must be >= 0")
        require(self.corner_tolerance > 0, "corner_tolerance", "must be > 0")
        require(self.log_period > 0, "log_period", "must be > 0 s")
        require(self.time_step >= 0, "time_step", "must be >= 0 s")


def plant_params(config: PayloadTransportConfig) -> CablePayloadParams:
    p, d = config.payload, config.drone
    return CablePayloadParams(
        quadrotor_mass=d.mass, inertia=d.inertia, payload_mass=p.mass,
        rod_length=p.rod_length, rod_mass=p.rod_mass,
        attachment=p.attachment, gravity=d.gravity, cable=p.cable,
        links=p.links)


def square_reference(square: SquareConfig) -> Waypoints:
    rotation = math.pi / 4 if square.diagonal else 0.0
    return Waypoints(square_corners(square.center, square.size,
                                    square.height, rotation),
                     square.segment_time, square.dwell_time, loop=True)


def build(config: PayloadTransportConfig, session=None) -> BuiltRun:
    plant = plant_params(config)
    ida = IdaPbcParams(gains=config.ida_pbc, total_mass=plant.total_mass,
                       transverse_inertia_ratio=plant.inertia[0]
                       / plant.inertia[1],
                       max_thrust=2.0 * plant.total_mass * plant.gravity,
                       max_position_error=config.ida_pbc_max_position_error,
                       gravity=plant.gravity)
    baseline = PayloadBaselineParams(
        pd=config.baseline_pd,
        autopilot=replace(config.drone, mass=plant.total_mass))
    c = config
    h = build_payload_transport(
        reference=square_reference(c.square), plant=plant,
        controller=c.controller, ida_pbc=ida, baseline=baseline,
        swing_free_3d=c.swing_free_3d, time_step=c.time_step,
        estimator=c.estimator, room=c.world,
        room_centre=c.square.center, camera=c.camera, visual=c.slam,
        sensors=c, estimators=c, seed=c.seed)
    rec = SignalRecorder(h.builder)
    period = c.log_period
    log_truth(rec, h.plant.state_output, period)
    rec.add("payload", h.plant.swing_output, {"swing": slice(0, 2)},
            period=period)
    rec.add("payload_position", h.plant.payload_position_output,
            {"position": slice(0, 3)}, period=period)
    if c.payload.cable == "flexible":
        # the first link's swing (the rigid rod's is the load's) and the
        # chain: attachment, joints, load (links + 1 points, world)
        rec.add("first_link", h.plant.first_link_swing_output,
                {"swing": slice(0, 2)}, period=period)
        rec.add("cable", h.plant.cable_points_output,
                {"points": slice(0, 3 * (c.payload.links + 1))},
                period=period)
    log_reference(rec, h.reference.GetOutputPort("reference"), period)
    collect = None
    if c.estimator != "truth":  # what the controller was told
        rec.add("estimate", h.feedback, STATE_SIGNALS, period=period)
        for name, estimator in h.estimators.items():
            log_estimate(h.builder, rec, name, estimator, period)
        collect = log_visual_localization(
            h.builder, rec, h.visual, estimate_period=1.0 / c.camera.rate)
    rec.add("control", h.controller.GetOutputPort("thrust_torque"),
            {"thrust": 0, "torque": slice(1, 4)}, period=period)
    if session is not None and session.meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(h.builder, h.plant.scene_graph,
                                       session.meshcat)
    diagram = h.builder.Build()
    x0 = h.initial_state

    def initialize(root_context):
        h.plant.set_state(root_context, x0)

    return BuiltRun(diagram, rec, check=truth_check(h.plant.adapter),
                    initialize=initialize, collect=collect, handles=h)


# --------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------


def swing_magnitude(swing) -> np.ndarray:
    """The rod's angle from the vertical [rad] from (alpha, beta):
    tan^2 = tan^2 alpha + tan^2 beta."""
    s = np.asarray(swing, float)
    return np.arctan(np.hypot(np.tan(s[:, 0]), np.tan(s[:, 1])))


def transfers(config: PayloadTransportConfig, t_end: float):
    """(start, arrival, next start) of every transfer begun before t_end."""
    sq = config.square
    leg = sq.segment_time + sq.dwell_time
    out, k = [], 0
    while True:
        start = k * leg + sq.dwell_time
        if start >= t_end:
            return out
        out.append((start, start + sq.segment_time, start + leg))
        k += 1


def corner_report(config: PayloadTransportConfig, log,
                  group: str = "payload") -> list[dict]:
    """Per transfer: max swing during it (until ``transfer_margin`` after
    arrival), max swing while holding the corner afterwards, settle time
    (arrival -> stays within ``corner_tolerance``) and the error at the end
    of the hold. Holds cut by the end of the run are kept if >= 1 s.
    ``group``: whose swing, ``payload`` (the line drone -> load) or
    ``first_link`` (the flexible cable's first link)."""
    t = log["truth/t"]
    swing = np.degrees(swing_magnitude(interp_rows(
        log[f"{group}/t"], log[f"{group}/swing"], t)))
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    err = np.linalg.norm(log["truth/position"] - ref, axis=1)
    rows = []
    for start, arrive, nxt in transfers(config, t[-1]):
        hold_from = arrive + config.transfer_margin
        in_tr = (t >= start) & (t < min(hold_from, nxt))
        in_hold = (t >= hold_from) & (t < nxt)
        row = {"start": start, "arrival": arrive,
               "transfer_swing": float(np.max(swing[in_tr]))
               if in_tr.any() else None,
               "hold_swing": None, "settle_time": None, "corner_error": None}
        held = (t >= arrive) & (t < nxt)
        if in_hold.any() and t[in_hold][-1] - t[in_hold][0] >= 1.0:
            row["hold_swing"] = float(np.max(swing[in_hold]))
            th, eh = t[held], err[held]
            outside = np.nonzero(eh >= config.corner_tolerance)[0]
            if len(outside) == 0:
                row["settle_time"] = 0.0
            elif outside[-1] < len(eh) - 1:
                row["settle_time"] = float(th[outside[-1] + 1] - arrive)
            row["corner_error"] = float(eh[-1])
        rows.append(row)
    return rows


def _max(values):
    v = [x for x in values if x is not None]
    return float(max(v)) if v else None


def phases_duration(config: PayloadTransportConfig) -> float:
    """The first dwell and one transfer + hold per corner of the square."""
    sq = config.square
    return sq.dwell_time + 4 * (sq.segment_time + sq.dwell_time)


def metrics(config: PayloadTransportConfig, log) -> dict:
    """Every metric; one whose phase the run did not reach (a transfer not
    begun, a hold shorter than 1 s) is null with a note
    (`uavlab.metrics.not_reached`)."""
    rows = corner_report(config, log)
    t = log["truth/t"]
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    err = np.linalg.norm(log["truth/position"] - ref, axis=1)
    swing = np.degrees(swing_magnitude(log["payload/swing"]))
    end = f"the run ends at {t[-1]:.3g} s"

    def entry(value, unit, thesis=None, note=None, why=""):
        if value is None:
            return not_reached(unit, why, thesis=thesis)
        return metric(value, unit, thesis, note)

    no_transfer = (f"no transfer began ({end}; the first starts at "
                   f"dwell_time = {config.square.dwell_time:g} s)")
    no_hold = f"no corner was held for 1 s after its transfer ({end})"
    held = [r for r in rows if r["hold_swing"] is not None]
    settled = [r["settle_time"] for r in held]
    out = {
        "max_swing": metric(float(np.max(swing)), "deg"),
        "max_swing_transfer": entry(
            _max(r["transfer_swing"] for r in rows), "deg",
            THESIS_TRANSFER_DEG, "thesis: under 15 deg with reference changes",
            why=no_transfer),
        "max_swing_hold": entry(
            _max(r["hold_swing"] for r in rows), "deg", THESIS_HOLD_DEG,
            "thesis: under 10 deg without reference changes", why=no_hold),
        "max_settle_time": entry(
            None if not held or any(s is None for s in settled)
            else _max(settled), "s",
            note="arrival of the reference -> within corner_tolerance",
            why=no_hold if not held else "a corner never settled within "
            "corner_tolerance during its hold"),
        "max_corner_error": entry(
            _max(r["corner_error"] for r in rows), "m", 0.1,
            "error at the end of each hold; target under 0.1 m",
            why=no_hold),
        "position_rmse": metric(float(np.sqrt(np.mean(err ** 2))), "m"),
        "max_position_error": metric(float(np.max(err)), "m"),
        "max_tilt": metric(float(np.degrees(np.max(np.abs(
            log["truth/rpy"][:, :2])))), "deg"),
    }
    corners = max(len(rows), len(transfers(config, phases_duration(config))))
    for i in range(1, corners + 1):
        r = rows[i - 1] if i <= len(rows) else None
        if r is None:
            why = f"transfer {i} did not begin ({end})"
            out[f"transfer_{i}_max_swing"] = not_reached(
                "deg", why, thesis=THESIS_TRANSFER_DEG)
            out[f"corner_{i}_hold_max_swing"] = not_reached(
                "deg", why, thesis=THESIS_HOLD_DEG)
            out[f"corner_{i}_settle_time"] = not_reached("s", why)
            continue
        hold_why = f"corner {i} was not held for 1 s ({end})"
        out[f"transfer_{i}_max_swing"] = entry(
            r["transfer_swing"], "deg", THESIS_TRANSFER_DEG,
            why=f"transfer {i} has no sample")
        out[f"corner_{i}_hold_max_swing"] = entry(
            r["hold_swing"], "deg", THESIS_HOLD_DEG, why=hold_why)
        out[f"corner_{i}_settle_time"] = entry(
            r["settle_time"], "s",
            why=hold_why if r["hold_swing"] is None
            else f"corner {i} never settled within corner_tolerance")
    if "first_link/swing" in log:  # flexible cable: its first link too
        links = corner_report(config, log, "first_link")
        note = (f"the first of {config.payload.links} links, from the "
                "vertical (the load's swing is the line drone -> load)")
        out["first_link_max_swing"] = metric(float(np.max(np.degrees(
            swing_magnitude(log["first_link/swing"])))), "deg", note=note)
        out["first_link_max_swing_transfer"] = entry(
            _max(r["transfer_swing"] for r in links), "deg", None, note,
            why=no_transfer)
        out["first_link_max_swing_hold"] = entry(
            _max(r["hold_swing"] for r in links), "deg", None, note,
            why=no_hold)
    return out


# --------------------------------------------------------------------------
# Plots (Figs. 6-4 .. 6-9) and replay
# --------------------------------------------------------------------------


def _changes(config, ax, t_end):
    for start, arrive, _ in transfers(config, t_end):
        ax.axvline(start, color="k", ls=":", lw=0.8)


def plots(config: PayloadTransportConfig, log, folder) -> list:
    t = log["truth/t"]
    p = log["truth/position"]
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    load = log["payload_position/position"]
    label = config.controller
    out = []

    fig = figure(size=(6.5, 5.5))[0]
    fig.clf()
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref.T, "--", color="tab:blue", label="reference")
    ax.plot(*p.T, color="tab:orange", label="quadrotor")
    ax.plot(*load.T, color="tab:red", lw=0.8, label="payload")
    for k in range(0, len(t), max(1, len(t) // 25)):
        ax.plot(*np.column_stack([p[k], load[k]]), color="0.3", lw=0.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_zlim(0, max(1.2, float(np.max(p[:, 2])) + 0.2))
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 6-4: 3D view ({label})")
    out.append(save(fig, folder, "fig6_4_3d_view"))

    fig, axes = figure(3, 1, size=(8.0, 6.5), sharex=True)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, ref[:, i], "--", label="reference")
        ax.plot(t, p[:, i], label="quadrotor")
        ax.set_ylabel(f"{'xyz'[i]} [m]")
        ax.grid(True, alpha=0.3)
        _changes(config, ax, t[-1])
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title(f"Fig. 6-5: quadrotor position ({label})")
    axes[-1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig6_5_position"))

    fig, axes = figure(3, 1, size=(8.0, 6.0), sharex=True)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, p[:, i] - ref[:, i])
        ax.set_ylabel(f"e_{'xyz'[i]} [m]")
        ax.grid(True, alpha=0.3)
        _changes(config, ax, t[-1])
    axes[0, 0].set_title("Fig. 6-6: position error (dotted: reference "
                         "changes)")
    axes[-1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig6_6_position_error"))

    fig, axes = figure(3, 1, size=(8.0, 6.0), sharex=True)
    rpy = np.degrees(log["truth/rpy"])
    for i, (ax, name) in enumerate(zip(axes[:, 0], ("phi", "theta", "psi"))):
        ax.plot(t, rpy[:, i])
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(True, alpha=0.3)
        _changes(config, ax, t[-1])
    axes[0, 0].set_title("Fig. 6-7: quadrotor attitude")
    axes[-1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig6_7_attitude"))

    fig, axes = figure(2, 1, size=(8.0, 5.0), sharex=True)
    ts = log["payload/t"]
    sw = np.degrees(log["payload/swing"])
    first = ("first_link/swing" in log)
    for i, (ax, name) in enumerate(zip(axes[:, 0], ("alpha", "beta"))):
        ax.plot(ts, sw[:, i], color="tab:red",
                label="load (line drone -> load)" if first else None)
        if first:  # the flexible cable's first link beside the load
            ax.plot(log["first_link/t"],
                    np.degrees(log["first_link/swing"])[:, i],
                    color="tab:purple", lw=0.9, ls="--",
                    label=f"first link (of {config.payload.links})")
        for lim, style in ((THESIS_HOLD_DEG, "--"),
                           (THESIS_TRANSFER_DEG, ":")):
            ax.axhline(lim, color="grey", ls=style, lw=0.8)
            ax.axhline(-lim, color="grey", ls=style, lw=0.8)
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(True, alpha=0.3)
        _changes(config, ax, t[-1])
    if first:
        axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title("Fig. 6-8: swing angles (grey: 10 / 15 deg)"
                         + (f", flexible cable of {config.payload.links} "
                            "links" if first else ""))
    axes[-1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig6_8_swing"))

    fig, axes = figure(4, 1, size=(8.0, 7.0), sharex=True)
    tc = log["control/t"]
    u = np.column_stack([log["control/thrust"], log["control/torque"]])
    names = ("f [N]", "tau_phi [N m]", "tau_theta [N m]", "tau_psi [N m]")
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(tc, u[:, i])
        ax.set_ylabel(names[i])
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("Fig. 6-9: control inputs")
    axes[-1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig6_9_control"))
    if config.compare_controllers:
        out.append(_swing_comparison(config, log, folder))
    return out


CONTROLLERS = ("ida_pbc", "baseline", "swing_free_3d")


def fly(config: PayloadTransportConfig) -> tuple[dict, str | None]:
    """Simulate ``config`` quietly; its log (partial if it diverged) and
    the divergence reason or None (for comparisons)."""
    from uavlab.simulate import SimulationDiverged, simulate

    built = build(config)
    context = built.diagram.CreateDefaultContext()
    built.initialize(context)
    try:
        sim = simulate(built.diagram, config.duration, context=context,
                       check=built.check)
    except SimulationDiverged as e:
        return built.recorder.collect(context), str(e)
    return built.recorder.collect(sim.get_context()), None


def _swing_comparison(config, log, folder):
    logs = {config.controller: log}
    diverged = {}
    for c in CONTROLLERS:
        if c not in logs:
            logs[c], reason = fly(replace(config, controller=c))
            if reason:
                diverged[c] = reason
    fig, axes = figure(2, 1, size=(8.0, 6.0),
                       gridspec_kw={"height_ratios": [2, 1]})
    ax = axes[0, 0]
    peaks = []
    for c in CONTROLLERS:
        lg = logs[c]
        sw = np.degrees(swing_magnitude(lg["payload/swing"]))
        if c in diverged:  # stopped early: drawn up to there, no peaks
            t_stop = lg["payload/t"][-1] if len(lg["payload/t"]) else 0.0
            ax.plot(lg["payload/t"], sw, lw=1.1,
                    label=f"{c} (diverged, stopped at {t_stop:.1f} s)")
            peaks.append((np.nan, np.nan))
            continue
        ax.plot(lg["payload/t"], sw, lw=1.1, label=c)
        rows = corner_report(config, lg)
        peaks.append((_max(r["transfer_swing"] for r in rows) or 0.0,
                      _max(r["hold_swing"] for r in rows) or 0.0))
    for lim, style in ((THESIS_HOLD_DEG, "--"), (THESIS_TRANSFER_DEG, ":")):
        ax.axhline(lim, color="grey", ls=style, lw=0.8)
    _changes(config, ax, log["truth/t"][-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("swing from vertical [deg]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    path = "diagonal square" if config.square.diagonal else "square"
    ax.set_title(f"Swing on the same {path}: IDA-PBC vs baseline vs 3D")
    ax = axes[1, 0]
    x = np.arange(len(CONTROLLERS))
    peaks = np.array(peaks)
    ax.bar(x - 0.2, peaks[:, 0], 0.4, label="max during transfers")
    ax.bar(x + 0.2, peaks[:, 1], 0.4, label="max while holding")
    ax.axhline(THESIS_TRANSFER_DEG, color="grey", ls=":", lw=0.8)
    ax.axhline(THESIS_HOLD_DEG, color="grey", ls="--", lw=0.8)
    ax.set_xticks(x, CONTROLLERS)
    ax.set_ylabel("[deg]")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    return save(fig, folder, "swing_comparison")


def rod_poses(p_drone, p_load):
    """Midpoints and RPY of a z-axis cylinder from drone to load."""
    d = np.asarray(p_load) - np.asarray(p_drone)
    n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    # R = Rz(yaw) Ry(pitch) takes z_B to -n: pitch from the vertical.
    yaw = np.arctan2(-n[:, 1], -n[:, 0])
    pitch = np.arccos(np.clip(-n[:, 2], -1.0, 1.0))
    rpy = np.column_stack([np.zeros(len(n)), pitch, yaw])
    return 0.5 * (np.asarray(p_drone) + np.asarray(p_load)), rpy


def replay(config: PayloadTransportConfig, log, rep) -> None:
    from pydrake.geometry import Cylinder, Sphere

    t = log["truth/t"]
    p = log["truth/position"]
    load = log["payload_position/position"]
    rep.add_trajectory_line("reference", log["reference/position"], BLUE)
    rep.add_trajectory_line("flown_path", p, ORANGE)
    rep.add_trajectory_line("payload_path", load, RED, width=1.0)
    rep.add_drone("drone", t, p, log["truth/rpy"],
                  arm_length=config.drone.arm_length)
    if "cable/points" in log:  # flexible: one cylinder per link
        n = config.payload.links
        pts = np.asarray(log["cable/points"]).reshape(-1, n + 1, 3)
        tc = log["cable/t"]
        for k in range(n):
            mid, rpy = rod_poses(pts[:, k], pts[:, k + 1])
            rep.add_moving(f"cable/link{k}", Cylinder(
                0.006, config.payload.rod_length / n), tc, mid, rpy,
                rgba=(0.15, 0.15, 0.15, 1.0))
            if k:  # the ball joints between links
                rep.add_moving(f"cable/joint{k}", Sphere(0.01), tc,
                               pts[:, k], rgba=(0.4, 0.4, 0.4, 1.0))
    else:
        mid, rpy = rod_poses(p, load)
        rep.add_moving("rod", Cylinder(0.006, config.payload.rod_length), t,
                       mid, rpy, rgba=(0.15, 0.15, 0.15, 1.0))
    rep.add_moving("payload", Sphere(0.04), t, load, rgba=RED)
    c = config.square.center
    rep.set_camera([c[0] - 3.5, c[1] - 3.5, 2.5],
                   [c[0], c[1], config.square.height])


SCENARIO = Scenario(
    name="payload-transport",
    description="AR.Drone carrying a rod-suspended 0.05 kg load through a "
                "2 m square: IDA-PBC (6.5)-(6.6) vs baseline vs coupled 3D",
    config_type=PayloadTransportConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="ch. 6, Figs. 6-4 to 6-9",
    min_duration=phases_duration,
    # truth feedback: no sensor noise, no wind; the seed moves nothing
    randomness=lambda config: config.estimator != "truth",
)
if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
