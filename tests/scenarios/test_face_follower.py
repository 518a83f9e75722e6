"""Short runs of the face-follower scenario through its YAML."""

import json

import numpy as np
import pytest

import uavlab.scenarios.face_follower as dut
from uavlab.config import ConfigError, load_config
from uavlab.runner import resolve_config, run_scenario

YAML = "uavlab/scenarios/configs/face-follower.yaml"


def test_short_run_writes_logs_metrics_and_plots(tmp_path):
    result = run_scenario(dut.SCENARIO, config_path=YAML,
                          overrides=["duration=2.5"], out=tmp_path,
                          replay=False, quiet=True)
    assert result.diverged is None
    log = result.log
    for key in ("truth/position", "walker/t", "walker/face_position",
                "vision/t", "vision/relative_position",
                "vision/relative_position_true", "vision/detections",
                "tracker/t", "tracker/state"):
        assert key in log, key
    assert log["walker/face_position"].shape[1] == 3
    assert log["tracker/state"].shape[1] == 6
    m = json.loads((tmp_path / "metrics.json").read_text())
    # The first 2.5 s: the walker stands, the face is tracked all along.
    assert m["tracking_fraction"]["value"] == 1.0
    assert m["wrong_face_frames"]["value"] == 0
    for axis in "xyz":
        assert m[f"rmse_{axis}"]["value"] < m[f"rmse_{axis}"]["thesis"]
    assert m["detection_rate"]["value"] > 0.8
    for name in ("fig5_6_altitude_speed", "fig5_8_kalman_tracking",
                 "fig5_9_relative_position", "fig5_10_estimation_error",
                 "fig5_11_following", "fig5_12_relative",
                 "fig5_7_trajectory_3d", "fig5_4_annotated_frames"):
        assert (tmp_path / "plots" / f"{name}.png").exists(), name


def test_follows_the_walking_face_without_switching(tmp_path):
    """6 s with the walk starting at 1 s: the drone must keep the face."""
    config = resolve_config(dut.SCENARIO, YAML,
                            ["duration=6", "walker.pause=1.0"])
    result = run_scenario(dut.SCENARIO, config=config, plots=False,
                          replay=False, quiet=True, out=tmp_path)
    m = result.metrics
    assert m["wrong_face_frames"]["value"] == 0
    assert m["tracking_fraction"]["value"] == 1.0
    assert m["rmse_y"]["value"] < dut.THESIS_RMSE["y"]
    # It moved with the face: the lateral offset stays within the image.
    true = result.log["vision/relative_position_true"]
    assert np.max(np.abs(true[:, 0])) < 1.0
    walked = result.log["walker/face_position"][-1, 1] - \
        result.log["walker/face_position"][0, 1]
    moved = result.log["truth/position"][-1, 1] - \
        result.log["truth/position"][0, 1]
    assert walked > 1.5 and moved > 0.5 * walked


def test_bad_config_names_the_field():
    with pytest.raises(ConfigError, match="detection.rate"):
        load_config(dut.FaceFollowerConfig, None, ["detection.rate=7"])
    with pytest.raises(ConfigError, match="walker.speed"):
        load_config(dut.FaceFollowerConfig, None, ["walker.speed=-1"])
    with pytest.raises(ConfigError, match="altitude_rate"):
        load_config(dut.FaceFollowerConfig, None, ["altitude_rate=euler"])


def test_chi_init_is_the_set_point_circle():
    config = dut.FaceFollowerConfig()
    tracker = config.tracker_params(config.camera_params())
    f = config.camera_params().focal_length
    assert tracker.chi_init[2] == pytest.approx(
        f * config.face_diameter / config.control.distance)
    assert tracker.period == pytest.approx(1 / config.detection.rate)


def test_seed_reaches_every_noise_source():
    """Optic flow, ultrasonic and detector follow --seed (uavlab.blocks.seeding);
    at seed 0 they keep their stream ids."""
    for seed in (0, 3):
        h = dut.build(dut.FaceFollowerConfig(seed=seed)).handles
        assert h.sensors.params["optic_flow"].seed == 1000 * seed + 4
        assert h.sensors.params["ultrasonic"].seed == 1000 * seed + 5
        assert h.face.params["detection"].seed == 1000 * seed + 12
        assert h.face.system("detector")._params.seed == 1000 * seed + 12
    assert dut.FaceFollowerConfig(seed=3).detection_params().seed == 3012


def test_no_scenario_import_and_no_cycle():
    """The scenario imports no other scenario module; its figures, the
    builder and the blocks import no scenario at all."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    for path in ("uavlab/scenarios/face_follower.py", "uavlab/blocks/face_figures.py",
                 "uavlab/diagrams/face_follower.py", "uavlab/blocks/face.py",
                 "uavlab/blocks/camera_rig.py"):
        modules = set()
        for node in ast.walk(ast.parse((root / path).read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                modules.add(node.module)
            elif isinstance(node, ast.Import):
                modules.update(a.name for a in node.names)
        scenarios = {m for m in modules
                     if m.split(".")[:2] == ["uavlab", "scenarios"]}
        assert not scenarios, (path, scenarios)


def test_min_duration_is_the_walkers_programme_and_the_seed_matters():
    from uavlab.scenarios.face_follower import SCENARIO, FaceFollowerConfig

    c = FaceFollowerConfig()
    assert SCENARIO.phases_duration(c) == pytest.approx(c.walker.duration)
    assert SCENARIO.phases_duration(c) <= c.duration
    assert SCENARIO.has_randomness(c) is True


def test_windowed_camera_renders_the_roi_and_keeps_the_face(tmp_path):
    """windowed_camera=true: the camera renders the detector's ROI (a
    small window of the frame) while tracking, and the chain keeps the
    face as on full frames."""
    from pydrake.systems.analysis import Simulator

    config = resolve_config(dut.SCENARIO, YAML,
                            ["duration=1.5", "windowed_camera=true"])
    built = dut.build(config)
    sim = Simulator(built.diagram)
    sim.AdvanceTo(1.5)
    camera = built.handles.camera.system("camera")
    x0, y0, x1, y1 = camera.GetOutputPort("image_window").Eval(
        camera.GetMyContextFromRoot(sim.get_context()))
    assert 0 < (x1 - x0) * (y1 - y0) < 0.25 * 640 * 360
    result = run_scenario(dut.SCENARIO, config=config, plots=False,
                          replay=False, quiet=True, out=tmp_path)
    assert result.metrics["tracking_fraction"]["value"] == 1.0
    assert result.metrics["detection_rate"]["value"] > 0.8
