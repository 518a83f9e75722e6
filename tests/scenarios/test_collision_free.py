"""collision-free: the YAML defaults, bad input, and short runs."""

import math

import numpy as np
import pytest

import scenarios.collision_free as dut
from uavlab.config import ConfigError, load_config
from uavlab.runner import default_config_path, run_scenario


def test_yaml_defaults_equal_the_dataclass():
    path = default_config_path(dut.SCENARIO)
    assert load_config(dut.CollisionFreeConfig, path) == (
        dut.CollisionFreeConfig())


def test_bad_values_name_the_field():
    with pytest.raises(ConfigError, match="world.wall_distance"):
        load_config(dut.CollisionFreeConfig, None, ["world.wall_distance=-1"])
    with pytest.raises(ConfigError, match="localization"):
        load_config(dut.CollisionFreeConfig, None, ["localization=gps"])
    with pytest.raises(ConfigError, match="slam.enabled"):
        load_config(dut.CollisionFreeConfig, None,
                    ["localization=slam", "slam.enabled=false"])


def _truth_overrides(*extra):
    return ["localization=truth", "avoidance.source=truth",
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
