"""`payload-transport` smoke runs: logs, swing targets, baseline and 3D
comparisons, config errors."""

import numpy as np
import pytest

from uavlab.config import ConfigError, load_config
from uavlab.runner import load_log, run_scenario
from uavlab.scenarios.payload_transport import PayloadTransportConfig

# The first corner: 6 s hold, 2 s transfer, then the hold at the corner.
SHORT = 15.0


def _run(tmp_path, name, overrides, duration=SHORT, **kw):
    kw.setdefault("replay", False)
    kw.setdefault("plots", False)
    r = run_scenario("payload-transport", overrides=overrides,
                     duration=duration, out=tmp_path / name, quiet=True, **kw)
    assert r.diverged is None
    return r


@pytest.fixture(scope="module")
def ida_run(tmp_path_factory):
    """The default 15 s run (IDA-PBC) with plots and replay, run once."""
    return _run(tmp_path_factory.mktemp("payload"), "ida", [], plots=True,
                replay=True)


def test_ida_pbc_carries_the_load_swing_free(ida_run):
    r = ida_run
    log = load_log(r.out_dir)
    for key in ("truth/t", "truth/position", "truth/rpy", "payload/t",
                "payload/swing", "reference/t", "reference/position"):
        assert key in log, key
    assert log["payload/swing"].shape == (len(log["payload/t"]), 2)
    m = r.metrics
    assert m["max_swing_transfer"]["value"] < 15.0
    assert m["max_swing_hold"]["value"] < 10.0
    assert m["max_corner_error"]["value"] < 0.1
    # The load really swung while the drone really moved 2 m.
    assert m["max_swing_transfer"]["value"] > 2.0
    assert np.ptp(log["truth/position"][:, 0]) > 1.9
    plots = sorted(p.name for p in (r.out_dir / "plots").iterdir())
    assert "fig6_8_swing.png" in plots and "swing_comparison.png" in plots
    assert len(plots) == 7
    assert (r.out_dir / "replay.html").stat().st_size > 10000


def test_baseline_swings_clearly_more_on_the_same_path(tmp_path, ida_run):
    ida = ida_run
    base = _run(tmp_path, "base", ["controller=baseline"])
    a = ida.metrics["max_swing"]["value"]
    b = base.metrics["max_swing"]["value"]
    assert b > 1.5 * a
    np.testing.assert_array_equal(ida.log["reference/position"],
                                  base.log["reference/position"])


@pytest.mark.parametrize("overrides", [
    ["payload.mass=0.1", "square.size=3.0"],
    ["payload.mass=0.02", "square.height=1.5", "square.size=1.0"],
])
def test_targets_on_other_sizes_heights_and_masses(tmp_path, overrides):
    r = _run(tmp_path, "other", overrides)
    assert r.metrics["max_swing_transfer"]["value"] < 15.0
    assert r.metrics["max_swing_hold"]["value"] < 10.0
    assert r.metrics["max_corner_error"]["value"] < 0.1


def test_coupled_3d_controller_beats_plane_at_a_time_on_the_diagonal(
        tmp_path):
    ida = _run(tmp_path, "ida", ["square.diagonal=true"])
    c3d = _run(tmp_path, "c3d", ["square.diagonal=true",
                                 "controller=swing_free_3d"])
    # The diagonal really moved both planes.
    d = np.ptp(ida.log["truth/position"][:, :2], axis=0)
    assert np.all(d > 1.3)
    assert (c3d.metrics["max_swing_transfer"]["value"]
            < ida.metrics["max_swing_transfer"]["value"])
    assert c3d.metrics["max_corner_error"]["value"] < 0.1


@pytest.mark.parametrize("key,value,field", [
    ("payload.mass", "0", "payload.mass"),
    ("payload.rod_length", "-0.2", "payload.rod_length"),
    ("estimator", "gps", "estimator"),
    ("controller", "lqr", "controller"),
])
def test_bad_config_names_the_field(key, value, field):
    with pytest.raises(ConfigError) as e:
        load_config(PayloadTransportConfig, overrides=[f"{key}={value}"])
    assert e.value.field == field


def test_replay_draws_the_rod_from_drone_to_load():
    from pydrake.math import RollPitchYaw

    from uavlab.scenarios.payload_transport import rod_poses

    drone = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 0.8]])
    d = np.array([[0.0, 0.0, -0.4], [0.1, -0.2, -0.3]])
    load = drone + d
    mid, rpy = rod_poses(drone, load)
    np.testing.assert_allclose(mid, drone + 0.5 * d)
    for k in range(2):
        axis = RollPitchYaw(rpy[k]).ToRotationMatrix().matrix()[:, 2]
        np.testing.assert_allclose(axis, -d[k] / np.linalg.norm(d[k]),
                                   atol=1e-12)


def test_replay_has_the_drone_rod_and_payload(tmp_path):
    from uavlab.scenarios.payload_transport import replay
    from uavlab.replay import Replay

    r = _run(tmp_path, "rep", [], duration=2.0)
    rep = Replay()
    replay(r.config, r.log, rep)
    for path in ("drone", "rod", "payload", "reference", "payload_path"):
        assert rep.meshcat.HasPath(path), path


def test_slam_feedback_is_wired(tmp_path):
    """estimator=slam: the controller reads the visual EKF's estimate
    (short form: the chain runs and the estimate follows the truth)."""
    r = _run(tmp_path, "slam", ["estimator=slam"], duration=2.0)
    log = r.log
    assert "estimate/position" in log
    err = log["estimate/position"] - log["truth/position"]
    assert np.all(np.isfinite(err))
    assert np.max(np.abs(err)) < 0.3
    assert np.max(np.abs(err)) > 0.0  # an estimate, not the truth


def test_slam_feedback_keeps_the_swing_bounded(tmp_path):
    """estimator=slam as the thesis flew it (ch. 6.3-6.4): two transfers
    on visual-inertial feedback (shortened holds; ~7 s of wall time) keep
    the thesis's swing bounds. The EKF's strapdown prediction follows the
    drone's swing-frequency motion: a constant-velocity model saw ~20 % of
    the vertical speed (0.12 m/s RMS error) and the swing grew to 18 deg in
    transfer, 12 deg holding on this run."""
    r = _run(tmp_path, "slam", ["estimator=slam", "square.dwell_time=3.0",
                                "transfer_margin=1.0"], duration=13.0)
    log, m = r.log, r.metrics
    # the SLAM initialised and fed the controller for the second transfer
    valid = log["slam/visual_valid"] > 0.5
    assert valid.any() and log["slam/t"][np.argmax(valid)] < 8.0
    assert m["transfer_2_max_swing"]["value"] is not None
    assert m["max_swing_transfer"]["value"] < 15.0
    assert m["max_swing_hold"]["value"] < 10.0
    assert np.ptp(log["truth/position"][:, 0]) > 1.9
    # what the controller was told: velocities at the swing's frequency
    v_err = log["estimate/velocity"] - log["truth/velocity"]
    rms = np.sqrt(np.mean(v_err ** 2, axis=0))
    assert np.all(rms < 0.06), rms


def test_flexible_cable_short_run(tmp_path):
    """A 3-link cable through the first transfer and hold: the first link's
    swing is logged and reported beside the load's, the chain is logged and
    drawn link by link in the replay."""
    r = _run(tmp_path, "flex", ["payload.cable=flexible", "payload.links=3",
                                "compare_controllers=false"],
             duration=12.0, plots=True)
    m = r.metrics
    for key in ("first_link_max_swing", "first_link_max_swing_transfer",
                "first_link_max_swing_hold"):
        assert np.isfinite(m[key]["value"]), key
    assert m["max_swing_transfer"]["value"] < 15.0
    assert m["first_link_max_swing_transfer"]["value"] > 1.0
    log = r.log
    assert log["cable/points"].shape == (len(log["cable/t"]), 12)
    # the chain's last point is the load
    np.testing.assert_allclose(log["cable/points"][:, -3:],
                               log["payload_position/position"], atol=1e-9)
    assert (tmp_path / "flex" / "plots" / "fig6_8_swing.png").exists()
    from uavlab.replay import Replay
    from uavlab.scenarios import payload_transport as dut

    rep = Replay()
    dut.replay(load_config(PayloadTransportConfig, None, [
        "payload.cable=flexible", "payload.links=3"]), log, rep)
    for k in range(3):
        assert rep.meshcat.HasPath(f"/drake/cable/link{k}")
    assert not rep.meshcat.HasPath("/drake/rod")
