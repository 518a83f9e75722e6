"""haptic-teleop: the YAML defaults, the targets of 4.5.2, live mode."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

import uavlab.scenarios.haptic_teleop as dut
from uavlab.cli import main as cli_main
from uavlab.config import ConfigError, load_config
from uavlab.runner import default_config_path, load_log, run_scenario
from uavlab.scenario import Session


def test_yaml_defaults_equal_the_dataclass():
    path = default_config_path(dut.SCENARIO)
    assert load_config(dut.HapticTeleopConfig, path) == dut.HapticTeleopConfig()


def test_bad_values_name_the_field(capsys):
    with pytest.raises(ConfigError, match="obstacle.source"):
        load_config(dut.HapticTeleopConfig, None, ["obstacle.source=lidar"])
    with pytest.raises(ConfigError, match=r"pilot.intent\[0\].speed"):
        load_config(dut.HapticTeleopConfig, None, [
            "pilot.intent=[{start: 0, target: [1, 0, 1], speed: -1}]"])
    with pytest.raises(ConfigError, match="start"):
        load_config(dut.HapticTeleopConfig, None, ["start=[3.0, 0.0, 1.0]"])
    assert cli_main(["run", "haptic-teleop", "--set", "device.max_force=0"]) \
        == 2
    assert "device.max_force" in capsys.readouterr().err
    # YAML reads "true" as a boolean; the source still accepts it.
    config = load_config(dut.HapticTeleopConfig, None,
                         ["obstacle.source=true"])
    assert config.obstacle.source == "true"


def test_short_run_writes_every_output(tmp_path):
    result = run_scenario("haptic-teleop", duration=3.0, out=tmp_path,
                          quiet=True)
    assert result.diverged is None
    for name in ("config.yaml", "log.npz", "log.mat", "metrics.json",
                 "replay.html", "plots/fig4_9_position.png",
                 "plots/fig4_10_forces.png", "plots/fig4_11_commands.png"):
        assert (tmp_path / name).is_file(), name
    log = load_log(tmp_path)
    for key in ("truth/t", "truth/position", "haptic/t", "haptic/position",
                "haptic/force", "pilot/intent", "obstacle/t",
                "obstacle/distance_true", "obstacle/distance_estimate"):
        assert key in log, key
    assert log["haptic/position"].shape[1] == 3
    assert log["haptic/force"].shape == log["haptic/position"].shape


def _run(tmp_path, name, *overrides):
    config = load_config(dut.HapticTeleopConfig, None, list(overrides))
    return run_scenario(dut.SCENARIO, config=config, out=tmp_path / name,
                        plots=False, replay=False, quiet=True)


def _attempt_minima(result):
    m = result.metrics
    return [m[f"attempt{k + 1}_min_distance"]["value"]
            for k in range(m["attempts"]["value"])]


def test_feedback_prevents_the_crash_that_happens_without_it(tmp_path):
    with_fb = _run(tmp_path, "feedback")
    without = _run(tmp_path, "no_feedback", "feedback=false")
    hull = dut.HapticTeleopConfig().contact.hull_radius
    on, off = _attempt_minima(with_fb), _attempt_minima(without)
    assert len(on) == 4  # three slow attempts and the fast one
    assert min(on) > 0.2  # no attempt closer than 0.2 m
    assert with_fb.metrics["collisions"]["value"] == 0
    assert off[-1] < hull  # the fast attempt hits the wall...
    assert without.metrics["impact_speed"]["value"] > 1.0  # ...at speed
    # The fast attempt is the fastest approach and the closest one.
    speeds = [with_fb.metrics[f"attempt{k}_max_speed"]["value"]
              for k in range(1, 5)]
    assert speeds[-1] == max(speeds) and on[-1] == min(on)
    # The attempt windows start when the pilot went (the jittered starts
    # of `pilot_variability`, seen within two log periods), not when the
    # script says (up to ~0.3 s apart).
    from uavlab.blocks.seeding import seeded
    from uavlab.systems.operators.pilot import pilot_variability

    config = dut.HapticTeleopConfig()
    went = pilot_variability(seeded(config.pilot, config.seed)).starts
    aims = [i for i, seg in enumerate(config.pilot.intent)
            if seg.target[0] >= config.wall.face_x]
    windows = dut.attempt_windows(config, with_fb.log)
    assert len(windows) == len(aims) == 4
    for (start, _), i in zip(windows, aims):
        assert 0.0 <= start - went[i] <= 0.02 + 1e-9
    assert max(abs(start - config.pilot.intent[i].start)
               for (start, _), i in zip(windows, aims)) > 0.1
    assert [a for a, _ in dut.attempt_windows(config)] == [
        config.pilot.intent[i].start for i in aims]  # no log: the script
    assert dut.phases_duration(config) <= config.duration
    assert dut.is_random(config)
    assert not dut.is_random(load_config(dut.HapticTeleopConfig, None, [
        "pilot.reaction_delay_std=0", "pilot.intent_timing_std=0",
        "pilot.tremor_amplitude=0"]))
    # The force on the hand stays within the device's 8.9 N, though the
    # repulsive term asked for more.
    force = np.linalg.norm(with_fb.log["haptic/force"], axis=1)
    assert np.max(force) <= 8.9 + 1e-9
    assert with_fb.metrics["max_repulsive_force"]["value"] > 8.9
    assert np.max(np.linalg.norm(without.log["haptic/force"], axis=1)) < 8.9


def test_other_intents_and_walls_stay_clear(tmp_path):
    """A closer wall, a lateral offset, two fast attempts of another
    pilot who grips harder."""
    intent = ("[{start: 0, target: [0, 0.5, 1.2], speed: 0.5},"
              " {start: 1, target: [3.0, 0.5, 1.2], speed: 0.8},"
              " {start: 5, target: [0.2, 0.5, 1.2], speed: 0.6},"
              " {start: 7, target: [3.5, 0.5, 1.2], speed: 1.0},"
              " {start: 11, target: [0.2, 0.5, 1.2], speed: 0.6}]")
    result = _run(tmp_path, "other", "duration=14", "wall.face_x=2.0",
                  f"pilot.intent={intent}", "pilot.arm_stiffness=70")
    minima = _attempt_minima(result)
    assert len(minima) == 2
    assert min(minima) > 0.2
    assert np.max(np.linalg.norm(result.log["haptic/force"], axis=1)) \
        <= 8.9 + 1e-9
    lateral = result.log["truth/position"][-1, 1]
    assert lateral == pytest.approx(0.5, abs=0.15)  # the pilot's y goal


def test_live_mode_flies_from_browser_keys_without_a_browser():
    from pydrake.geometry import Meshcat

    from uavlab.systems.operators.control_panel import inputs_of
    from uavlab.systems.operators.meshcat_handle import FORCE_READOUT

    meshcat = Meshcat()  # a Meshcat of one's own: the live systems' panel
    config = load_config(dut.HapticTeleopConfig, None, ["wall.face_x=1.5"])
    built = dut.build(config, Session(live=True, meshcat=meshcat))
    simulator = Simulator(built.diagram)
    simulator.Initialize()
    for _ in range(4):  # four presses of W: the hand pushes 1.6 cm forward
        inputs_of(meshcat).Click("handle forward (W)")
    simulator.AdvanceTo(4.0)
    log = built.recorder.collect(simulator.get_context())
    x = log["truth/position"][:, 0]
    assert x.max() > 0.3  # flown forward, toward the wall
    assert x.max() < 1.5 - 0.2  # and held off it by the feedback
    assert np.min(log["haptic/position"][:, 0]) < 0.0  # handle pushed back
    assert meshcat.GetSliderValue(FORCE_READOUT) > 0.5  # shown as a value
    assert meshcat.HasPath("/feedback_force/shaft")  # and as an arrow
    assert "pilot/hand_point" in log


def _vision_check(result, hull):
    m = result.metrics
    assert m["distance_valid_fraction"]["value"] > 0.3
    assert m["distance_estimate_rmse"]["value"] < 0.3
    assert m["min_wall_distance"]["value"] > hull
    assert "map/points" in result.log and len(result.log["map/points"]) > 20


@pytest.fixture(scope="module")
def vision_short_run(tmp_path_factory):
    """8 s on the SLAM map's distance (the first attempt), run once."""
    return _run(tmp_path_factory.mktemp("haptic"), "vision",
                "obstacle.source=vision", "duration=8")


def test_vision_distance_source_short(vision_short_run):
    """The wall distance from the SLAM's sparse map (4.22): valid once the
    map is up, close to the truth, and the drone kept off the wall."""
    _vision_check(vision_short_run,
                  dut.HapticTeleopConfig().contact.hull_radius)


@pytest.mark.slow
def test_vision_distance_source_full_run(tmp_path, long_form, request):
    """The full 28 s (four attempts) with --slow; else the 8 s run."""
    result = (_run(tmp_path, "vision_full", "obstacle.source=vision")
              if long_form else request.getfixturevalue("vision_short_run"))
    _vision_check(result, dut.HapticTeleopConfig().contact.hull_radius)
    assert min(_attempt_minima(result)) > 0.2
