"""uavlab.consistency: NEES/NIS bands on filters whose answer is known."""

import math

import numpy as np
import pytest

from uavlab import consistency as dut


def _kf_log(overconfidence=1.0, steps=3000, seed=0, dt=0.05):
    """A 3-axis constant-velocity target, position measured (sigma 1 m),
    a linear Kalman filter; logged as the estimator contract does. The
    logged std is sqrt(P / overconfidence)."""
    rng = np.random.default_rng(seed)
    A = np.array([[1.0, dt], [0.0, 1.0]])
    q = 0.2
    Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    Lq = np.linalg.cholesky(Q)
    R = 1.0
    x = np.zeros((3, 2))
    xh = np.zeros((3, 2))
    P = np.tile(np.diag([1.0, 1.0]), (3, 1, 1))
    x += rng.standard_normal((3, 2)) @ np.diag([1.0, 1.0])
    log = {k: [] for k in ("t", "tp", "tv", "ep", "ev", "sp", "sv", "nis")}
    for k in range(steps):
        x = x @ A.T + rng.standard_normal((3, 2)) @ Lq.T
        z = x[:, 0] + math.sqrt(R) * rng.standard_normal(3)
        nis = 0.0
        for a in range(3):
            xh[a] = A @ xh[a]
            P[a] = A @ P[a] @ A.T + Q
            S = P[a, 0, 0] + R
            y = z[a] - xh[a, 0]
            nis += y * y / S
            K = P[a, :, 0] / S
            xh[a] += K * y
            P[a] -= np.outer(K, P[a, 0, :])
        log["t"].append(k * dt)
        log["tp"].append(x[:, 0].copy())
        log["tv"].append(x[:, 1].copy())
        log["ep"].append(xh[:, 0].copy())
        log["ev"].append(xh[:, 1].copy())
        log["sp"].append(np.sqrt(P[:, 0, 0] / overconfidence))
        log["sv"].append(np.sqrt(P[:, 1, 1] / overconfidence))
        log["nis"].append(nis * overconfidence)
    t = np.array(log["t"])
    n = len(t)
    return {"truth/t": t, "truth/position": np.array(log["tp"]),
            "truth/velocity": np.array(log["tv"]),
            "kf/t": t, "kf/position": np.array(log["ep"]),
            "kf/velocity": np.array(log["ev"]),
            "kf/position_std": np.array(log["sp"]),
            "kf/velocity_std": np.array(log["sv"]),
            "kf/valid": np.ones(n),
            "kf_nis/t": t, "kf_nis/nis": np.array(log["nis"]),
            "kf_nis/dof": np.full(n, 3.0)}


def test_linear_kalman_filter_is_inside_its_bands():
    log = _kf_log()
    s = dut.consistency_summary(log, settle_s=5.0)["kf"]
    for signal in ("position", "velocity"):
        r = s[signal]
        assert r["consistent"], r
        assert 0.92 < r["fraction_inside"] < 0.98
        assert r["tau_int"] > 1.5  # correlated samples, N_eff < N
    assert s["nis"]["consistent"]
    m = dut.consistency_metrics(log)
    assert m["kf_nees_position_consistent"]["value"] == 1.0
    assert 2.5 < m["kf_nees_position"]["value"] < 3.5


def test_overconfident_filter_fails_the_check():
    log = _kf_log(overconfidence=100.0)
    s = dut.consistency_summary(log)["kf"]
    for signal in ("position", "velocity"):
        assert not s[signal]["consistent"]
        assert s[signal]["fraction_above"] > 0.5
    assert not s["nis"]["consistent"]
    m = dut.consistency_metrics(log)
    assert m["kf_nees_position_consistent"]["value"] == 0.0


def test_full_covariance_log_is_used_when_present():
    log = _kf_log(steps=400)
    n = len(log["kf/t"])
    cov = np.zeros((n, 3, 3))
    for i in range(3):
        cov[:, i, i] = log["kf/position_std"][:, i] ** 2
    log["kf_cov/position"] = cov.reshape(n, 9)
    _, full = dut.nees(log, "kf")
    del log["kf_cov/position"]
    _, diag = dut.nees(log, "kf")
    assert np.allclose(full, diag)
    log["kf_cov/position"] = (cov * 4.0).reshape(n, 9)
    _, quarter = dut.nees(log, "kf")
    assert np.allclose(quarter, diag / 4.0)


def test_invalid_samples_are_left_out():
    log = _kf_log(steps=200)
    log["kf/valid"][:50] = 0.0
    _, eps = dut.nees(log, "kf")
    assert np.all(np.isnan(eps[:50])) and np.all(np.isfinite(eps[50:]))


def test_autocorrelation_time_of_an_ar1_process():
    rng = np.random.default_rng(1)
    a = 0.9
    x = np.zeros(200000)
    e = rng.standard_normal(len(x))
    for i in range(1, len(x)):
        x[i] = a * x[i - 1] + e[i]
    assert dut.integrated_autocorrelation_time(x) == pytest.approx(
        (1 + a) / (1 - a), rel=0.15)
    assert dut.integrated_autocorrelation_time(e) == pytest.approx(1.0,
                                                                   abs=0.1)


def test_monte_carlo_band_and_sweep_summary():
    lo, hi = dut.monte_carlo_band(20, 3)
    assert lo == pytest.approx(40.48 / 20, rel=1e-3)
    assert hi == pytest.approx(83.30 / 20, rel=1e-3)
    good = [_kf_log(seed=s, steps=800) for s in range(5)]
    bad = [_kf_log(seed=s, steps=800, overconfidence=10.0) for s in range(5)]
    ok = dut.monte_carlo_nees(good)
    assert ok["kf/position"]["consistent"] and ok["kf/position"]["runs"] == 5
    assert ok["kf/position"]["consistent_n_eff"]
    assert not dut.monte_carlo_nees(bad)["kf/position"]["consistent"]
    # per-run averages as a sweep keeps them
    averages = [dut.run_nees_averages(g) for g in good]
    again = dut.monte_carlo_nees(averages)
    assert again["kf/position"]["average"] == pytest.approx(
        ok["kf/position"]["average"])
    # plain means: Bar-Shalom's one-sample-per-run band
    plain = dut.monte_carlo_nees([{"x/position": 3.1}, {"x/position": 2.6}])
    assert plain["x/position"]["band"] == pytest.approx(
        dut.monte_carlo_band(2, 3))


def test_plot_is_written(tmp_path):
    path = dut.plot_consistency(_kf_log(steps=300), tmp_path)
    assert path == tmp_path / "plots" / "consistency.png"
    assert path.exists()
    assert dut.plot_consistency({"kf/t": np.zeros(2)}, tmp_path) is None


# --- the particle filters ---------------------------------------------------


def _pf_log(preset, steps=1500, seed=0):
    """Hover at 50 Hz, the PF on IMU + flow (0.1 m/s) + white GPS (1 m at
    5 Hz): the truth is a random walk in velocity matching the filter's
    process model; logged as the estimator contract."""
    from uavlab.systems.estimators import particle_filter as pfm
    from uavlab.systems.estimators.fusion_model import FusionModel
    from uavlab.systems.estimators.fusion_system import (
        FusionParams,
        Measurements,
    )

    fusion = FusionParams(rate_hz=50.0, initial_position_std=0.1,
                          initial_velocity_std=0.1)
    m = FusionModel(1.38, 9.81, (0.016, 0.016, 0.03), fusion.period)
    pf = pfm.make_core(m, fusion.process_noise_std(),
                       pfm.ParticleFilterParams(preset=preset, seed=seed))
    rng = np.random.default_rng(100 + seed)
    chi0 = np.zeros(12)
    chi0[2] = 3.0
    X = pf.initial_particles(chi0, fusion.initial_std())
    w = np.full(pf.n, 1.0 / pf.n)
    q = fusion.process_noise_std()
    truth = chi0[0:6] + fusion.initial_std()[0:6] * rng.standard_normal(6)
    dt = fusion.period
    rows = []
    for k in range(steps):
        truth[0:3] += dt * truth[3:6] + q[0:3] * rng.standard_normal(3)
        truth[3:6] += q[3:6] * rng.standard_normal(3)
        blocks, z, s = ["rpy", "rates", "flow"], [0.0] * 6, [0.01] * 6
        z += list(truth[3:5] + 0.1 * rng.standard_normal(2))
        s += [0.1, 0.1]
        blocks.append("range")
        z.append(truth[2] + 0.05 * rng.standard_normal())
        s.append(0.05)
        if k % 10 == 0:
            blocks.append("gps")
            z += list(truth[0:3] + rng.standard_normal(3))
            s += [1.0] * 3
        meas = Measurements(tuple(blocks), np.array(z), np.array(s))
        X, w, mean, cov, _ = pf.step(X, w, 1.38 * 9.81, np.zeros(3), meas,
                                     k)
        sd = np.sqrt(np.diag(cov))
        rows.append((k * dt, truth.copy(), mean[0:6].copy(), sd[0:6]))
    t = np.array([r[0] for r in rows])
    tr = np.array([r[1] for r in rows])
    est = np.array([r[2] for r in rows])
    sd = np.array([r[3] for r in rows])
    return {"truth/t": t, "truth/position": tr[:, 0:3],
            "truth/velocity": tr[:, 3:6], "pf/t": t,
            "pf/position": est[:, 0:3], "pf/velocity": est[:, 3:6],
            "pf/position_std": sd[:, 0:3], "pf/velocity_std": sd[:, 3:6],
            "pf/valid": np.ones(len(t))}


def test_honest_pf_nees_inside_a_loose_band_literal_flagged():
    honest = dut.consistency_summary(_pf_log("honest"), settle_s=2.0)["pf"]
    literal = dut.consistency_summary(_pf_log("literal"), settle_s=2.0)["pf"]
    # loose: a Monte-Carlo filter on one short run
    assert 1.0 < honest["position"]["mean"] < 6.0
    assert honest["position"]["fraction_inside"] > 0.8
    assert literal["position"]["mean"] > 10.0
    assert not literal["position"]["consistent"]
    assert literal["position"]["fraction_above"] > 0.3


def test_chi2_helpers_equal_scipy_stats_value_for_value():
    """chi2_ppf / chi2_cdf (scipy.special, no scipy.stats import) give
    scipy.stats.chi2's values bit for bit, NaN where it does."""
    from scipy.stats import chi2

    rng = np.random.default_rng(1)
    dof = np.concatenate([rng.uniform(0.01, 5000.0, 2000),
                          np.arange(1.0, 100.0), [0.0, -1.0, np.nan]])
    for q in (0.025, 0.975, 0.5, 1e-9):
        np.testing.assert_array_equal(dut.chi2_ppf(q, dof),
                                      chi2.ppf(q, dof))
    x = np.concatenate([rng.uniform(-1.0, 100.0, 2000), [0.0, np.inf]])
    d = rng.uniform(0.1, 20.0, x.size)
    np.testing.assert_array_equal(dut.chi2_cdf(x, d), chi2.cdf(x, d))
    a = 0.5 * (1.0 - 0.95)
    assert dut.chi2_band(3, 1, 0.95) == (float(chi2.ppf(a, 3.0)),
                                         float(chi2.ppf(1.0 - a, 3.0)))


def test_importing_consistency_does_not_import_scipy_stats():
    import subprocess
    import sys

    code = ("import sys, uavlab.consistency; "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "False"
