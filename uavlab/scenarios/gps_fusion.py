"""`gps-fusion`: EKF, particle filter and bias EKF on GPS, under wind (ch. 3).

The outdoor quadrotor flies the 3 m spiral (3.2.2) under a gusty wind
(Fig. 3-3) with the 2-sliding-mode controller (4.4)-(4.21) closing the loop
on one estimate (``--set estimator=ekf|bias_ekf|pf|pf_bias|truth``). The GPS has an
urban-canyon error (Fig. 3-1) and loses the signal every 100 s plus random
outages; IMU, optic flow, ultrasonic and barometer complete (3.12). Every
registered estimator (`uavlab.blocks.estimators.ESTIMATORS`) runs side by side on
the same measurements:

- ``ekf``: the thesis's EKF (3.5)-(3.15), GPS as white noise;
- ``pf``: the thesis's bootstrap particle filter (3.16)-(3.23), N_p = 100;
- ``bias_ekf``: the thesis's proposed future work, GPS error as
  Gauss-Markov bias states;
- ``pf_bias``: the PF with the GPS bias Rao-Blackwellised.

    python -m uavlab.scenarios.gps_fusion --set estimator=bias_ekf --duration 120
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavlab.blocks.estimators import ESTIMATORS, estimator_names
from uavlab.blocks.logs import (
    ATTITUDE_SETPOINT,
    log_command,
    log_estimate,
    log_gps,
    log_reference,
    log_truth,
)
from uavlab.config import require
from uavlab.diagrams.gps_fusion import GpsFusionDiagramConfig, build_gps_fusion
from uavlab.geo import GeoOrigin
from uavlab.metrics import (
    max_norm,
    metric,
    not_reached,
    position_errors,
    rmse,
    total_variation,
)
from uavlab.plotting import figure, interp_rows, save
from uavlab.recording import SignalRecorder
from uavlab.replay import BLUE, ORANGE
from uavlab.scenario import BuiltRun, Scenario, live_capable
from uavlab.simulate import truth_check
from uavlab.systems.estimators.particle_filter import ParticleFilter
from uavlab.systems.sensors.kinematics import world_to_body_batch

COLORS = {"gps": "0.6", "truth": "tab:orange", "reference": "tab:blue"}


def logged_estimators(log) -> list[str]:
    """The registered estimators the run logged, in registration order."""
    return [n for n in estimator_names() if f"{n}/position" in log]


def _label(name: str) -> str:
    return ESTIMATORS[name].label


def _color(name: str) -> str:
    return COLORS.get(name) or ESTIMATORS[name].color


@dataclass(frozen=True)
class GpsFusionConfig(GpsFusionDiagramConfig):
    """`gps-fusion` configuration: the diagram's sections
    (`uavlab.diagrams.gps_fusion.GpsFusionDiagramConfig`) and the run's own.

    duration: simulated seconds (the thesis's runs span ~300 s, Fig. 3-1).
    seed: offsets every sensor's, the wind's and the PF's seed.
    estimator: the estimate closing the sliding-mode loop (truth or a
        registered estimator; all registered ones run and are logged).
    reference: the spiral (ch. 3.2.2).
    quadrotor, plant_time_step: the outdoor platform (ch. 2.1), RK4 step
        (the attitude PD's 150 Hz, so the plant samples each new torque).
    attitude: its embedded attitude/altitude PD (on the IMU and the
        feedback estimate; on the true state only with estimator=truth).
    controller: sliding-mode law and gains (``controller.law``), k2 = 3
        and ``vertical = external`` (`uavlab.blocks.vehicles.outdoor_sliding_mode`
        says why).
    wind, imu, gps, dropout, optic_flow, ultrasonic, barometer: sensors
        and disturbance; the filters read their declared noise.
    sensors: ``sensors.profile=realistic`` turns on every realistic error
        model over these (bias random walks, flow/sonar dropouts, ...).
    fusion: filter rate and process noise shared by the estimators.
    pf: particle count N_p, threshold N_th, likelihood, process noise.
    bias_ekf: the bias EKF's own process noise.
    log_period: logging period of truth and estimates [s].
    settle_time: first seconds left out of the tracking metric [s].
    map_origin: the geodetic point of the world origin for the GPS map
        files (``gps_map.geojson``/``.kml``, Fig. 2-5).
    """

    duration: float = 300.0
    log_period: float = 0.05
    settle_time: float = 5.0
    map_origin: GeoOrigin = field(default_factory=GeoOrigin)

    def __post_init__(self):
        super().__post_init__()
        require(self.duration > 0, "duration", "must be > 0 s")
        require(self.log_period > 0, "log_period", "must be > 0 s")
        require(self.settle_time >= 0, "settle_time", "must be >= 0 s")
        require(abs(self.controller.mass - self.quadrotor.mass) < 1e-9,
                "controller.mass", "must equal quadrotor.mass")


@live_capable
def build(config: GpsFusionConfig, session) -> BuiltRun:
    c = config
    h = build_gps_fusion(c)
    reference_port = h.reference.GetOutputPort("reference")
    station = None
    if session is not None and session.live:  # the ground station flies it
        from uavlab.scenarios._gps_fusion_station import add_gps_ground_station

        station = add_gps_ground_station(h.builder, session.meshcat, h,
                                         config=c)
        h.controller, reference_port = (station.controller,
                                        station.reference_port)
    b, s = h.builder, h.sensors
    rec = SignalRecorder(b)
    log_truth(rec, h.plant.GetOutputPort("state"), c.log_period)
    log_reference(rec, reference_port, c.log_period)
    log_gps(b, rec, s, c.gps.period)
    for name, est in h.estimators.items():
        log_estimate(b, rec, name, est, c.log_period)
        rec.add(f"{name}_nis", est.system("estimator").GetOutputPort("nis"),
                {"nis": 0, "dof": 1}, period=c.log_period)
        if est.system("estimator").HasOutputPort("gps_gate"):
            rec.add(f"{name}_gps_gate",
                    est.system("estimator").GetOutputPort("gps_gate"),
                    GPS_GATE_SIGNALS, period=c.log_period)
    if "pf" in h.estimators:
        rec.add("pf_neff", h.estimators["pf"].system(
            "estimator").GetOutputPort("effective_sample_size"),
            {"neff": 0}, period=c.log_period)
    if "bias_ekf" in h.estimators:
        rec.add("bias_ekf_bias", h.estimators["bias_ekf"].system(
            "estimator").GetOutputPort("gps_bias"), {"gps_bias": slice(0, 3)},
            period=c.log_period)
    rec.add("wind", s["wind_force"], {"force": slice(0, 3)},
            period=c.log_period)
    rec.add("optic_flow", s["optic_flow"], {"velocity_body": slice(0, 2)},
            period=c.log_period)
    for group, smc in (("command", h.controller),
                       ("shadow_command", h.shadow)):
        log_command(rec, smc.GetOutputPort("attitude_setpoint"),
                    ATTITUDE_SETPOINT[:2], c.controller.period, group)
    return BuiltRun(b.Build(), rec, check=truth_check(h.plant), handles=h,
                    collect=station and station.collect,
                    initialize=station and station.initialize)


# --- metrics --------------------------------------------------------------


def gps_fix_errors(log):
    """Times, errors and validity of the GPS fixes against the truth."""
    t, err = position_errors(log, "gps")
    valid = log["gps/valid"] > 0.5
    n = min(len(t), len(valid))
    return t[:n], err[:n], valid[:n] & np.all(np.isfinite(err[:n]), axis=1)


def outage_mask(log, t):
    """True where the GPS was lost (the dropout's flag, held per fix),
    after the receiver's first valid fix (before it there is no fix yet,
    not an outage)."""
    tv, v = log["gps/t"], log["gps/valid"]
    idx = np.clip(np.searchsorted(tv, t, side="right") - 1, 0, len(tv) - 1)
    first = np.flatnonzero(v > 0.5)
    start = tv[first[0]] if first.size else np.inf
    return (v[idx] < 0.5) & (np.asarray(t) >= start)


def chattering(log, group: str) -> float:
    """Total variation of (phi_d, theta_d) per second [rad/s]."""
    t = log[f"{group}/t"]
    u = np.column_stack([log[f"{group}/phi_d"], log[f"{group}/theta_d"]])
    span = max(float(t[-1] - t[0]), 1e-9)
    return total_variation(u) / span


GPS_GATE_SIGNALS = {"test_ratio": 0, "rejected": 1, "rejected_count": 2,
                    "rejected_in_a_row": 3}


def glitch_metrics(log) -> dict:
    """``gps_glitches_injected``: the receiver's glitches (``gps/
    glitch_count``; 0 with glitches off), with how many had a fix that
    reached the filters (not hidden by an outage);
    ``gps_glitches_rejected_<estimator>``: the glitches of which the
    estimator's GPS gate (``<estimator>_gps_gate``) rejected a fix, with
    its rejections of clean fixes in the note; ``gps_glitches_rejected``:
    the best of them."""
    out = {}
    ids = None
    if "gps/glitch_count" not in log:
        out["gps_glitches_injected"] = metric(
            0, "", note="glitches off (gps.glitch_rate_hz = 0)")
    else:
        count = log["gps/glitch_count"]
        n = int(count[-1]) if len(count) else 0
        # a glitch's id on each fix (0: none), then those with a valid fix
        ids = np.where(log["gps/glitch"] > 0.5, count, 0)
        seen = np.unique(ids[(ids > 0) & (log["gps/valid"] > 0.5)])
        out["gps_glitches_injected"] = metric(
            n, "", note=f"{len(seen)} with a fix the filters received")
    best = None
    for name in ESTIMATORS:
        key = f"{name}_gps_gate/rejected_count"
        if key not in log:
            continue
        t, total = log[f"{name}_gps_gate/t"], log[key]
        # the rejections, at the log's samples (one per GPS fix at most)
        new = np.diff(np.nan_to_num(total), prepend=0.0) > 0
        glitch_id = np.zeros(len(t))
        if ids is not None:
            i = np.clip(np.searchsorted(log["gps/t"], t, side="right") - 1,
                        0, len(ids) - 1)
            glitch_id = ids[i]
        caught = len(np.unique(glitch_id[new & (glitch_id > 0)]))
        clean = int(np.sum(new & (glitch_id == 0)))
        out[f"gps_glitches_rejected_{name}"] = metric(
            caught, "", note=f"{int(np.nan_to_num(total[-1]))} fixes "
            f"rejected, {clean} of them outside a glitch")
        if best is None or caught > best[1]:
            best = (name, caught)
    if best is not None:
        note = (f"most: {best[0]}; a glitch counts once its gate rejected "
                "one of its fixes") if best[1] else "no gate rejected a glitch"
        out["gps_glitches_rejected"] = metric(best[1], "", note=note)
    return out


def metrics(config: GpsFusionConfig, log) -> dict:
    """Every metric; one whose phase the run did not reach (no valid fix,
    no outage, shorter than settle_time) is null with a note
    (`uavlab.metrics.not_reached`)."""
    out = {}
    _, gerr, gvalid = gps_fix_errors(log)
    if gvalid.any():
        out["gps_rmse"] = metric(rmse(gerr[gvalid]), "m",
                                 note="raw GPS fixes, valid only")
        out["gps_max_error"] = metric(max_norm(gerr[gvalid]), "m",
                                      thesis=20.0,
                                      note="Fig. 3-1: errors up to ~20 m")
    else:
        why = "no valid GPS fix in the run"
        out["gps_rmse"] = not_reached("m", why)
        out["gps_max_error"] = not_reached("m", why, thesis=20.0)
    best = None
    for name in logged_estimators(log):
        t, err = position_errors(log, name)
        finite = np.all(np.isfinite(err), axis=1)
        lost = outage_mask(log, t) & finite
        is_pf = issubclass(ESTIMATORS[name].system, ParticleFilter)
        thesis = 1.0 if is_pf else None
        if finite.any():
            out[f"{name}_rmse"] = metric(
                rmse(err[finite]), "m", thesis=thesis,
                note="thesis: PF errors under 1 m" if is_pf else None)
            out[f"{name}_max_error"] = metric(max_norm(err[finite]), "m")
            if best is None or out[f"{name}_rmse"]["value"] < best[1]:
                best = (name, out[f"{name}_rmse"]["value"])
        else:
            why = f"{name} gave no estimate in the run"
            out[f"{name}_rmse"] = not_reached("m", why, thesis=thesis)
            out[f"{name}_max_error"] = not_reached("m", why)
        if lost.any():
            out[f"{name}_rmse_dropout"] = metric(rmse(err[lost]), "m")
            out[f"{name}_max_error_dropout"] = metric(max_norm(err[lost]),
                                                      "m")
        else:
            why = "no GPS outage in the run after the first fix"
            out[f"{name}_rmse_dropout"] = not_reached("m", why)
            out[f"{name}_max_error_dropout"] = not_reached("m", why)
    if best is not None:
        out["best_estimator_rmse"] = metric(best[1], "m", thesis=1.0,
                                            note=f"best: {best[0]}")
    else:
        out["best_estimator_rmse"] = not_reached(
            "m", "no estimator gave an estimate", thesis=1.0)
    tv, v = log["gps/t"], log["gps/valid"]
    first = np.flatnonzero(v > 0.5)
    if first.size:
        out["gps_outage_fraction"] = metric(
            float(np.mean(v[first[0]:] < 0.5)), "",
            note="after the first fix")
    else:
        out["gps_outage_fraction"] = not_reached(
            "", "no valid GPS fix in the run")
    out.update(glitch_metrics(log))
    t, err = position_errors(log, "truth", "reference")
    keep = t >= config.settle_time
    if keep.any():
        out["tracking_rmse"] = metric(rmse(err[keep]), "m",
                                      note=f"feedback: {config.estimator}")
    else:
        out["tracking_rmse"] = not_reached(
            "m", f"the run ended at {t[-1]:.3g} s, before settle_time "
                 f"({config.settle_time:g} s)")
    law = config.controller.law
    other = "super_twisting" if law == "twisting" else "twisting"
    out[f"chattering_{law}"] = metric(
        chattering(log, "command"), "rad/s",
        note="total variation of phi_d, theta_d per second, closed loop")
    out[f"chattering_{other}"] = metric(
        chattering(log, "shadow_command"), "rad/s",
        note="same estimate, open loop (shadow controller)")
    return out


def phases_duration(config: GpsFusionConfig) -> float:
    """settle_time and, with scheduled losses, the end of the first one
    (the *_dropout metrics need an outage)."""
    d = config.dropout
    needed = config.settle_time
    if d.period_s > 0 and d.duration_s > 0:
        needed = max(needed, d.first_s + d.duration_s)
    return needed


# --- plots ----------------------------------------------------------------


def _shade_outages(ax, log):
    t, v = log["gps/t"], log["gps/valid"] < 0.5
    if not v.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, v.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="0.85", lw=0,
                   zorder=0)


def _three_axes(log, t, series, title, ylabel, folder, name, shade=True):
    fig, axes = figure(3, 1, size=(8.0, 6.5), sharex=True)
    for i in range(3):
        ax = axes[i, 0]
        if shade:
            _shade_outages(ax, log)
        for label, (tt, y, kw) in series.items():
            ax.plot(tt, y[:, i], label=label, **kw)
        ax.set_ylabel(f"{'xyz'[i]} {ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[0, 0].set_title(title)
    axes[2, 0].set_xlabel("time [s] (grey: GPS lost)" if shade
                          else "time [s]")
    return save(fig, folder, name)


def plots(config: GpsFusionConfig, log, folder) -> list:
    out = []
    tg, gerr, _ = gps_fix_errors(log)
    lw = {"lw": 1.0}
    out.append(_three_axes(
        log, log["gps/t"], {"GPS error": (
            log["gps/t"], log["gps/error"],
            {"color": "k", "lw": 0.8})},
        f"GPS measurement error ({config.gps.error_source})", "[m]",
        folder, "fig3_1_gps_error"))

    # Fig. 3-2: measured (optic flow) vs true body velocity
    t = log["truth/t"]
    v_B = world_to_body_batch(log["truth/rpy"], log["truth/velocity"])
    fig, axes = figure(2, 1, size=(8.0, 4.5), sharex=True)
    for i in range(2):
        ax = axes[i, 0]
        ax.plot(log["optic_flow/t"], log["optic_flow/velocity_body"][:, i],
                color="0.6", lw=0.6, label="optic flow (measured)")
        ax.plot(t, v_B[:, i], color="k", lw=1.0, label="true")
        ax.set_ylabel(f"v_{'xy'[i]} body [m/s]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Measured velocity (Fig. 3-2)")
    axes[1, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig3_2_measured_velocity"))

    out.append(_three_axes(
        log, log["wind/t"], {"w": (log["wind/t"], log["wind/force"],
                                    {"color": "k", "lw": 0.8})},
        f"External perturbation w (|w| <= {config.wind.max_force} N)",
        "[N]", folder, "fig3_3_wind", shade=False))

    names = {"ekf": "fig3_4_ekf_error", "pf": "fig3_11_pf_error"}
    for name in logged_estimators(log):
        te, err = position_errors(log, name)
        std = log[f"{name}/position_std"]
        tv = log[f"{name}/t"]
        series = {
            "GPS error": (tg, gerr, {"color": COLORS["gps"], "lw": 0.7}),
            f"{_label(name)} error": (te, err, {"color": _color(name),
                                                 **lw}),
            "+-2 sigma (filter)": (tv, 2 * std, {"color": _color(name),
                                                 "lw": 0.6, "ls": ":"}),
            "_nolegend_": (tv, -2 * std, {"color": _color(name), "lw": 0.6,
                                          "ls": ":"}),
        }
        path = _three_axes(log, te, series,
                           f"{_label(name)} position estimation error "
                           f"(RMSE {rmse(err):.2f} m)", "[m]", folder,
                           names.get(name, f"{name}_error"))
        out.append(path)

    # comparison of the error norms
    fig, axes = figure(size=(8.0, 4.0))
    ax = axes[0, 0]
    _shade_outages(ax, log)
    ax.plot(tg, np.linalg.norm(gerr, axis=1), color=COLORS["gps"], lw=0.7,
            label=f"GPS ({rmse(gerr[np.all(np.isfinite(gerr), 1)]):.2f} m)")
    for name in logged_estimators(log):
        te, err = position_errors(log, name)
        ax.plot(te, np.linalg.norm(err, axis=1), color=_color(name), lw=1.0,
                label=f"{_label(name)} ({rmse(err):.2f} m RMSE)")
    ax.set_yscale("log")
    ax.set_xlabel("time [s] (grey: GPS lost)")
    ax.set_ylabel("|position error| [m]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("Estimators on identical measurements")
    out.append(save(fig, folder, "estimator_comparison"))

    # Fig. 3-5 orientation
    fb = config.estimator
    rpy = np.degrees(log["truth/rpy"])
    tc = log["command/t"]
    fig, axes = figure(3, 1, size=(8.0, 6.0), sharex=True)
    for i, (label, key) in enumerate((("roll", "phi_d"),
                                      ("pitch", "theta_d"), ("yaw", None))):
        ax = axes[i, 0]
        if key:
            ax.plot(tc, np.degrees(log[f"command/{key}"]), color="0.6",
                    lw=0.6, label=f"{label} command")
        ax.plot(t, rpy[:, i], color="k", lw=1.0, label=label)
        ax.set_ylabel(f"{label} [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title(f"Orientation ({config.controller.law}, "
                         f"feedback {fb})")
    axes[2, 0].set_xlabel("time [s]")
    out.append(save(fig, folder, "fig3_5_orientation"))

    # Fig. 3-6 / 3-10: position, reference, truth and estimates
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    series = {"desired": (t, ref, {"color": COLORS["reference"], "ls": "--",
                                   "lw": 1.0}),
              "real": (t, log["truth/position"], {"color": COLORS["truth"],
                                                  "lw": 1.2})}
    for name in logged_estimators(log):
        series[_label(name)] = (log[f"{name}/t"], log[f"{name}/position"],
                                {"color": _color(name), "lw": 0.8})
    out.append(_three_axes(log, t, series, "Position (Figs. 3-6, 3-10)",
                           "[m]", folder, "fig3_6_position"))

    # Fig. 3-7 tracking error
    te, err = position_errors(log, "truth", "reference")
    out.append(_three_axes(
        log, te, {"real - desired": (te, err, {"color": "k", "lw": 1.0})},
        f"Tracking error (feedback {fb}, RMSE {rmse(err):.2f} m)", "[m]",
        folder, "fig3_7_tracking_error"))

    # Figs. 3-8 / 3-12 XY and 3-9 / 3-13 3D
    fig, axes = figure(size=(6.5, 6.0))
    ax = axes[0, 0]
    ax.plot(ref[:, 0], ref[:, 1], "--", color=COLORS["reference"],
            label="desired")
    ax.plot(*log["truth/position"][:, :2].T, color=COLORS["truth"],
            label="real")
    for name in logged_estimators(log):
        ax.plot(*log[f"{name}/position"][:, :2].T, color=_color(name),
                lw=0.8, label=_label(name))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("XY plane (Figs. 3-8, 3-12)")
    out.append(save(fig, folder, "fig3_8_xy"))

    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7.0, 6.0))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref.T, "--", color=COLORS["reference"], label="desired")
    ax.plot(*log["truth/position"].T, color=COLORS["truth"], label="real")
    for name in logged_estimators(log):
        ax.plot(*log[f"{name}/position"].T, color=_color(name), lw=0.8,
                label=_label(name))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    top = float(np.nanmax(log["truth/position"][:, 2]))
    ax.set_zlim(0.0, max(4.0, top + 1.0))  # from the ground, as Fig. 3-9
    ax.legend(fontsize=8)
    ax.set_title("3D (Figs. 3-9, 3-13)")
    out.append(save(fig, folder, "fig3_9_3d"))
    return out


def replay(config: GpsFusionConfig, log, rep) -> None:
    from matplotlib.colors import to_rgba

    rep.add_trajectory_line("reference", log["reference/position"], BLUE)
    rep.add_trajectory_line("flown_path", log["truth/position"], ORANGE)
    rgba = {"ekf": (0.85, 0.15, 0.15, 1.0), "pf": (0.15, 0.6, 0.15, 1.0),
            "bias_ekf": (0.55, 0.2, 0.75, 1.0),
            "pf_bias": (0.55, 0.35, 0.15, 1.0)}
    for name in logged_estimators(log):
        p = log[f"{name}/position"]
        rep.add_trajectory_line(f"estimates/{name}", p, rgba.get(
            name, to_rgba(_color(name))))
    g = log["gps/position"]
    ok = np.all(np.isfinite(g), axis=1)
    rep.add_points("gps_fixes", g[ok], (0.5, 0.5, 0.5, 1.0))
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"], arm_length=config.quadrotor.arm_length)
    c = config.reference.center
    rep.set_camera([c[0] - 12.0, c[1] - 12.0, 10.0],
                   [c[0], c[1], config.reference.altitude])


SCENARIO = Scenario(
    name="gps-fusion",
    description="Outdoor quadrotor on a 3 m spiral under wind, sliding-mode "
                "loop on an estimate; EKF, PF and bias EKF compared on the "
                "same GPS (urban-canyon error, dropouts), IMU, optic flow",
    config_type=GpsFusionConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="ch. 3, Figs. 3-1 to 3-13; 4.3.1",
    min_duration=phases_duration,
    randomness=lambda config: True,  # GPS, IMU, flow, wind: always noisy
)
if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
