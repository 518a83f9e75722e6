"""Figures of a face-following run: Figs. 5-4, 5-6 to 5-12, and its replay.

They read the face chain's log groups (`uavlab.blocks.face`'s ``vision/*``,
``tracker/*``, ``altitude/*`` as the face-follower scenario logs them) and
take what they need of a scenario's metrics (the tracking mask, the
thesis's RMSE) as arguments, so any diagram built on the face chain can
draw them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavlab.plotting import save

AXES = ("x (lateral)", "y (depth)", "z (altitude)")


def make_plots(config, log: dict, folder, *, tracking, thesis_rmse: dict
               ) -> list:
    """Every figure into ``folder``: ``config`` is the scenario's
    ``FaceFollowerConfig``, ``tracking`` the boolean mask of the vision
    samples with a tracked face, ``thesis_rmse`` the thesis's RMSE per axis
    (``x``, ``y``, ``z``) [m]."""
    import matplotlib.pyplot as plt

    tracking = np.asarray(tracking, dtype=bool)
    folder = Path(folder)
    paths = []
    t_v = np.asarray(log["vision/t"])
    est = np.asarray(log["vision/relative_position"])
    true = np.asarray(log["vision/relative_position_true"])
    est_plot = np.where(tracking[:, None], est, np.nan)

    # Fig. 5-6: altitude speed, Luenberger vs Euler + Chebyshev.
    t_a = np.asarray(log["altitude/t"])
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(log["truth/t"], np.asarray(log["truth/velocity"])[:, 2], "k",
            lw=1, label="true $\\dot z$")
    ax.plot(t_a, np.asarray(log["altitude/chebyshev"])[:, 1], "b--", lw=1,
            label="Euler + Chebyshev I (5.16)-(5.17)")
    ax.plot(t_a, np.asarray(log["altitude/luenberger"])[:, 1], "r", lw=1.2,
            label="Luenberger (5.20)")
    ax.set(xlabel="t [s]", ylabel="$\\dot z$ [m/s]",
           title="Altitude speed estimation (Fig. 5-6)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(save(fig, folder, "fig5_6_altitude_speed"))

    # Fig. 5-8: Kalman tracking on the image.
    st = np.asarray(log["tracker/state"])
    meas = np.asarray(log["tracker/measurement"])
    case = np.asarray(log["tracker/case"]).reshape(-1)
    t_k = np.asarray(log["tracker/t"])
    detected = case == 0
    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for i, name in enumerate(("$\\bar x$ [px]", "$\\bar y$ [px]",
                              "$\\bar d$ [px]")):
        axs[i].plot(t_k[detected], meas[detected, i], "r.", ms=3,
                    label="detection used (5.3)")
        axs[i].plot(t_k[~detected], meas[~detected, i], "x", color="orange",
                    ms=3, label="hold / $\\chi_{init}$ (5.2)")
        axs[i].plot(t_k, st[:, i], "b", lw=1, label="Kalman (5.1)")
        axs[i].set_ylabel(name)
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=7, ncol=3)
    axs[0].set_title("Kalman filter tracking (Fig. 5-8)")
    axs[-1].set_xlabel("t [s]")
    paths.append(save(fig, folder, "fig5_8_kalman_tracking"))

    # Fig. 5-9 and 5-10: estimated vs true relative position, errors.
    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for i in range(3):
        axs[i].plot(t_v, true[:, i], "k", lw=1, label="ground truth")
        axs[i].plot(t_v, est_plot[:, i], "r--", lw=1, label="vision")
        axs[i].set_ylabel(f"{AXES[i]} [m]")
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[0].set_title("Relative position: vision vs ground truth (Fig. 5-9)")
    axs[-1].set_xlabel("t [s]")
    paths.append(save(fig, folder, "fig5_9_relative_position"))

    err = est_plot - true
    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for i, axis in enumerate("xyz"):
        rmse = float(np.sqrt(np.nanmean(err[:, i] ** 2)))
        axs[i].plot(t_v, err[:, i], "b", lw=1,
                    label=f"RMSE {rmse:.3f} m (thesis "
                          f"{thesis_rmse[axis]:.3f})")
        axs[i].set_ylabel(f"error {axis} [m]")
        axs[i].legend(fontsize=8, loc="upper right")
        axs[i].grid(alpha=0.3)
    axs[0].set_title("Vision estimation error (Fig. 5-10)")
    axs[-1].set_xlabel("t [s]")
    paths.append(save(fig, folder, "fig5_10_estimation_error"))

    # Fig. 5-7 and 5-11: face and drone in the world.
    t_w = np.asarray(log["walker/t"])
    face = np.asarray(log["walker/face_position"])
    t_d = np.asarray(log["truth/t"])
    drone = np.asarray(log["truth/position"])
    fig = plt.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(face[:, 0], face[:, 1], face[:, 2], "r", label="face")
    ax.plot(drone[:, 0], drone[:, 1], drone[:, 2], "b", label="drone")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]",
           title="3D trajectory (Fig. 5-7)")
    ax.legend()
    paths.append(save(fig, folder, "fig5_7_trajectory_3d"))

    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for i, name in enumerate("xyz"):
        axs[i].plot(t_w, face[:, i], "r", lw=1, label="face")
        axs[i].plot(t_d, drone[:, i], "b", lw=1, label="drone")
        axs[i].set_ylabel(f"{name} [m]")
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[0].set_title("Relative position control performance (Fig. 5-11)")
    axs[-1].set_xlabel("t [s]")
    paths.append(save(fig, folder, "fig5_11_following"))

    # Fig. 5-12: the drone's position relative to the face.
    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    setpoint = (0.0, config.control.distance, 0.0)
    for i in range(3):
        axs[i].plot(t_v, true[:, i], "b", lw=1, label="relative position")
        axs[i].axhline(setpoint[i], color="k", ls=":", lw=1,
                       label="set-point")
        axs[i].set_ylabel(f"{AXES[i]} [m]")
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[0].set_title("Quadrotor position relative to the face (Fig. 5-12)")
    axs[-1].set_xlabel("t [s]")
    paths.append(save(fig, folder, "fig5_12_relative"))

    paths.append(annotated_frames(config, log, folder))
    return paths


def annotated_frames(config, log: dict, folder) -> Path:
    """Fig. 5-4: frames re-rendered from the log (the drone's true pose and
    the walker at that time), all full-frame detections dotted red, the
    tracked face (the logged Kalman estimate) solid yellow."""
    import cv2

    from uavlab.blocks.camera_rig import build_camera_rig
    from uavlab.systems.vision.annotate import annotate_frame
    from uavlab.systems.vision.face_detection import (
        detect_full_frame,
        frame_rng,
    )

    rig = build_camera_rig(config.walker, lighting=config.lighting,
                           camera=config.camera_params())
    params = config.detection_params()
    t_d = np.asarray(log["truth/t"])
    pos = np.asarray(log["truth/position"])
    rpy = np.asarray(log["truth/rpy"])
    t_k = np.asarray(log["tracker/t"])
    st = np.asarray(log["tracker/state"])
    acquired = np.asarray(log["tracker/acquired"]).reshape(-1) > 0.5
    period = config.detection.period
    tiles = []
    end = float(t_k[-1]) - period
    times = [t for t in config.frames_at if t <= end] or \
        [0.5 * end, end]
    for t in times:
        # The image of the pass at t: the tracker's estimate of it is the
        # sample logged one period later.
        t_img = round(t / period) * period
        k = int(np.argmin(np.abs(t_k - (t_img + period))))
        i = int(np.argmin(np.abs(t_d - t_img)))
        state = np.r_[pos[i], rpy[i], np.zeros(6)]
        rgb = rig.render(state, t_img)
        if params.noise_std > 0:  # show the noise the detector saw
            noise = frame_rng(params, t_img).normal(0.0, params.noise_std,
                                                     rgb.shape)
            rgb = np.clip(rgb + noise, 0, 255).astype(np.uint8)
        detections = detect_full_frame(rgb, params, upscale=1.5)
        tracked = st[k, :3] if acquired[k] else None
        tiles.append(annotate_frame(rgb, detections, tracked,
                                    label=f"t = {t_img:.1f} s"))
    path = Path(folder) / "fig5_4_annotated_frames.png"
    if tiles:
        while len(tiles) % 2:
            tiles.append(np.zeros_like(tiles[0]))
        rows = [np.hstack(tiles[j:j + 2]) for j in range(0, len(tiles), 2)]
        cv2.imwrite(str(path), np.vstack(rows)[:, :, ::-1])
    return path


def make_replay(config, log: dict, rep) -> None:
    from pydrake.geometry import Sphere

    t = np.asarray(log["truth/t"])
    rep.add_drone("drone", t, np.asarray(log["truth/position"]),
                  np.asarray(log["truth/rpy"]))
    t_w = np.asarray(log["walker/t"])
    face = np.asarray(log["walker/face_position"])
    rep.add_moving("face", Sphere(0.1), t_w, face)
    rep.add_trajectory_line("face_path", face, rgba=(0.9, 0.2, 0.2, 1.0))
    rep.add_trajectory_line("drone_path", np.asarray(log["truth/position"]))
