"""`tracking`: the AR.Drone follows a circle or a 3 m lemniscate (ch. 4, 5.4).

The drone's internal autopilot tracks ``[phi_d, theta_d, zdot_d, psidot_d]``
computed at 100 Hz by the PD position loop (5.13)-(5.15) on true state
feedback; ``--set estimator=ekf|bias_ekf|pf|pf_bias`` closes it on a chapter-3
fusion estimator instead (IMU, optic flow, ultrasonic and the Optitrack
stream of 2.3). ``--set reference.shape=circle|lemniscate`` picks the path.
This module is the template for the other scenarios (see BUILD.md).

    python -m uavlab.scenarios.tracking --set reference.shape=circle --duration 30
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavlab.blocks.logs import (
    ARDRONE_COMMAND,
    STATE_SIGNALS,
    log_command,
    log_estimate,
    log_reference,
    log_truth,
)
from uavlab.config import require
from uavlab.diagrams.tracking import TrackingDiagramConfig, build_tracking
from uavlab.metrics import (
    max_norm,
    metric,
    not_reached,
    position_errors,
    rmse,
)
from uavlab.plotting import figure, interp_rows, save, time_axes
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario, live_capable
from uavlab.simulate import truth_check


@dataclass(frozen=True)
class TrackingConfig(TrackingDiagramConfig):
    """`tracking` configuration: the diagram's sections
    (`uavlab.diagrams.tracking.TrackingDiagramConfig`) and the run's own.

    duration: simulated seconds.
    seed: seeds the sensors and the estimator (``estimator`` other than
        ``truth``); the truth-feedback run is deterministic.
    estimator: what closes the PD loop: ``truth`` or a registered
        estimator (``ekf``, ``bias_ekf``, ``pf``, ``pf_bias``) on the
        sensors below.
    reference: the path (``reference.shape=circle|lemniscate``, size,
        radius, period, altitude).
    ardrone: the AR.Drone's body, firmware limits and autopilot.
    controller: PD gains (5.13)-(5.15).
    imu, optic_flow, ultrasonic, barometer, mocap: the sensors an
        estimator reads; ``sensors.profile=realistic`` turns on their
        realistic errors.
    fusion, pf: the estimator's rate, process noise, particles.
    bias_ekf: the bias EKF's own process noise (``estimator=bias_ekf``).
    log_period: truth/reference logging period [s].
    settle_time: the first seconds excluded from the tracking metrics [s].
    """

    duration: float = 60.0
    log_period: float = 0.01
    settle_time: float = 5.0

    def __post_init__(self):
        super().__post_init__()
        require(self.log_period > 0, "log_period", "must be > 0 s")
        require(self.settle_time >= 0, "settle_time", "must be >= 0 s")


def state_signals() -> dict:
    """Kept for the scenarios not yet on `uavlab.blocks.logs` (its STATE_SIGNALS)."""
    return dict(STATE_SIGNALS)


@live_capable
def build(config: TrackingConfig, session) -> BuiltRun:
    c = config
    h = build_tracking(c)
    reference_port = h.reference.GetOutputPort("reference")
    command_port = h.controller.GetOutputPort("command")
    collect = initialize = None
    if session is not None and session.live:  # the ground station flies it
        from uavlab.scenarios._tracking_station import (
            add_tracking_ground_station,
        )

        station = add_tracking_ground_station(
            h.builder, session.meshcat,
            state_port=h.feedback,
            reference_port=reference_port,
            command_port=h.drone.GetInputPort("command"),
            gains=config.controller, replaces=command_port,
            truth_port=h.drone.GetOutputPort("state"),
            title=f"tracking: {c.reference.shape}, feedback {c.estimator}",
            duration=c.duration, thesis="ch. 4.5.1, 5.4: PD (5.13)-(5.15)")
        reference_port, command_port = (station.reference_port,
                                        station.command_port)
        collect = station.collect
        if station.station is not None:  # $UAVLAB_GROUND_STATION_WAIT
            initialize = lambda context: station.station.wait_for_page()  # noqa: E731
    rec = SignalRecorder(h.builder)
    log_truth(rec, h.drone.GetOutputPort("state"), config.log_period)
    log_reference(rec, reference_port, config.log_period)
    log_command(rec, command_port, ARDRONE_COMMAND, config.controller.period)
    if h.estimator is not None:
        log_estimate(h.builder, rec, config.estimator, h.estimator,
                     config.log_period)
    diagram = h.builder.Build()
    return BuiltRun(diagram, rec, check=truth_check(h.drone), handles=h,
                    collect=collect, initialize=initialize)


def tracking_errors(log, settle_time: float):
    """Times after `settle_time` and the truth-minus-reference errors."""
    t, err = position_errors(log, "truth", "reference")
    keep = t >= min(settle_time, t[-1])
    return t[keep], err[keep]


TRACKING_METRICS = ("tracking_rmse", "tracking_rmse_x", "tracking_rmse_y",
                    "tracking_rmse_z", "tracking_max_error")


def phases_duration(config: TrackingConfig) -> float:
    """settle_time, then one lap of the reference."""
    return config.settle_time + config.reference.period


def metrics(config: TrackingConfig, log) -> dict:
    """The tracking errors after ``settle_time`` (null with a note when the
    run ends before it, `uavlab.metrics.not_reached`) and the largest
    tilt command."""
    t, err = position_errors(log, "truth", "reference")
    keep = t >= config.settle_time
    cmd = np.column_stack([log["command/phi_d"], log["command/theta_d"]])
    out = {}
    if keep.any():
        e = err[keep]
        per_axis = rmse(e, axis=0)
        values = (rmse(e), float(per_axis[0]), float(per_axis[1]),
                  float(per_axis[2]), max_norm(e))
        for name, value in zip(TRACKING_METRICS, values):
            out[name] = metric(value, "m")
    else:
        why = (f"the run ends at {t[-1]:.3g} s, before settle_time "
               f"({config.settle_time:g} s)")
        for name in TRACKING_METRICS:
            out[name] = not_reached("m", why)
    out["max_tilt_command"] = metric(
        float(np.degrees(np.max(np.abs(cmd)))), "deg")
    return out


# Which thesis figure each plot reproduces (ch. 4.5.1 flies the lemniscate
# with the 2-sliding mode near a wall; this scenario flies it, or the circle
# of Fig. 4-1, with the PD (5.13) and no wall). The thesis gives these as
# plots only: it reports no tracking RMSE to compare with.
THESIS_FIGURES = {"path_xy": ("Fig. 4-4", "Fig. 4-1"),
                  "x": "Fig. 4-5", "y": "Fig. 4-6",
                  "tracking_error": "Fig. 4-7", "commands": "Fig. 4-8"}
NO_THESIS_NUMBER = ("the thesis shows Figs. 4-5..4-8 as plots only "
                    "(no RMSE given)")


def min_span(ax, values, span: float) -> bool:
    """Widens `ax`'s y range to at least `span` around the data (a flat
    signal would otherwise be magnified into its 1e-6 wiggles); True when
    it widened."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0 or np.ptp(v) >= span:
        return False
    centre = 0.5 * (v.min() + v.max())
    ax.set_ylim(centre - span / 2, centre + span / 2)
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    return True


def _note(ax, text: str) -> None:
    ax.text(0.01, 0.02, text, transform=ax.transAxes, fontsize=7,
            color="0.35", va="bottom")


def plots(config: TrackingConfig, log, folder) -> list:
    """Figs. 4-1/4-4 (aerial view), 4-5 and 4-6 (x and y responses), 4-7
    (tracking error), 4-8 (the autopilot's commands), the altitude and the
    attitude."""
    t = log["truth/t"]
    p = log["truth/position"]
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    shape = config.reference.shape
    out = []
    fig, ax = figure(size=(6.0, 5.0))
    ax = ax[0, 0]
    ax.plot(ref[:, 0], ref[:, 1], "--", color="tab:blue", label="desired")
    ax.plot(p[:, 0], p[:, 1], color="tab:orange", label="AR.Drone")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend()
    number = THESIS_FIGURES["path_xy"][0 if shape == "lemniscate" else 1]
    what = ("lemniscate, aerial view (the thesis's run has a wall; "
            "this one none)" if shape == "lemniscate"
            else f"{shape} trajectory, aerial view")
    ax.set_title(f"{number}: {what}", fontsize=10)
    out.append(save(fig, folder, f"fig{number[5:].replace('-', '_')}"
                    "_path_xy"))

    te, err = tracking_errors(log, 0.0)
    for i, axis in ((0, "x"), (1, "y")):
        number = THESIS_FIGURES[axis]
        fig, ax = figure(size=(8.0, 3.2))
        ax = ax[0, 0]
        ax.plot(t, ref[:, i], "--", color="tab:blue", label=f"{axis}_d")
        ax.plot(t, p[:, i], color="tab:orange", label=axis)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax.set_title(f"{number}: {axis} position response for a {shape} "
                     "trajectory", fontsize=10)
        out.append(save(fig, folder, f"fig{number[5:].replace('-', '_')}"
                        f"_{axis}_position"))

    fig, ax = figure(size=(8.0, 3.0))
    ax = ax[0, 0]
    ax.plot(t, ref[:, 2], "--", color="tab:blue", label="z_d")
    ax.plot(t, p[:, 2], color="tab:orange", label="z")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("z [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Altitude (no thesis figure)", fontsize=10)
    if min_span(ax, np.concatenate([p[:, 2], ref[:, 2]]), 0.2):
        dz = float(np.max(np.abs(p[:, 2] - ref[:, 2])))
        _note(ax, f"axis spans 0.2 m so noise is not magnified: |z - z_d| "
                  f"<= {1000 * dz:.2g} mm")
    out.append(save(fig, folder, "altitude"))

    number = THESIS_FIGURES["tracking_error"]
    fig, ax = figure(size=(8.0, 3.5))
    ax = ax[0, 0]
    for i in range(3):
        ax.plot(te, err[:, i], label=f"e_{'xyz'[i]}", lw=1.0)
    ax.plot(te, np.linalg.norm(err, axis=1), "k", label="|e|", lw=1.2)
    ax.axvline(config.settle_time, color="grey", ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tracking error [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4, fontsize=8, loc="upper right")
    min_span(ax, err, 0.02)
    ts, es = tracking_errors(log, config.settle_time)
    if ts.size and ts[0] >= config.settle_time:
        _note(ax, f"after {config.settle_time:g} s (dotted): RMSE "
                  f"{rmse(es):.3g} m, max {max_norm(es):.3g} m; "
                  f"{NO_THESIS_NUMBER}")
    ax.set_title(f"{number}: tracking error (true - desired)", fontsize=10)
    out.append(save(fig, folder, "fig4_7_tracking_error"))

    number = THESIS_FIGURES["commands"]
    tc = log["command/t"]
    fig, axes = figure(4, 1, size=(8.0, 6.5), sharex=True)
    for ax, key, label, scale, span in (
            (axes[0, 0], "phi_d", "φ_d [deg]", 180 / np.pi, 1.0),
            (axes[1, 0], "theta_d", "θ_d [deg]", 180 / np.pi, 1.0),
            (axes[2, 0], "zdot_d", "ż_d [m/s]", 1.0, 0.1),
            (axes[3, 0], "psidot_d", "ψ̇_d [deg/s]", 180 / np.pi, 5.0)):
        value = scale * np.asarray(log[f"command/{key}"])
        ax.plot(tc, value, lw=1.0)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        if min_span(ax, value, span):
            _note(ax, f"axis kept {span:g} wide: a near-zero command is "
                      "not magnified")
    axes[0, 0].set_title(f"{number}: trajectory tracking control inputs "
                         "(the autopilot's commands)", fontsize=10)
    axes[-1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig4_8_commands"))

    fig, axes = figure(2, 1, size=(8.0, 4.5), sharex=True)
    rpy = np.degrees(log["truth/rpy"])
    for ax, i, name, key in ((axes[0, 0], 0, "roll", "command/phi_d"),
                             (axes[1, 0], 1, "pitch", "command/theta_d")):
        ax.plot(tc, np.degrees(log[key]), "--", label=f"{name} command")
        ax.plot(t, rpy[:, i], label=name)
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title("Attitude and its commands (the autopilot's inner "
                         "loop; no thesis figure)", fontsize=10)
    axes[1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "attitude"))
    return out


def replay(config: TrackingConfig, log, rep) -> None:
    from uavlab.replay import BLUE, ORANGE  # pydrake.geometry: when asked

    rep.add_trajectory_line("reference", log["reference/position"], BLUE)
    rep.add_trajectory_line("flown_path", log["truth/position"], ORANGE)
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"], arm_length=config.ardrone.arm_length)
    # Replay.save frames the camera on the paths' bounding box.


SCENARIO = Scenario(
    name="tracking",
    description="AR.Drone + autopilot following a circle or 3 m lemniscate "
                "with the PD position loop (5.13), true state feedback",
    config_type=TrackingConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="ch. 4.5.1, 5.4",
    min_duration=phases_duration,
    # truth feedback reads no sensor: the seed moves nothing
    randomness=lambda config: config.estimator != "truth",
    shared_plots=True,  # figures only: drawn by two processes
)
if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
