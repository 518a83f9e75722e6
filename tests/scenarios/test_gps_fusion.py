"""gps-fusion: YAML defaults, bad input, a short run through the runner."""

import numpy as np
import pytest

import uavlab.scenarios.gps_fusion as dut
from uavlab.config import ConfigError, load_config
from uavlab.runner import default_config_path, run_scenario


def test_yaml_defaults_equal_the_dataclass():
    path = default_config_path(dut.SCENARIO)
    assert load_config(dut.GpsFusionConfig, path) == dut.GpsFusionConfig()


def test_bad_values_name_the_field():
    with pytest.raises(ConfigError, match="estimator"):
        load_config(dut.GpsFusionConfig, None, ["estimator=magic"])
    with pytest.raises(ConfigError, match="particles"):
        load_config(dut.GpsFusionConfig, None, ["pf.particles=1"])
    with pytest.raises(ConfigError, match="drift_std"):
        load_config(dut.GpsFusionConfig, None, ["gps.drift_std=-1"])


def test_short_run_logs_metrics_and_plots(tmp_path):
    config = load_config(dut.GpsFusionConfig, None,
                         ["duration=12", "dropout.first_s=6",
                          "dropout.duration_s=3", "estimator=bias_ekf"])
    result = run_scenario(dut.SCENARIO, config=config, out=tmp_path,
                          replay=False, quiet=True)
    log = np.load(tmp_path / "log.npz")
    for key in ("truth/t", "gps/t", "gps/position", "gps/valid",
                "ekf/t", "ekf/position", "pf/t", "pf/position",
                "bias_ekf/t", "bias_ekf/position", "wind/t", "wind/force"):
        assert key in log.files, key
    valid = log["gps/valid"]
    gps = log["gps/position"]
    assert np.any(valid < 0.5) and np.all(np.isnan(gps[valid < 0.5]))
    m = result.metrics
    for name in ("gps_rmse", "ekf_rmse", "pf_rmse", "bias_ekf_rmse",
                 "ekf_rmse_dropout", "tracking_rmse",
                 "chattering_twisting", "chattering_super_twisting"):
        assert np.isfinite(m[name]["value"]), name
    # the estimators beat the raw GPS already on a short run
    assert m["best_estimator_rmse"]["value"] < m["gps_rmse"]["value"]
    for name in ("fig3_1_gps_error", "fig3_2_measured_velocity",
                 "fig3_3_wind", "fig3_4_ekf_error", "fig3_5_orientation",
                 "fig3_6_position", "fig3_7_tracking_error", "fig3_8_xy",
                 "fig3_9_3d", "fig3_11_pf_error", "bias_ekf_error",
                 "estimator_comparison"):
        assert (tmp_path / "plots" / f"{name}.png").exists(), name
