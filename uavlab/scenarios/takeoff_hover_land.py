"""`takeoff-hover-land`: the outdoor quadrotor's automatic flight (ch. 2.1).

The 1.38 kg platform rests on the floor, takes off when commanded, climbs on
the altitude set-point ramp to hover, hovers, and lands with a flare, all on
the embedded PD attitude stabilisation and PD altitude regulation with true
state feedback.

    python -m uavlab.scenarios.takeoff_hover_land --set flight_modes.hover_altitude=3
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavlab.blocks.logs import THRUST_TORQUE, log_command, log_truth
from uavlab.config import require
from uavlab.diagrams.takeoff_hover_land import (
    TakeoffDiagramConfig,
    build_takeoff_hover_land,
)
from uavlab.metrics import metric, not_reached
from uavlab.plotting import figure, save
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.simulate import truth_check
from uavlab.systems.controllers.flight_modes import (
    LANDED,
    LANDING,
    MISSION,
    MODE_NAMES,
)


@dataclass(frozen=True)
class TakeoffConfig(TakeoffDiagramConfig):
    """`takeoff-hover-land` configuration.

    duration: simulated seconds (long enough for the landing to finish).
    seed: seeds the wind (with ``wind`` set); calm air is deterministic.
    quadrotor: the outdoor platform's rigid body (ch. 2.1).
    plant_time_step: the plant's RK4 step [s].
    attitude: the embedded PD gains.
    wind: the gusty wind (Fig. 3-3); null: calm air.
    flight_modes: take-off/landing schedule and ramps.
    log_period: logging period [s].
    """

    duration: float = 30.0
    log_period: float = 0.01

    def __post_init__(self):
        super().__post_init__()
        require(self.log_period > 0, "log_period", "must be > 0 s")


def build(config: TakeoffConfig, session) -> BuiltRun:
    h = build_takeoff_hover_land(config)
    rec = SignalRecorder(h.builder)
    log_truth(rec, h.plant.GetOutputPort("state"), config.log_period)
    rec.add("setpoint", h.modes.GetOutputPort("setpoint"),
            {"attitude": slice(0, 3), "altitude": 3, "climb_rate": 4},
            period=config.log_period)
    rec.add("mode", h.modes.GetOutputPort("mode"), {"mode": 0},
            period=config.log_period)
    log_command(rec, h.controller.GetOutputPort("thrust_torque"),
                THRUST_TORQUE, config.log_period, "thrust_torque")
    return BuiltRun(h.builder.Build(), rec, check=truth_check(h.plant),
                    handles=h)


def touchdown_speed(log) -> float:
    """Vertical speed at the last sample before the floor stops the body
    during the landing (NaN if it never landed)."""
    t = log["truth/t"]
    z = log["truth/position"][:, 2]
    vz = log["truth/velocity"][:, 2]
    mode = np.interp(t, log["mode/t"], log["mode/mode"])
    landing = np.flatnonzero((mode >= LANDING - 0.01) | (
        (mode <= LANDED + 0.01) & (t > t[np.argmax(z)])))
    if landing.size == 0:
        return float("nan")
    on_floor = landing[z[landing] <= 1e-3]
    if on_floor.size == 0:
        return float("nan")
    i = max(on_floor[0] - 1, 0)
    return float(abs(vz[i]))


def phases_duration(config: TakeoffConfig) -> float:
    """Take-off, hover and the landing to the floor (descent, then flare),
    plus a second on the floor; without a landing (land_time = inf) the
    climb to hover and a second of it."""
    fm = config.flight_modes
    if math.isinf(fm.land_time):
        return fm.takeoff_time + fm.hover_altitude / fm.climb_rate + 1.0
    descent = max(fm.hover_altitude - fm.flare_height, 0.0) / fm.descent_rate
    flare = min(fm.flare_height, fm.hover_altitude) / fm.flare_rate
    return fm.land_time + descent + flare + 1.0


def metrics(config: TakeoffConfig, log) -> dict:
    """Every metric; one whose phase the run did not reach (hover, the
    touchdown) is null with a note (`uavlab.metrics.not_reached`)."""
    t = log["truth/t"]
    z = log["truth/position"][:, 2]
    mode = np.round(np.interp(t, log["mode/t"], log["mode/mode"]))
    hover = mode == MISSION
    target = config.flight_modes.hover_altitude
    end = f"the run ends at {t[-1]:.3g} s"
    landing = bool(np.any(mode == LANDING))
    speed = touchdown_speed(log) if landing else float("nan")
    no_landing = (f"the landing never began ({end}; land_time = "
                  f"{config.flight_modes.land_time:g} s)")
    out = {
        "max_altitude": metric(float(z.max()), "m"),
        "overshoot": metric(float(max(0.0, z.max() - target)), "m"),
        "touchdown_speed": metric(speed, "m/s") if math.isfinite(speed)
        else not_reached("m/s", no_landing if not landing
                         else f"never touched down ({end})"),
        "final_altitude": metric(float(z[-1]), "m"),
        "landed_at_end": metric(int(mode[-1] == LANDED), "") if landing
        else not_reached("", no_landing),
    }
    if hover.any():
        err = z[hover] - target
        out["hover_altitude_rmse"] = metric(float(np.sqrt(np.mean(err ** 2))),
                                            "m")
        drift = np.linalg.norm(log["truth/position"][hover, :2], axis=1)
        out["hover_horizontal_drift"] = metric(float(drift.max()), "m")
    else:
        why = f"never reached hover ({end})"
        out["hover_altitude_rmse"] = not_reached("m", why)
        out["hover_horizontal_drift"] = not_reached("m", why)
    return out


def plots(config: TakeoffConfig, log, folder) -> list:
    t = log["truth/t"]
    fig, axes = figure(3, 1, size=(8.0, 7.0), sharex=True)
    ax = axes[0, 0]
    ax.plot(log["setpoint/t"], log["setpoint/altitude"], "--",
            label="altitude set-point z_d")
    ax.plot(t, log["truth/position"][:, 2], label="altitude z")
    ax.set_ylim(bottom=min(-0.1, float(log["setpoint/altitude"].min())))
    ax.set_ylabel("z [m]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.set_title("automatic take-off, hover and landing")
    ax = axes[1, 0]
    ax.plot(t, log["truth/velocity"][:, 2], label="vertical speed")
    ax.set_ylabel("ż [m/s]")
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    ax2.step(log["mode/t"], log["mode/mode"], "k:", where="post", lw=1)
    ax2.set_yticks(list(MODE_NAMES), list(MODE_NAMES.values()), fontsize=7)
    ax = axes[2, 0]
    ax.plot(log["thrust_torque/t"], log["thrust_torque/thrust"],
            label="thrust T")
    ax.axhline(config.quadrotor.mass * config.quadrotor.gravity, color="grey",
               ls=":", label="weight m g")
    ax.set_ylabel("T [N]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    out = [save(fig, folder, "altitude")]
    fig, axes = figure(1, 1, size=(8.0, 3.0))
    ax = axes[0, 0]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ax.plot(t, np.degrees(log["truth/rpy"][:, i]), label=name)
    ax.set_ylabel("attitude [deg]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    out.append(save(fig, folder, "attitude"))
    return out


def replay(config: TakeoffConfig, log, rep) -> None:
    rep.add_box("floor", (4.0, 4.0, 0.02), np.array(
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.01], [0, 0, 0, 1.0]]),
        (0.55, 0.6, 0.55, 1.0))
    rep.add_trajectory_line("flown_path", log["truth/position"])
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"], arm_length=config.quadrotor.arm_length)
    rep.set_camera([3.0, -3.0, 2.5], [0, 0, 1.0])


SCENARIO = Scenario(
    name="takeoff-hover-land",
    description="outdoor quadrotor: embedded PD attitude/altitude, automatic "
                "take-off, hover and landing (ch. 2.1)",
    config_type=TakeoffConfig,
    build=build,
    metrics=metrics,
    plots=plots,
    replay=replay,
    thesis_reference="ch. 2.1",
    min_duration=phases_duration,
    # calm air has no noise source: the seed moves nothing
    randomness=lambda config: config.wind is not None,
)
if __name__ == "__main__":  # ``python -m uavlab.scenarios.<name>``
    from uavlab.runner import main

    raise SystemExit(main(SCENARIO))
