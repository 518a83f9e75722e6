"""collision-free's metrics (``metrics.json``): the wall room's,
the cluttered world's and the localization's."""

from __future__ import annotations

import math

import numpy as np

from uavlab.blocks.estimators import estimator_names
from uavlab.plotting import interp_rows
from uavlab.scenarios.collision_free.config import CollisionFreeConfig, world_of


def repulsion_magnitude(config: CollisionFreeConfig, log: dict,
                        t=None) -> np.ndarray:
    """|F_rep| as an angle [rad] per ``avoidance/t`` sample (or at ``t``):
    the frontal law's |repulsive_force|, or command_unit |F| of the 3-D
    field."""
    ta = np.asarray(log["avoidance/t"])
    if "avoidance/repulsive_vector" in log:
        f = (config.avoidance.repulsion_3d.command_unit * np.linalg.norm(
            np.asarray(log["avoidance/repulsive_vector"]), axis=1))
    else:
        f = np.abs(np.asarray(log["avoidance/repulsive_force"]))
    return f if t is None else interp_rows(ta, f, t)


def metrics(config: CollisionFreeConfig, log: dict) -> dict:
    if config.avoidance_mode == "3d" or config.world.layout != "wall":
        out = clutter_metrics(config, log)
    else:
        out = wall_metrics(config, log)
    out.update(localization_metrics(config, log))
    return out


def clutter_metrics(config: CollisionFreeConfig, log: dict) -> dict:
    """True clearance (`World.clearance` on the logged truth, 100 Hz),
    collisions, time the reference was given up, tracking away from the
    obstacles, and the 3-D distance's error."""
    c = config
    out = {}
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    e3 = np.linalg.norm(p - ref, axis=1)
    world = world_of(c)
    centre = world.clearance(p)
    body = centre - c.hull_radius
    with_walls = world.clearance(p, include_walls=True) - c.hull_radius
    dt = np.diff(t, append=t[-1]) if t.size else t
    hull = (f"centre distance to the nearest obstacle box - hull_radius "
            f"{c.hull_radius:g} m")
    k = int(np.argmin(body)) if body.size else 0
    finite = np.isfinite(body)
    out["min_clearance"] = {
        "value": float(body[k]) if finite.any() else math.nan, "unit": "m",
        "target": 0.0, "note": hull + "; obstacles and the room's "
        "columns/crates, not the walls"}
    out["min_clearance_at"] = {"value": float(t[k]) if t.size else math.nan,
                               "unit": "s",
                               "note": world.nearest_obstacle(p[k])[1]
                               if t.size else ""}
    out["min_centre_clearance"] = {
        "value": float(np.min(centre)) if t.size else math.nan, "unit": "m",
        "note": "drone centre to the nearest obstacle box"}
    out["min_clearance_with_walls"] = {
        "value": float(np.min(with_walls)) if t.size else math.nan,
        "unit": "m", "note": hull + ", walls included"}
    hit = body < 0.0
    contacts = int(np.count_nonzero(hit[1:] & ~hit[:-1]) + (
        1 if hit.size and hit[0] else 0))
    out["collisions"] = {"value": contacts, "thesis": 0, "unit": "",
                         "note": "contacts: runs of samples with body "
                         "clearance < 0"}
    out["collision_samples"] = {"value": int(np.count_nonzero(hit)),
                                "unit": "", "note": "100 Hz truth samples"}
    out["collision_time"] = {"value": float(np.sum(dt[hit])), "unit": "s"}
    out["collision"] = {"value": int(contacts > 0), "thesis": 0, "unit": ""}
    out["obstacles"] = {"value": len(world.clutter), "unit": "",
                        "note": "clutter boxes and poles"}
    flying = t >= c.reference.start_time + c.reference.ramp_time
    given_up = flying & (e3 > c.give_up_error)
    out["reference_given_up_time"] = {
        "value": float(np.sum(dt[given_up])), "unit": "s",
        "note": f"true 3-D tracking error > give_up_error "
                f"{c.give_up_error:g} m"}
    if "governor/t" in log and len(log["governor/t"]):
        tg = np.asarray(log["governor/t"])
        pace = np.asarray(log["governor/pace"])
        dtg = np.diff(tg, append=tg[-1])
        slow = pace < c.slowed_pace
        out["reference_slowed_time"] = {
            "value": float(np.sum(dtg[slow])), "unit": "s",
            "note": f"the governor's pace < slowed_pace {c.slowed_pace:g} "
                    "of the nominal (no metric map, camera turned away, "
                    "obstacle near)"}
        out["reference_delay"] = {
            "value": float(tg[-1] - log["governor/phase"][-1]), "unit": "s",
            "note": "how far the governed reference is behind the nominal "
                    "one at the end"}
    f = repulsion_magnitude(c, log, t)
    sat = c.avoidance.repulsion_3d if c.avoidance_mode == "3d" \
        else c.avoidance.repulsion
    saturated = flying & (f >= 0.999 * sat.max_command * sat.command_unit)
    out["repulsion_saturated_time"] = {
        "value": float(np.sum(dt[saturated])), "unit": "s",
        "note": "|F_rep| at its saturation"}
    out["repulsion_active_fraction"] = {
        "value": float(np.mean(f[flying] >= c.away_repulsion))
        if flying.any() else 0.0, "unit": "",
        "note": f"|F_rep| >= away_repulsion {c.away_repulsion:g} rad"}
    away = flying & (body > c.away_clearance)
    out["tracking_rmse_away_from_obstacles"] = {
        "value": float(np.sqrt(np.mean(e3[away] ** 2))) if away.any()
        else math.nan, "unit": "m",
        "note": f"3-D error where body clearance > away_clearance "
                f"{c.away_clearance:g} m"}
    out["tracking_rmse"] = {
        "value": float(np.sqrt(np.mean(e3[flying] ** 2))) if flying.any()
        else math.nan, "unit": "m", "note": "3-D error"}
    out["max_tracking_error"] = {
        "value": float(np.max(e3[flying])) if flying.any() else math.nan,
        "unit": "m"}
    flown = float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)))
    asked = float(np.sum(np.linalg.norm(np.diff(ref[:, :2], axis=0),
                                        axis=1)))
    out["flown_path_ratio"] = {
        "value": flown / asked if asked > 0 else math.nan, "unit": "",
        "note": f"horizontal path flown {flown:.1f} m / the reference's "
                f"{asked:.1f} m (a drone held back flies less)"}
    route_end = c.reference.start_time + c.reference.ramp_time \
        + c.reference.period
    progress, finish = route_progress(t, p, ref, route_end,
                                      c.give_up_error)
    out["route_progress"] = {
        "value": progress, "unit": "",
        "note": f"share of the route (the reference's first "
                f"{route_end:g} s: the ramp and one lap) followed in "
                f"order within give_up_error {c.give_up_error:g} m"}
    out["route_finish_time"] = {
        "value": finish, "unit": "s",
        "note": "when the route's end was reached (NaN: not by the end; "
                f"the reference itself: {route_end:g} s)"}
    if "planner/t" in log and len(log["planner/t"]):
        tp = np.asarray(log["planner/t"])
        dtp = np.diff(tp, append=tp[-1])
        status = np.asarray(log["planner/status"])
        out["detour_time"] = {
            "value": float(np.sum(dtp[status > 0.5])), "unit": "s",
            "note": "the local planner's reference off the lemniscate"}
        out["planner_hold_time"] = {
            "value": float(np.sum(dtp[status > 2.5])), "unit": "s",
            "note": "no free path: the planner held the drone"}
    est = np.asarray(log["obstacle/distance_estimate"])
    d_true = np.asarray(log["obstacle/distance_true"])
    valid = np.asarray(log["obstacle/valid"]) > 0.5
    safe = (c.avoidance.repulsion_3d if c.avoidance_mode == "3d"
            else c.avoidance.repulsion).safe_distance
    near = valid & (d_true <= safe)
    out["distance_estimate_error"] = {
        "value": float(np.sqrt(np.mean((est[near] - d_true[near]) ** 2)))
        if near.any() else math.nan, "unit": "m",
        "note": "estimate vs the exact distance along the velocity (3d) "
                "or the heading (frontal), within d_s"}
    out["distance_valid_fraction"] = {
        "value": float(np.mean(valid)) if valid.size else 0.0, "unit": ""}
    voxels = np.asarray(log.get("free_space/voxels", np.zeros((0, 3))))
    if voxels.size:
        out["free_space_false_free"] = {
            "value": float(np.mean(world.clearance(
                voxels, include_walls=True) < 0.0)), "unit": "",
            "note": "share of the voxels carved free whose centre lies "
                    "inside an obstacle or a wall"}
        out["free_space_voxels"] = {"value": int(len(voxels)), "unit": "",
                                    "note": "voxels carved free by the end"}
    return out


def route_progress(t, position, reference, route_end: float,
                   tolerance: float, skip: float = 1.5
                   ) -> tuple[float, float]:
    """(progress, finish time): how much of the route (the reference
    positions (N, 3) at times ``t`` up to ``route_end``) the drone
    (``position`` (N, 3) at the same times) followed in order, and when it
    reached the route's end (NaN: not reached). The progress index k moves
    to the farthest route sample j <= the current sample, at most ``skip``
    metres of arc past k, within ``tolerance`` of the drone (a detour
    round an obstacle on the route skips the part inside it)."""
    t = np.asarray(t, float)
    p = np.asarray(position, float)
    r = np.asarray(reference, float)
    n = int(np.searchsorted(t, route_end, side="right"))
    if n < 2:
        return math.nan, math.nan
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(
        r[:n, :2], axis=0), axis=1))))
    if s[-1] <= 0.0:
        return math.nan, math.nan
    k, finish = 0, math.nan
    for i in range(len(t)):
        hi = min(i, n - 1, int(np.searchsorted(s, s[k] + skip,
                                               side="right")) - 1)
        if hi <= k:
            continue
        near = np.flatnonzero(np.linalg.norm(r[k + 1:hi + 1] - p[i], axis=1)
                              < tolerance)
        if len(near):
            k = k + 1 + int(near[-1])
            if k >= n - 1:
                finish = float(t[i])
                break
    return float(s[k] / s[-1]), finish


def wall_metrics(config: CollisionFreeConfig, log: dict) -> dict:
    out = {}
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    ref = interp_rows(log["reference/t"], log["reference/position"], t)
    err = p - ref
    d_true = np.asarray(log["obstacle/distance_true"])
    wall = np.asarray(log["obstacle/wall_distance"])
    out["min_true_distance"] = {
        "value": float(np.min(d_true)) if d_true.size else math.nan,
        "unit": "m", "target": config.collision_distance}
    out["min_wall_distance"] = {
        "value": float(np.min(wall)) if wall.size else math.nan, "unit": "m"}
    out["collision"] = {
        "value": int(bool(d_true.size) and
                     float(np.min(d_true)) < config.collision_distance),
        "thesis": 0, "unit": ""}
    # Tracking where the repulsion is (almost) inactive, and overall.
    f_rep = interp_rows(log["avoidance/t"],
                        log["avoidance/repulsive_force"], t)
    flying = t >= config.reference.start_time + config.reference.ramp_time
    away = flying & (np.abs(f_rep) < config.away_repulsion)
    xy = np.linalg.norm(err[:, :2], axis=1)
    out["tracking_rmse_away_from_wall"] = {
        "value": float(np.sqrt(np.mean(xy[away] ** 2))) if away.any()
        else math.nan, "unit": "m"}
    out["tracking_rmse"] = {
        "value": float(np.sqrt(np.mean(xy[flying] ** 2))) if flying.any()
        else math.nan, "unit": "m"}
    out["repulsion_active_fraction"] = {
        "value": float(np.mean(~away[flying])) if flying.any() else 0.0,
        "unit": ""}
    # Wall-distance estimate within d_s.
    est = np.asarray(log["obstacle/distance_estimate"])
    valid = np.asarray(log["obstacle/valid"]) > 0.5
    near = valid & (d_true <= config.avoidance.repulsion.safe_distance)
    out["distance_estimate_error"] = {
        "value": float(np.sqrt(np.mean((est[near] - d_true[near]) ** 2)))
        if near.any() else math.nan, "unit": "m", "target": 0.3}
    out["distance_estimate_max_error"] = {
        "value": float(np.max(np.abs(est[near] - d_true[near])))
        if near.any() else math.nan, "unit": "m"}
    out["distance_valid_fraction"] = {
        "value": float(np.mean(valid)) if valid.size else 0.0, "unit": ""}
    return out


def localization_metrics(config: CollisionFreeConfig, log: dict) -> dict:
    out = {}
    t = np.asarray(log["truth/t"])
    p = np.asarray(log["truth/position"])
    if "slam/t" in log and len(log["slam/t"]):
        ts = np.asarray(log["slam/t"])
        ps = np.asarray(log["slam/position"])
        truth_s = interp_rows(t, p, ts)
        ok = np.all(np.isfinite(ps), axis=1)
        e = np.linalg.norm(ps[ok] - truth_s[ok], axis=1)
        out["localization_rmse"] = {
            "value": float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan,
            "unit": "m", "target": 0.10}
        out["localization_max_error"] = {
            "value": float(np.max(e)) if e.size else math.nan, "unit": "m"}
        tracking = np.asarray(log["slam/tracking"]) > 0.5
        dt = np.diff(ts, append=ts[-1]) if ts.size else ts
        first = ts[np.argmax(tracking)] if tracking.any() else math.inf
        out["slam_initialised_at"] = {"value": float(first), "unit": "s"}
        out["tracking_lost_time"] = {
            "value": float(np.sum(dt[~tracking & (ts > first)])),
            "unit": "s", "note": "after the first map"}
        lam_true = true_map_scale(config, log)
        lam = np.asarray(log["slam/scale"])
        map_id = np.round(interp_rows(log["vision/t"], log["vision/map_id"],
                                      ts)) if "vision/t" in log else None
        rel, refused = [], 0
        plausible = np.array([config.slam.ekf.plausible_scale(float(x))
                              for x in lam], bool)
        if map_id is not None:
            for k, lt in lam_true.items():
                sel = (map_id == k) & np.isfinite(lam)
                refused += int(np.count_nonzero(sel & ~plausible))
                rel.extend(np.abs(lam[sel & plausible] / lt - 1.0))
        out["scale_error"] = {
            "value": float(np.sqrt(np.mean(np.square(rel)))) if rel
            else math.nan, "unit": "",
            "note": "RMS of |lambda_est / lambda_true - 1| once known, "
                    "over the scales the visual EKF accepts (scale_range)"}
        out["scale_refused_samples"] = {
            "value": refused, "unit": "",
            "note": "samples whose estimated scale the visual EKF refused "
                    "(outside scale_range: the map not used)"}
        out["maps"] = {"value": len(lam_true), "unit": ""}
    for name in ("visual_ekf",) + estimator_names():
        if f"{name}/t" in log and len(log[f"{name}/t"]):
            out[f"{name}_position_rmse"] = {
                "value": position_rmse(log, name), "unit": "m"}
    return out


def position_rmse(log: dict, group: str) -> float:
    """RMS of |``<group>/position`` - truth| where the estimate is valid."""
    te = np.asarray(log[f"{group}/t"])
    pe = np.asarray(log[f"{group}/position"])
    truth = interp_rows(log["truth/t"], log["truth/position"], te)
    ok = np.all(np.isfinite(pe), axis=1)
    if f"{group}/valid" in log:
        ok &= np.asarray(log[f"{group}/valid"]) > 0.5
    e = np.linalg.norm(pe[ok] - truth[ok], axis=1)
    return float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan


def true_map_scale(config, log) -> dict:
    """Metres per map unit of each SLAM map (map_id -> lambda), from the
    logged camera positions in the map (``vision/p_MC``) and the true camera
    positions: the median of |dp_W| / |dp_M| over tracked pairs 1 s apart
    that moved more than 0.2 m."""
    from uavlab.systems.sensors.cameras import FORWARD_CAMERA

    if "vision/t" not in log or len(log["vision/t"]) < 2:
        return {}
    tv = np.asarray(log["vision/t"])
    frame_t = np.asarray(log["vision/frame_time"])
    p_M = np.asarray(log["vision/p_MC"])
    ids = np.asarray(log["vision/map_id"]).round().astype(int)
    ok = np.asarray(log["vision/tracking"]) > 0.5
    t = np.asarray(log["truth/t"])
    p = interp_rows(t, log["truth/position"], frame_t)
    rpy = interp_rows(t, log["truth/rpy"], frame_t)
    p_BC = np.asarray(FORWARD_CAMERA.p_BC)
    cy, sy = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    cp, sp = np.cos(rpy[:, 1]), np.sin(rpy[:, 1])
    # first column of R = Rz Ry Rx times p_BC (p_BC is along body x only)
    p_WC = p + p_BC[0] * np.column_stack([cy * cp, sy * cp, -sp])
    step = max(1, int(round(1.0 * config.slam.rate)))
    out = {}
    for k in np.unique(ids[ok]):
        if k < 1:
            continue
        ratios = []
        idx = np.nonzero(ok & (ids == k))[0]
        for i in idx:
            j = i + step
            if j >= len(tv) or not ok[j] or ids[j] != k:
                continue
            dw = np.linalg.norm(p_WC[j] - p_WC[i])
            dm = np.linalg.norm(p_M[j] - p_M[i])
            if dw > 0.2 and dm > 1e-9:
                ratios.append(dw / dm)
        if ratios:
            out[int(k)] = float(np.median(ratios))
    return out
