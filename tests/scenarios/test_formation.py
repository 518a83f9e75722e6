"""Short runs of the formation scenario (issue 15 item 1, thesis 7.4)."""

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

import uavlab.scenarios.formation as dut
from uavlab.config import ConfigError, load_config
from uavlab.runner import run_scenario

YAML = "uavlab/scenarios/configs/formation.yaml"


def test_short_run_keeps_the_chain(tmp_path):
    """3 s, two followers in a chain: both track their leader's face on
    every pass, the vision error is within the thesis's and no two drones
    come near 0.6 m."""
    result = run_scenario(dut.SCENARIO, config_path=YAML,
                          overrides=["duration=3"], out=tmp_path,
                          replay=False, quiet=True)
    assert result.diverged is None
    log = result.log
    for key in ("truth/position", "follower1_truth/position",
                "follower2_truth/position", "reference/position",
                "follower1_vision/relative_position",
                "follower2_vision/relative_position_true",
                "follower1_vision/face_valid", "follower2_command/theta_d",
                "separations/estimated_01", "separations/estimated_12",
                "follower1_feedforward/face_velocity"):
        assert key in log, key
    m = json.loads((tmp_path / "metrics.json").read_text())
    for name in ("follower1", "follower2"):
        assert m[f"{name}_lost_frames"]["value"] == 0
        for axis in "xyz":
            assert m[f"{name}_vision_rmse_{axis}"]["value"] < \
                dut.THESIS_RMSE[axis]
            assert m[f"{name}_offset_rmse_{axis}"]["value"] < \
                dut.THESIS_RMSE[axis]
    assert m["min_separation"]["value"] > dut.MIN_SEPARATION
    assert abs(m["min_estimated_separation"]["value"] - 1.95) < 0.2
    for name in ("formation_top_view", "formation_relative_position",
                 "formation_separation"):
        assert (tmp_path / "plots" / f"{name}.png").exists(), name


def _port(system, port, context):
    return np.array(system.GetOutputPort(port).Eval(
        system.GetMyContextFromRoot(context)))


def test_follower_hovers_while_its_leader_is_out_of_view_and_reacquires():
    """The leader is held 4 m aside (out of the follower's view) from 1 s
    to 3 s, then put back: the follower's tracker drops the face, the follower hovers
    (level, bounded command, speed and altitude held) and reacquires."""
    config = load_config(dut.FormationConfig, None,
                         ["formation.followers=1", "formation.start_time=10"])
    built = dut.build(config)
    h = built.handles
    follower = h.followers[0]
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    leader_ctx = h.leader.GetMyContextFromRoot(ctx)
    x0 = np.array(leader_ctx.get_discrete_state_vector().value())
    sim.AdvanceTo(1.0)
    assert _port(follower.slot_system, "hovering", ctx)[0] == 0
    away = np.array(leader_ctx.get_discrete_state_vector().value())
    away[1] += 4.0
    leader_ctx.get_mutable_discrete_state_vector().SetFromVector(away)
    max_tilt = config.follower_gains.max_tilt
    hovering, speeds, heights = [], [], []
    z0 = h.initial_states[1][2]
    t = 1.0
    while t < 3.0 - 1e-9:
        # Pinned out of view (its PD would fly it back).
        leader_ctx.get_mutable_discrete_state_vector().SetFromVector(away)
        t += 0.05
        sim.AdvanceTo(t)
        u = _port(follower.repulsion, "command", ctx)
        assert np.all(np.abs(u[:2]) <= max_tilt + 1e-9), u
        assert abs(u[2]) < 0.3, u
        x = _port(follower.plant, "state", ctx)
        if _port(follower.slot_system, "hovering", ctx)[0] > 0.5:
            hovering.append(t)
            speeds.append(np.linalg.norm(x[6:8]))
            heights.append(x[2] - z0)
    # Lost after lost_trigger passes (3 at 6 Hz: 0.5 s), hovering since.
    assert hovering and hovering[0] < 1.0 + 1.0
    assert len(hovering) >= 0.9 * round((3.0 - hovering[0]) / 0.05)
    assert max(speeds) < 0.3 and speeds[-1] < 0.1
    assert max(np.abs(heights)) < 0.1
    # Back in front: the full-frame search finds the face again.
    leader_ctx.get_mutable_discrete_state_vector().SetFromVector(x0)
    found = None
    while t < 4.5 - 1e-9 and found is None:
        t += 0.05
        sim.AdvanceTo(t)
        if _port(follower.slot_system, "hovering", ctx)[0] < 0.5:
            found = t
    assert found is not None and found < 4.0


def test_v_slots_and_targets():
    f = dut.FormationParams(shape="v", followers=4)
    assert f.targets() == (0, 0, 1, 2)
    assert [s.lateral for s in f.slots()] == [0.8, -0.8, 0.8, -0.8]
    assert dut.FormationParams().targets() == (0, 1)
    states = dut.build(dut.FormationConfig(formation=dut.FormationParams(
        shape="v"))).handles.initial_states
    # Left of the leader (+y) for follower 1, right for follower 2.
    np.testing.assert_allclose(states[1][:3] - states[0][:3],
                               [-1.95, 0.8, 0.0], atol=1e-12)
    np.testing.assert_allclose(states[2][:3] - states[0][:3],
                               [-1.95, -0.8, 0.0], atol=1e-12)


def test_bad_config_names_the_field():
    with pytest.raises(ConfigError, match="formation.shape"):
        load_config(dut.FormationConfig, None, ["formation.shape=ring"])
    with pytest.raises(ConfigError, match="formation.followers"):
        load_config(dut.FormationConfig, None, ["formation.followers=0"])
    with pytest.raises(ConfigError, match="formation.lateral"):
        load_config(dut.FormationConfig, None, ["formation.lateral=3"])
    with pytest.raises(ConfigError, match="plate.face_diameter"):
        load_config(dut.FormationConfig, None, ["plate.face_diameter=0.2"])


def test_feedforward_is_bounded_and_the_camera_renders_the_roi(tmp_path):
    """The leader's velocity estimate is finite, within max_speed and
    vertical-free (vertical_gain 0); each follower's camera renders a
    window of the frame while tracking."""
    config = load_config(dut.FormationConfig, None, ["duration=2"])
    built = dut.build(config)
    sim = Simulator(built.diagram)
    sim.AdvanceTo(2.0)
    ctx = sim.get_context()
    for f in built.handles.followers:
        v = _port(f.face_velocity, "face_velocity", ctx)
        assert np.all(np.isfinite(v))
        assert np.linalg.norm(v) <= config.feedforward.max_speed + 1e-9
        assert v[2] == 0.0
        x0, y0, x1, y1 = _port(f.camera.system("camera"), "image_window",
                               ctx)
        assert 0 < (x1 - x0) * (y1 - y0) < 0.25 * 640 * 360
    none = dut.build(load_config(dut.FormationConfig, None, [
        "feedforward.gain=0", "feedforward.forward_gain=0"]))
    assert all(f.face_velocity is None for f in none.handles.followers)


def test_min_duration_and_randomness():
    c = dut.FormationConfig()
    assert dut.SCENARIO.phases_duration(c) == c.formation.period
    rect = load_config(dut.FormationConfig, None,
                       ["formation.path=rectangle"])
    assert dut.SCENARIO.phases_duration(rect) == pytest.approx(2 + 5 * 10)
    assert dut.SCENARIO.has_randomness(c) is True
