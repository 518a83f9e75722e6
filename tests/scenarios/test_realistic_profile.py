"""Every scenario with sensors runs a few seconds on the realistic profile.

takeoff-hover-land flies on its true state (no sensors), so it has no
``sensors.profile`` key.
"""

import math

import pytest

from uavlab.config import load_config
from uavlab.runner import discover
from uavlab.runner import run_scenario

SCENARIOS = discover()

WITH_SENSORS = ("collision-free", "face-follower", "formation", "gps-fusion",
                "haptic-teleop", "payload-transport", "tracking")


@pytest.mark.parametrize("name", WITH_SENSORS)
def test_realistic_profile_runs(name, tmp_path):
    scenario = SCENARIOS[name]
    assert scenario.config_type().sensors.profile == "thesis"
    config = load_config(scenario.config_type, None,
                         ["sensors.profile=realistic", "duration=2"])
    assert config.sensors.profile == "realistic"
    result = run_scenario(scenario, config=config,
                          out=tmp_path / name, plots=False, replay=False,
                          quiet=True)
    assert result.diverged is None
    assert result.status == "complete"
    assert result.log["truth/t"][-1] <= 2.0 + 1e-9
    assert math.isfinite(float(result.log["truth/position"][-1][0]))


def test_gps_fusion_realistic_logs_glitches(tmp_path):
    config = load_config(SCENARIOS["gps-fusion"].config_type, None,
                         ["sensors.profile=realistic", "seed=707",
                          "duration=3"])
    result = run_scenario("gps-fusion", config=config,
                          out=tmp_path, plots=False, replay=False,
                          quiet=True)
    assert "gps/glitch_count" in result.log
    m = result.metrics
    assert m["gps_glitches_injected"]["value"] == \
        result.log["gps/glitch_count"][-1]
