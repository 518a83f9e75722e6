"""collision-free's plots (``plots/*.png``) and replay scene."""

from __future__ import annotations

import math

import numpy as np

from uavlab.plotting import interp_rows
from uavlab.scenarios.collision_free.config import CollisionFreeConfig, world_of
from uavlab.scenarios.collision_free.report import repulsion_magnitude
from uavlab.systems.references import long_axis_yaw


def _wall_segment(config, half_width=4.5):
    yaw = long_axis_yaw(config.reference)
    c = np.asarray(config.reference.center, float)
    u = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-u[1], u[0]])
    face = c + config.world.wall_distance * u
    return face - half_width * left, face + half_width * left, u


def plots(config: CollisionFreeConfig, log: dict, folder) -> list:
    import matplotlib.pyplot as plt

    folder = str(folder)
    paths = []
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    tr = np.asarray(log["reference/t"])
    r = np.asarray(log["reference/position"])
    a, b, u = _wall_segment(config)
    has_slam = "slam/t" in log and len(log["slam/t"]) > 0

    def save(fig, name):
        path = f"{folder}/{name}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)

    # Fig. 4-3: 3D view.
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(r[:, 0], r[:, 1], r[:, 2], "k--", lw=1, label="reference")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "b", lw=1.5, label="UAV")
    h = 2.5
    xs = [a[0], b[0], b[0], a[0], a[0]]
    ys = [a[1], b[1], b[1], a[1], a[1]]
    zs = [0, 0, h, h, 0]
    ax.plot(xs, ys, zs, "r", lw=1.5, label="wall")
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.add_collection3d(Poly3DCollection(
        [list(zip(xs[:4], ys[:4], zs[:4]))], color="r", alpha=0.15))
    if "map/points" in log and len(log["map/points"]):
        mp = np.asarray(log["map/points"])
        ax.scatter(mp[:, 0], mp[:, 1], mp[:, 2], s=1, c="g", alpha=0.3,
                   label="sparse map")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Fig. 4-3: collision-free lemniscate tracking near a wall")
    ax.legend(loc="upper left", fontsize=8)
    save(fig, "fig4_3_3d")

    # Fig. 4-4: aerial view.
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(r[:, 0], r[:, 1], "k--", lw=1, label="reference")
    ax.plot(p[:, 0], p[:, 1], "b", lw=1.5, label="UAV")
    ax.plot([a[0], b[0]], [a[1], b[1]], "r", lw=4, label="wall")
    if has_slam:
        ps = np.asarray(log["slam/position"])
        ax.plot(ps[:, 0], ps[:, 1], "g", lw=0.8, alpha=0.8,
                label="SLAM + EKF estimate")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.axis("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 4-4: collision-free trajectory tracking (top view)")
    save(fig, "fig4_4_top")

    # Figs. 4-5 / 4-6: x and y responses.
    for k, name, fig_no in ((0, "x", "4_5"), (1, "y", "4_6")):
        fig, ax = plt.subplots(figsize=(8, 3.2))
        ax.plot(tr, r[:, k], "k--", lw=1, label=f"{name}_d")
        ax.plot(t, p[:, k], "b", lw=1.2, label=name)
        if has_slam:
            ax.plot(log["slam/t"], np.asarray(log["slam/position"])[:, k],
                    "g", lw=0.8, alpha=0.8, label=f"{name} estimate")
        if k == 1 or abs(u[k]) > 0.5:
            wall_coord = (config.reference.center[k]
                          + config.world.wall_distance * u[k])
            ax.axhline(wall_coord, color="r", lw=2, label="wall")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        ax.set_title(f"Fig. {fig_no.replace('_', '-')}: {name} position "
                     "response for a lemniscate trajectory")
        save(fig, f"fig{fig_no}_{name}")

    # Fig. 4-7: tracking error.
    ref_t = interp_rows(tr, r, t)
    err = p - ref_t
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for k, name in enumerate("xyz"):
        ax.plot(t, err[:, k], lw=1, label=f"e_{name}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 4-7: tracking error")
    save(fig, "fig4_7_error")

    # Fig. 4-8: control inputs and the repulsive term.
    tc = np.asarray(log["command/t"])
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(tc, np.degrees(log["command/phi_d"]), lw=1, label="phi_d")
    axes[0].plot(tc, np.degrees(log["command/theta_d"]), lw=1,
                 label="theta_d")
    if "avoidance/angle_offset" in log:  # the 3-D field's offsets
        off = np.degrees(np.asarray(log["avoidance/angle_offset"]))
        axes[0].plot(log["avoidance/t"], off[:, 0], "r", lw=1,
                     label="d phi_d (3-D field)")
        axes[0].plot(log["avoidance/t"], off[:, 1], "m", lw=1,
                     label="d theta_d (3-D field)")
        axes[1].plot(log["avoidance/t"], log["avoidance/climb_rate_offset"],
                     "r", lw=1, label="climb offset (3-D field)")
    else:
        axes[0].plot(log["avoidance/t"],
                     np.degrees(log["avoidance/repulsive_force"]), "r", lw=1,
                     label="F_rep (4.23)")
    axes[0].set_ylabel("angle [deg]")
    axes[0].legend(fontsize=8)
    axes[1].plot(tc, log["command/zdot_d"], lw=1, label="zdot_d")
    axes[1].set_ylabel("[m/s]")
    axes[1].legend(fontsize=8)
    axes[2].plot(tc, log["command/psidot_d"], lw=1, label="psidot_d")
    axes[2].set_ylabel("[rad/s]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Fig. 4-8: trajectory tracking control inputs")
    save(fig, "fig4_8_inputs")

    # Obstacle distance: estimate (4.22) vs truth.
    to = np.asarray(log["obstacle/t"])
    fig, ax = plt.subplots(figsize=(8, 3.2))
    three_d = config.avoidance_mode == "3d"
    ax.plot(to, log["obstacle/distance_true"], "k", lw=1,
            label="true distance along the velocity" if three_d
            else "true frontal distance")
    est = np.asarray(log["obstacle/distance_estimate"]).copy()
    est[np.asarray(log["obstacle/valid"]) < 0.5] = np.nan
    ax.plot(to, est, "b.", ms=2, label="3-D estimate (nearest map points "
            "in view)" if three_d else "estimate d (4.22)")
    field_params = (config.avoidance.repulsion_3d if three_d
                    else config.avoidance.repulsion)
    ax.axhline(field_params.safe_distance, color="orange", lw=1,
               ls="--", label="d_s")
    ax.axhline(config.collision_distance, color="r", lw=1, ls=":",
               label="0.3 m")
    ax.set_ylim(0, field_params.safe_distance + 1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("d [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("3-D obstacle distance from the sparse map" if three_d
                 else "Frontal obstacle distance from the sparse map")
    save(fig, "obstacle_distance")

    if config.world.layout == "cluttered":
        paths.extend(clutter_plots(config, log, folder))

    # Fig. 4-2 (bottom): horizontal projection of the sparse map.
    if "map/points" in log and len(log["map/points"]):
        mp = np.asarray(log["map/points"])
        fig, ax = plt.subplots(figsize=(6.5, 6))
        ax.plot(mp[:, 0], mp[:, 1], "g.", ms=2, label="sparse map points")
        ax.plot(p[:, 0], p[:, 1], "b", lw=1, label="UAV")
        ax.plot([a[0], b[0]], [a[1], b[1]], "r", lw=2, alpha=0.5,
                label="wall face (truth)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.axis("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title("Fig. 4-2: horizontal projection of the sparse map")
        save(fig, "fig4_2_sparse_map")
    if has_slam:
        ts = np.asarray(log["slam/t"])
        fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
        ps = np.asarray(log["slam/position"])
        truth_s = interp_rows(t, p, ts)
        axes[0].plot(ts, np.linalg.norm(ps - truth_s, axis=1), lw=1)
        axes[0].set_ylabel("|error| [m]")
        axes[0].set_title("Visual-inertial localization error")
        axes[1].plot(ts, log["slam/tracking"], lw=1, label="tracking")
        axes[1].set_ylabel("tracking (0/1)")
        axes[1].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        save(fig, "localization")
    return paths


CLUTTER_COLORS = {"pole": "tab:blue", "hanging": "tab:purple",
                  "crate": "tab:brown"}


def obstacle_footprints(world) -> list:
    """(name, kind, corners (4, 2) world, base, top) of every obstacle box
    (the room's columns/crates and the clutter)."""
    out = []
    for name, c, R, h in world.obstacle_boxes():
        corners = np.array([[sx * h[0], sy * h[1]] for sx, sy in
                            ((1, 1), (-1, 1), (-1, -1), (1, -1))])
        xy = c[:2] + corners @ R[:2, :2].T
        kind = name.split("_")[-1] if name.startswith("clutter") else "room"
        out.append((name, kind, xy, c[2] - h[2], c[2] + h[2]))
    return out


def detour_paths(log: dict, every: float = 1.0) -> list:
    """The local planner's active paths (K, 3) while on a detour, one per
    ``every`` seconds at most (``planner/path``: the vertex count, then the
    vertices)."""
    if "planner/t" not in log or not len(log["planner/t"]):
        return []
    t = np.asarray(log["planner/t"])
    rows = np.asarray(log["planner/path"])
    on = np.asarray(log["planner/detour"]) > 0.5
    out, last = [], -math.inf
    for k in np.flatnonzero(on):
        if t[k] - last < every:
            continue
        n = int(min(rows[k, 0], (rows.shape[1] - 1) // 3))
        if n >= 2:
            out.append(rows[k, 1:1 + 3 * n].reshape(n, 3))
            last = t[k]
    return out


def planner_paths(ax, log: dict) -> None:
    """Top view: the planner's detour paths (orange, one a second) and the
    flown reference while on a detour."""
    paths = detour_paths(log)
    for i, path in enumerate(paths):
        ax.plot(path[:, 0], path[:, 1], color="tab:orange", lw=0.7,
                alpha=0.6, label="planned detours" if i == 0 else None)
    if paths:
        q = np.asarray(log["planner/position"])
        on = np.asarray(log["planner/detour"]) > 0.5
        ax.scatter(q[on, 0], q[on, 1], s=1, color="tab:red", lw=0,
                   label="reference flown on a detour")


def clutter_plots(config: CollisionFreeConfig, log: dict, folder) -> list:
    """The cluttered world's top view (obstacles' footprints, labelled
    with their height span) and body clearance vs time."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    folder = str(folder)
    world = world_of(config)
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    r = np.asarray(log["reference/position"])
    paths = []
    fig, ax = plt.subplots(figsize=(7, 6.5))
    for name, kind, xy, lo, hi in obstacle_footprints(world):
        color = CLUTTER_COLORS.get(kind, "0.5")
        ax.add_patch(Polygon(xy, closed=True, fc=color, ec="k", lw=0.6,
                             alpha=0.35 if kind == "hanging" else 0.6,
                             ls="--" if kind == "hanging" else "-"))
        ax.text(*xy.mean(axis=0), f"{lo:.1f}-{hi:.1f}", fontsize=6,
                ha="center", va="center", clip_on=True)
    voxels = np.asarray(log.get("free_space/voxels", np.zeros((0, 3))))
    level = np.abs(voxels[:, 2] - config.reference.altitude) < 0.3 \
        if voxels.size else np.zeros(0, bool)
    if level.any():
        ax.scatter(voxels[level, 0], voxels[level, 1], s=2, marker="s",
                   color="0.75", alpha=0.5, lw=0,
                   label="carved free (flight level +-0.3 m)")
    ax.plot(r[:, 0], r[:, 1], "k--", lw=1, label="reference")
    planner_paths(ax, log)
    sc = ax.scatter(p[::5, 0], p[::5, 1], c=p[::5, 2], s=3, cmap="viridis",
                    label="UAV (colour: z)")
    fig.colorbar(sc, ax=ax, label="z [m]", shrink=0.7)
    if "slam/position" in log and len(log["slam/position"]):
        ps = np.asarray(log["slam/position"])
        ax.plot(ps[:, 0], ps[:, 1], "g", lw=0.6, alpha=0.6,
                label="SLAM + EKF estimate")
    a, b, _ = _wall_segment(config)
    ax.plot([a[0], b[0]], [a[1], b[1]], "r", lw=4, label="front wall")
    for kind, color in CLUTTER_COLORS.items():
        ax.plot([], [], "s", color=color, label=kind)
    c = np.asarray(config.reference.center, float)
    span = 0.5 * config.reference.size + 1.5
    ax.set_xlim(c[0] - span, c[0] + span)
    ax.set_ylim(c[1] - span, c[1] + span)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Cluttered world, top view (labels: height span [m])")
    path = f"{folder}/clutter_top.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(path)

    body = world.clearance(p) - config.hull_radius
    governed = "governor/t" in log and len(log["governor/t"])
    fig, axes = plt.subplots(3 if governed else 2, 1,
                             figsize=(8, 7 if governed else 5), sharex=True)
    axes[0].plot(t, body, "b", lw=1, label="body clearance (obstacles)")
    axes[0].plot(t, world.clearance(p, include_walls=True)
                 - config.hull_radius, "c", lw=0.8, alpha=0.7,
                 label="... walls included")
    axes[0].axhline(0.0, color="r", lw=1.2, label="contact")
    axes[0].set_ylim(min(-0.2, float(np.min(body, initial=0.0)) - 0.05),
                     2.0)
    axes[0].set_ylabel("[m]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"True clearance (centre distance - hull radius "
                      f"{config.hull_radius:g} m)")
    axes[1].plot(log["avoidance/t"], np.degrees(repulsion_magnitude(
        config, log)), "r", lw=1, label="|F_rep| [deg]")
    axes[1].set_ylabel("[deg]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=8)
    if governed:
        tg = np.asarray(log["governor/t"])
        axes[2].plot(tg, log["governor/pace"], "k", lw=1.2,
                     label="pace (governed / nominal)")
        for name, color in (("map_factor", "g"), ("view_factor", "b"),
                            ("obstacle_factor", "r"), ("lag_factor", "m")):
            axes[2].plot(tg, log[f"governor/{name}"], color, lw=0.7,
                         alpha=0.7, label=name.replace("_", " "))
        axes[2].set_ylim(-0.05, 1.05)
        axes[2].set_xlabel("t [s]")
        axes[2].legend(fontsize=7, ncol=4, loc="lower left")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    path = f"{folder}/clearance.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(path)
    return paths


def replay(config: CollisionFreeConfig, log: dict, rep) -> None:
    yaw = long_axis_yaw(config.reference)
    world = world_of(config)
    clutter_rgba = {"pole": (0.25, 0.45, 0.85, 1.0),
                    "hanging": (0.6, 0.35, 0.75, 0.9),
                    "crate": (0.6, 0.45, 0.3, 1.0)}
    for name, size, X in world.boxes():
        if name == "floor":
            rep.add_box(f"world/{name}", size, X, (0.75, 0.72, 0.68, 1.0))
        elif name == "front_wall":
            rep.add_box(f"world/{name}", size, X, (0.85, 0.3, 0.25, 0.9))
        elif name.startswith("obstacle"):
            rep.add_box(f"world/{name}", size, X, (0.6, 0.5, 0.4, 1.0))
        elif name.startswith("clutter"):
            rep.add_box(f"world/{name}", size, X, clutter_rgba.get(
                name.split("_")[-1], (0.6, 0.5, 0.4, 1.0)))
        # side/back walls left out so the view stays open
    rep.add_trajectory_line("reference", log["reference/position"],
                            (0.2, 0.2, 0.2, 1.0), 1.5)
    rep.add_trajectory_line("flown", log["truth/position"],
                            (0.1, 0.35, 0.85, 1.0), 2.5)
    if "slam/position" in log and len(log["slam/position"]):
        rep.add_trajectory_line("estimate", log["slam/position"],
                                (0.1, 0.65, 0.2, 1.0), 1.5)
    if "map/points" in log and len(log["map/points"]):
        rep.add_points("sparse_map", log["map/points"],
                       (0.1, 0.7, 0.2, 1.0), 0.03)
    if "planner/t" in log and len(log["planner/t"]):
        from pydrake.geometry import Sphere

        q = np.asarray(log["planner/position"], float).copy()
        q[np.asarray(log["planner/detour"]) < 0.5] = np.nan
        rep.add_trajectory_line("planner/detours", q,
                                (0.95, 0.5, 0.1, 1.0), 2.0)
        rep.add_moving("planner/flown_reference", Sphere(0.05),
                       log["planner/t"], log["planner/position"],
                       rgba=(0.95, 0.5, 0.1, 1.0))
    rep.add_drone("drone", log["truth/t"], log["truth/position"],
                  log["truth/rpy"], arm_length=0.18)
    c = np.array([*config.reference.center, 1.0])
    back = c - 5.0 * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    rep.set_camera(back + [0, 0, 3.0], c)
