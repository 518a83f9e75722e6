"""collision-free: the YAML defaults, bad input, and short runs."""

import math

import numpy as np
import pytest

import uavlab.scenarios.collision_free as dut
from uavlab.config import ConfigError, load_config
from uavlab.runner import default_config_path, run_scenario
from uavlab.scenarios.collision_free.config import world_of


def test_yaml_defaults_equal_the_dataclass():
    path = default_config_path(dut.SCENARIO)
    assert load_config(dut.CollisionFreeConfig, path) == (
        dut.CollisionFreeConfig())


def test_bad_values_name_the_field():
    with pytest.raises(ConfigError, match="world.wall_distance"):
        load_config(dut.CollisionFreeConfig, None, ["world.wall_distance=-1"])
    with pytest.raises(ConfigError, match="estimator"):
        load_config(dut.CollisionFreeConfig, None, ["estimator=gps"])
    with pytest.raises(ConfigError, match="slam.enabled"):
        load_config(dut.CollisionFreeConfig, None,
                    ["estimator=slam", "slam.enabled=false"])


def _truth_overrides(*extra):
    return ["estimator=truth", "avoidance.source=truth",
            "slam.enabled=false", "camera.render=false", *extra]


def test_repulsion_keeps_the_drone_off_a_close_wall(tmp_path):
    """Truth path, wall 1.8 m from the centre (the lemniscate reaches 1.5
    m): without the field the drone comes within 0.3 m; with it, it stays
    well clear and tracks the far lobe."""
    runs = {}
    for enabled in (True, False):
        config = load_config(dut.CollisionFreeConfig, None, _truth_overrides(
            "world.wall_distance=1.8", "duration=14",
            f"avoidance.repulsion.enabled={str(enabled).lower()}"))
        runs[enabled] = run_scenario(dut.SCENARIO, config=config,
                                     out=tmp_path / str(enabled), plots=False,
                                     replay=False, quiet=True)
    on, off = runs[True].metrics, runs[False].metrics
    assert off["min_true_distance"]["value"] < 0.35
    assert on["min_true_distance"]["value"] > 0.45
    assert on["collision"]["value"] == 0
    assert on["repulsion_active_fraction"]["value"] > 0.2
    log = runs[True].log
    assert {"truth/t", "truth/position", "obstacle/distance_true",
            "obstacle/distance_estimate", "command/theta_d"} <= set(log)
    assert np.min(log["avoidance/repulsive_force"]) < -0.1


def test_slam_loop_short_run(tmp_path):
    """Rendering + SLAM + EKF + (4.22) in the loop for 7 s: the map
    initialises, the fused estimate and the wall distance are accurate, the
    saved frames exist (the full 45 s run is `uavlab run collision-free`)."""
    config = load_config(dut.CollisionFreeConfig, None,
                         ["duration=7", "frames=[5.0]"])
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=False,
                     replay=False, quiet=True)
    assert r.diverged is None
    m = r.metrics
    assert m["slam_initialised_at"]["value"] < 5.5
    assert m["localization_rmse"]["value"] < 0.15
    assert m["collision"]["value"] == 0
    assert m["distance_valid_fraction"]["value"] > 0.2
    assert m["distance_estimate_error"]["value"] < 0.3
    assert math.isfinite(m["scale_error"]["value"])
    log = r.log
    assert log["map/points"].shape[1] == 3 and len(log["map/points"]) > 50
    # The map's points lie on the wall face (y = 2.5 m): a thin layer, at
    # the right depth to the few per cent of scale error of a 5 s old map.
    y = log["map/points"][:, 1]
    assert abs(np.median(y) - 2.5) < 0.2
    assert np.subtract(*np.percentile(y, [75, 25])) < 0.15
    assert {"slam/t", "slam/position", "slam/tracking", "obstacle/t",
            "obstacle/distance_estimate", "obstacle/distance_true"} <= set(log)
    assert (tmp_path / "frames" / "frame_005.00.png").exists()
    # The replay shows the drone, the wall, the map points and the path.
    from uavlab.replay import Replay

    rep = Replay()
    dut.replay(config, log, rep)
    for path in ("drone", "world/front_wall", "sparse_map", "flown",
                 "estimate", "reference"):
        assert rep.meshcat.HasPath(f"/drake/{path}"), path


def test_cluttered_layout_config():
    """layout=cluttered picks the 3-D pair and seeds its obstacles from the
    run seed (stream 11); by the wall the thesis's frontal pair and fixed
    yaw, in the cluttered world the travel heading (yaw.mode=auto)."""
    wall = load_config(dut.CollisionFreeConfig, None, [])
    assert wall.avoidance_mode == "frontal" and wall.yaw_mode == "fixed"
    assert not wall.governed
    assert world_of(wall).clutter == ()
    c0 = load_config(dut.CollisionFreeConfig, None, ["world.layout=cluttered"])
    assert c0.avoidance_mode == "3d" and c0.yaw_mode == "travel"
    assert not c0.governed
    c1 = load_config(dut.CollisionFreeConfig, None,
                     ["world.layout=cluttered", "seed=1"])
    w0, w1 = world_of(c0), world_of(c1)
    assert len(w0.clutter) == 10 and w0.clutter != w1.clutter
    assert w0.clutter == world_of(c0).clutter  # same seed, same room
    frontal = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "avoidance.mode=frontal"])
    assert frontal.avoidance_mode == "frontal"
    with pytest.raises(ConfigError, match="world.layout"):
        load_config(dut.CollisionFreeConfig, None, ["world.layout=forest"])


def test_cluttered_short_run(tmp_path):
    """The cluttered room with the 3-D distance and repulsion wired in, 3 s
    (truth feedback; the SLAM still runs for the map): clearance metrics,
    the 3-D logs, the top view / clearance plots and the obstacles in the
    replay. The seeds' full SLAM runs: ``python bench/cluttered.py``."""
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "estimator=truth", "duration=3",
        "frames=[]"])
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=True,
                     replay=False, quiet=True)
    assert r.diverged is None
    m = r.metrics
    for key in ("min_clearance", "collisions", "reference_given_up_time",
                "tracking_rmse_away_from_obstacles", "obstacles"):
        assert key in m, key
    assert m["collisions"]["value"] == 0 and m["obstacles"]["value"] == 10
    assert m["min_clearance"]["value"] > 0.3  # the start is kept clear
    log = r.log
    assert log["obstacle/direction"].shape == (len(log["obstacle/t"]), 3)
    assert log["avoidance/repulsive_vector"].shape[1] == 3
    # defaults: the travel heading, the free space and the nominal pace
    # (the governor: test_cluttered_travel_heading_and_governor)
    assert "heading/psi_d" in log and "governor/pace" not in log
    assert "free_space/free_fraction" in log
    plots = {p.name for p in (tmp_path / "plots").iterdir()}
    assert {"clutter_top.png", "clearance.png"} <= plots
    from uavlab.replay import Replay

    rep = Replay()
    dut.replay(config, log, rep)
    world = world_of(config)
    names = [n for n, _, _ in world.boxes() if n.startswith("clutter")]
    assert len(names) == 10
    for name in names:
        assert rep.meshcat.HasPath(f"/drake/world/{name}"), name


def test_cluttered_truth_map_passes_the_first_obstacles(tmp_path):
    """Seed 0's cluttered room on a perfect map and true feedback (no
    renders), 16 s, with the default fixed yaw and nominal pace: the 3-D distance
    and repulsion take the drone past the first obstacles on the path (a
    hanging box, a crate) without touching them. The SLAM-map runs of every
    seed: ``python bench/cluttered.py``."""
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "yaw.mode=fixed", "governor.mode=nominal",
        *_truth_overrides("duration=16")])
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=False,
                     replay=False, quiet=True)
    assert r.diverged is None
    m = r.metrics
    assert m["collisions"]["value"] == 0
    assert m["min_clearance"]["value"] > 0.0
    assert m["repulsion_active_fraction"]["value"] > 0.05
    # the braking-distance filter (on by default) held the approach
    binding = np.asarray(r.log["approach/binding"])
    assert (binding == 1).mean() > 0.01 and set(binding) <= {0.0, 1.0}
    assert np.nanmin(r.log["approach/distance"]) > 0.265  # outside the hull


def test_cluttered_approach_limit_can_be_left_out():
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "estimator=truth", "frames=[]",
        "avoidance.approach_limit.enabled=false"])
    names = {s.get_name() for s in dut.build(config, None)
             .diagram.GetSystems()}
    assert "approach_limit" not in names and "collision_avoidance_3d" in names
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "estimator=truth", "frames=[]"])
    names = {s.get_name() for s in dut.build(config, None)
             .diagram.GetSystems()}
    assert "approach_limit" in names


def test_cluttered_travel_heading_and_governor(tmp_path):
    """yaw.mode=auto and governor.mode=auto in the cluttered world: the
    camera turns toward the direction of travel, the yaw follows its
    reference, and the governed reference is slowed while the camera lags
    the path (perfect map, true feedback, 12 s)."""
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "yaw.mode=auto", "governor.mode=auto",
        *_truth_overrides("duration=12")])
    assert config.yaw_mode == "travel" and config.governed
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=False,
                     replay=False, quiet=True)
    assert r.diverged is None
    m, log = r.metrics, r.log
    assert m["reference_slowed_time"]["value"] > 0.0
    assert 0.0 < m["reference_delay"]["value"] < 12.0
    yaw = np.interp(log["heading/t"], log["truth/t"], log["truth/rpy"][:, 2])
    err = np.remainder(yaw - log["heading/psi_d"] + np.pi, 2 * np.pi) - np.pi
    assert np.percentile(np.abs(err), 95) < 0.1
    assert np.ptp(np.unwrap(log["heading/psi_d"])) > 1.0  # it turned
    pace = np.asarray(log["governor/pace"])
    assert np.all((pace >= 0.0) & (pace <= 1.0)) and pace.min() < 0.9


def test_cluttered_map_memory_is_wired(tmp_path):
    """avoidance.memory=true puts `SparseMapMemory` between the visual
    EKF's world-frame map and the 3-D distance; a 2 s run completes (the
    memory's behaviour across resets: tests/systems/vision)."""
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "estimator=truth", "duration=2",
        "frames=[]", "avoidance.memory=true"])
    built = dut.build(config, None)
    names = {s.get_name() for s in built.diagram.GetSystems()}
    assert "map_memory" in names
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=False,
                     replay=False, quiet=True)
    assert r.diverged is None and r.metrics["collisions"]["value"] == 0


def test_cluttered_free_space_is_wired(tmp_path):
    """avoidance.free_space.enabled: `FreeSpaceMap` carves the SLAM's
    lines of sight and the braking filter brakes before the unknown space;
    a 7 s run (the SLAM's map from ~3.5 s): carved voxels, almost none of
    them inside an obstacle, and the unknown space binding (the seeds'
    runs: ``python bench/cluttered.py``)."""
    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "estimator=truth", "duration=7",
        "frames=[]", "yaw.mode=travel", "avoidance.free_space.enabled=true"])
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=True,
                     replay=False, quiet=True)
    assert r.diverged is None
    log, m = r.log, r.metrics
    assert len(log["free_space/voxels"]) > 100
    assert m["free_space_false_free"]["value"] < 0.02
    assert np.any(np.asarray(log["approach/binding"]) == 3)
    assert np.asarray(log["free_space/unknown_near"]).max() > 0
    assert {"flown_command/theta_d", "free_space/free_fraction"} <= set(log)
    assert (tmp_path / "plots" / "clutter_top.png").exists()
    # the local planner (on by default with the free space): its log, a
    # status code per sample, the flown reference on the lemniscate while
    # it is not on a detour; the route metrics
    n = len(log["planner/t"])
    assert log["planner/path"].shape == (n, 37)
    assert log["planner/look_target"].shape == (n, 4)
    status = np.asarray(log["planner/status"])
    assert set(np.unique(status)) <= {0.0, 1.0, 2.0, 3.0}
    # (on the wall clock: the route clock's tau within max_lead of t)
    nominal = (status == 0) & (np.asarray(log["planner/t"]) <= np.asarray(
        log["planner/route_time"]) + config.avoidance.planner.max_lead)
    ref = np.asarray(log["reference/position"])
    assert np.allclose(np.asarray(log["planner/position"])[nominal],
                       ref[nominal])
    assert 0.0 <= m["route_progress"]["value"] <= 1.0
    assert "detour_time" in m


def test_cluttered_weave_flies_across_the_path_heading_on_it(tmp_path):
    """weave.amplitude=0.12: the flown reference weaves across the
    lemniscate by up to 0.12 m and the drone follows it, while the travel
    heading follows the lemniscate itself (not the weave's swings); with
    the governed pace the config is refused, naming the field (true
    feedback, the repulsion and the approach limit off so that only the
    weave moves the drone off the path, 10 s)."""
    from uavlab.systems.references import make_reference

    config = load_config(dut.CollisionFreeConfig, None, [
        "world.layout=cluttered", "yaw.mode=travel", "weave.amplitude=0.12",
        "avoidance.repulsion_3d.enabled=false",
        "avoidance.approach_limit.enabled=false",
        *_truth_overrides("duration=10")])
    r = run_scenario(dut.SCENARIO, config=config, out=tmp_path, plots=False,
                     replay=False, quiet=True)
    assert r.diverged is None
    log = r.log
    t = np.asarray(log["reference/t"])
    lem = make_reference(config.reference)
    nominal = np.array([lem.evaluate(tk)[0] for tk in t])
    off = np.linalg.norm(log["reference/position"] - nominal, axis=1)
    assert 0.1 < off.max() <= 0.12 + 1e-9
    err = np.linalg.norm(log["truth/position"] - log["reference/position"],
                         axis=1)[t > 4.0]
    assert np.sqrt(np.mean(err ** 2)) < 0.15
    # the heading turns smoothly after the lemniscate: its rate stays
    # under the 0.4 rad/s limit although the weave swings the velocity
    assert np.max(np.abs(log["heading/psidot_d"])) <= 0.4 + 1e-9
    with pytest.raises(ConfigError, match="'weave.amplitude'"):
        load_config(dut.CollisionFreeConfig, None, [
            "world.layout=cluttered", "weave.amplitude=0.1",
            "governor.mode=governed", *_truth_overrides()])


def test_planner_wired_only_with_free_space_on_the_slam_map():
    from uavlab.blocks.wiring import CompositionError
    from uavlab.diagrams.collision_free import planned
    from uavlab.systems.planning.local_planner import LocalPlannerParams

    on = dict(planner=LocalPlannerParams(), governed=False, weaving=False,
              avoidance_mode="3d", map_source="map", approach_limit=True,
              free_space=True)
    assert planned(**on)
    assert not planned(**{**on, "planner": None})
    assert not planned(**{**on, "free_space": False})
    assert not planned(**{**on, "map_source": "truth"})
    assert not planned(**{**on, "avoidance_mode": "frontal"})
    with pytest.raises(CompositionError, match="nominal pace"):
        planned(**{**on, "governed": True})
    with pytest.raises(CompositionError, match="no weave"):
        planned(**{**on, "weaving": True})
