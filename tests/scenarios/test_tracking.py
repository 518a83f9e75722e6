"""`tracking` smoke runs: both shapes, metrics from the log, determinism."""

import numpy as np
import pytest

from uavlab.runner import load_log, run_scenario


@pytest.mark.parametrize("shape", ["circle", "lemniscate"])
def test_tracks_the_shape(tmp_path, shape):
    r = run_scenario("tracking", overrides=[f"reference.shape={shape}"],
                     duration=20.0, out=tmp_path, quiet=True, replay=False)
    assert r.diverged is None
    log = load_log(tmp_path)
    for key in ("truth/t", "truth/position", "truth/rpy", "truth/velocity",
                "reference/t", "reference/position"):
        assert key in log, key
    assert log["truth/position"].shape == (len(log["truth/t"]), 3)
    assert r.metrics["tracking_rmse"]["value"] < 0.1
    assert r.metrics["tracking_max_error"]["value"] < 0.2
    # The drone really flew the shape: its XY extent matches the reference.
    span = np.ptp(log["truth/position"][:, :2], axis=0)
    ref_span = np.ptp(log["reference/position"][:, :2], axis=0)
    np.testing.assert_allclose(span, ref_span, atol=0.1)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir())


def test_replay_written_and_same_log_twice(tmp_path):
    a = run_scenario("tracking", duration=3.0, out=tmp_path / "a",
                     quiet=True, plots=False)
    b = run_scenario("tracking", duration=3.0, out=tmp_path / "b",
                     quiet=True, plots=False, replay=False)
    html = (tmp_path / "a" / "replay.html").read_text()
    assert len(html) > 10000 and "<html" in html.lower()
    for k in a.log:
        np.testing.assert_array_equal(a.log[k], b.log[k])


def test_unstable_autopilot_is_stopped_saying_when_and_which(tmp_path):
    # An attitude loop far too fast for the 200 Hz RK4 physics step blows up.
    r = run_scenario("tracking", overrides=["ardrone.attitude_frequency=1000"],
                     duration=20.0, out=tmp_path, quiet=True, replay=False)
    assert r.diverged is not None
    assert "first at t = " in r.diverged and "roll" in r.diverged
    assert (tmp_path / "diverged.txt").is_file()
    assert r.log["truth/t"][-1] < 2.0  # stopped early, not run to the end
