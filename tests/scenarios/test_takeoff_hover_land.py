"""`takeoff-hover-land`: reaches hover, lands gently, log groups present."""

import pytest

from uavlab.runner import run_scenario


@pytest.mark.parametrize("altitude", [1.5, 3.0])
def test_takeoff_hover_land(tmp_path, altitude):
    r = run_scenario("takeoff-hover-land",
                     overrides=[f"flight_modes.hover_altitude={altitude}"],
                     out=tmp_path, quiet=True, replay=False)
    assert r.diverged is None
    m = r.metrics
    assert m["hover_altitude_rmse"]["value"] < 0.05
    assert m["overshoot"]["value"] < 0.15
    assert m["touchdown_speed"]["value"] < 0.3
    assert m["landed_at_end"]["value"] == 1
    assert abs(m["final_altitude"]["value"]) < 1e-3
    for key in ("truth/t", "truth/position", "mode/mode", "setpoint/altitude"):
        assert key in r.log
