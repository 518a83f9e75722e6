"""The GPS innovation gate of the EKFs: the C kernel's gps_test_ratio and
its python twin agree, a glitch is rejected and left out of the update,
a clean fix and the (3.15) pseudo-fix pass, the gate off changes nothing."""

import math

import numpy as np
import pytest

from uavlab.systems.estimators import ekf as dut
from uavlab.systems.estimators.fusion_model import BLOCK_SIZE, FusionModel
from uavlab.systems.estimators.fusion_system import FusionParams, Measurements

BLOCKS = ("rpy", "rates", "flow", "baro", "gps")


def make_core(bias, gate=5.0, native=True):
    model = FusionModel(1.38, 9.81, (0.016, 0.016, 0.03), 0.01,
                        bias_tau_s=60.0 if bias else None)
    q = np.random.default_rng(7).uniform(1e-6, 1e-2, model.n)
    return dut.EkfCore(model, q, use_native=native, gps_gate_sigma=gate)


def tick_inputs(rng, n, jump=0.0, pseudo=False):
    chi = rng.normal(0.0, 0.3, n)
    chi[2] = 2.0
    P = np.diag(rng.uniform(0.01, 0.2, n))
    m = sum(BLOCK_SIZE[b] for b in BLOCKS)
    z = np.zeros(m)
    z[-3:] = chi[0:3] + (chi[12:15] if n == 15 else 0.0) + jump
    std = np.full(m, 0.5)
    return chi, P, 9.0, np.zeros(3), Measurements(BLOCKS, z, std, pseudo)


@pytest.mark.parametrize("bias", [False, True])
@pytest.mark.parametrize("jump", [0.0, 1.0, 20.0])
def test_kernel_and_reference_agree_on_the_test_ratio(bias, jump):
    rng = np.random.default_rng(3)
    core = make_core(bias)
    args = tick_inputs(rng, core.model.n, jump)
    a = core.tick(*args)
    gate_native = core.gate
    b = core.tick_reference(*args)
    gate_ref = core.gate
    assert gate_native[1] == gate_ref[1]
    assert gate_native[0] == pytest.approx(gate_ref[0], rel=1e-10)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-12)
    # the ratio is the GPS block's NIS over 25 (5 sigma)
    prior = core.predict(*args[:4])
    ratio = dut.gps_test_ratio(core.model, prior, args[4].z[-3:],
                               args[4].std[-3:], 5.0)
    assert ratio == pytest.approx(gate_ref[0], rel=1e-12)
    assert (gate_ref[1] == 1.0) == (ratio > 1.0)
    assert (jump == 20.0) == (gate_ref[1] == 1.0)


@pytest.mark.parametrize("native", [True, False])
def test_a_rejected_fix_is_left_out_of_the_update(native):
    rng = np.random.default_rng(5)
    gated, plain = make_core(False, 5.0, native), make_core(False, 0.0,
                                                            native)
    chi, P, T, g, meas = tick_inputs(rng, 12, jump=30.0)
    rejected = gated.tick(chi, P, T, g, meas)
    assert gated.gate[1] == 1.0
    no_gps = Measurements(BLOCKS[:-1], meas.z[:-3], meas.std[:-3])
    without = plain.tick(chi, P, T, g, no_gps)
    np.testing.assert_allclose(rejected[0], without[0], rtol=1e-12,
                               atol=1e-14)
    accepted = plain.tick(chi, P, T, g, meas)
    assert math.isnan(plain.gate[0])  # gate off: no test
    assert np.max(np.abs(accepted[0][0:3] - rejected[0][0:3])) > 1.0


def test_pseudo_fix_is_not_gated():
    rng = np.random.default_rng(9)
    core = make_core(False)
    core.tick(*tick_inputs(rng, 12, jump=30.0, pseudo=True))
    assert math.isnan(core.gate[0]) and core.gate[1] == 0.0


def test_gate_setting():
    assert FusionParams().gate_sigma == 0.0  # "profile" unresolved: off
    assert FusionParams(gps_gate="always").gate_sigma == 5.0
    from uavlab.blocks.fusion import FusionConfig, resolved_fusion
    from uavlab.blocks.sensors import SensorsConfig

    assert resolved_fusion(FusionConfig()).gps_gate == "never"
    assert resolved_fusion(FusionConfig(
        sensors=SensorsConfig("realistic"))).gps_gate == "always"
    assert resolved_fusion(FusionConfig(
        fusion=FusionParams(gps_gate="never"),
        sensors=SensorsConfig("realistic"))).gps_gate == "never"


def test_pf_test_ratio_is_the_cloud_moment_nis():
    from uavlab.systems.estimators import particle_filter as pfm

    model = FusionModel(1.38, 9.81, (0.016, 0.016, 0.03), 0.01)
    params = pfm.ParticleFilterParams(particles=200)
    core = pfm.make_core(model, params.process_std(FusionParams()), params,
                         None)
    rng = np.random.default_rng(2)
    X = rng.normal(0.0, 0.5, (200, core.columns))
    w = rng.uniform(0.5, 1.0, 200)
    w /= w.sum()
    std = np.array([2.0, 2.0, 4.0])
    mean = w @ X[:, 0:3]
    C = ((X[:, 0:3] - mean).T * w) @ (X[:, 0:3] - mean)
    S = C + np.diag((std * params.likelihood_inflation) ** 2)
    for jump in (0.0, 3.0, 40.0):
        z = mean + jump
        y = z - mean
        expected = float(y @ np.linalg.solve(S, y)) / 25.0
        got = core.gps_test_ratio(X, w, z, std, 5.0)
        assert got == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert (got > 1.0) == (jump == 40.0)


def test_gps_fusion_gates_count_big_glitches(tmp_path):
    """Realistic profile with frequent 30 m glitches: every filter's gate
    rejects some, and the metrics count them beside the injected ones."""
    from uavlab.config import load_config
    from uavlab.runner import discover, run_scenario

    scenario = discover()["gps-fusion"]
    config = load_config(scenario.config_type, None, [
        "sensors.profile=realistic", "gps.glitch_rate_hz=0.3",
        "gps.glitch_std=30.0", "dropout.period_s=0", "duration=12"])
    result = run_scenario(scenario, config=config,
                          out=tmp_path, plots=False, replay=False,
                          quiet=True)
    m, log = result.metrics, result.log
    injected = m["gps_glitches_injected"]["value"]
    assert injected >= 2
    for name in ("ekf", "bias_ekf", "pf", "pf_bias"):
        assert log[f"{name}_gps_gate/rejected_count"][-1] > 0, name
        assert 1 <= m[f"gps_glitches_rejected_{name}"]["value"] <= injected
    assert m["gps_glitches_rejected"]["value"] >= injected - 1
