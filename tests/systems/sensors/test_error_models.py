"""The realistic sensor errors against their closed-form statistics.

Each check uses a long seeded sequence and a tolerance of about 4 standard
deviations of its estimator (computed in the comments), so it passes for
any seed with probability > 0.9999 and fails for a wrong law (a step std
without sqrt(dt), a wrong time constant, a wrong stationary variance...).
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.systems.sensors import altimeter, gps, imu, optic_flow
from uavlab.systems.sensors.noise import (
    CounterNoise,
    markov_dropout_probabilities,
)

# --- helpers -----------------------------------------------------------


def window_increments(b: np.ndarray, lag: int) -> np.ndarray:
    """Increments of ``b`` (n, m) over disjoint windows of ``lag`` ticks."""
    n = (len(b) - 1) // lag
    idx = np.arange(n + 1) * lag
    return np.diff(b[idx], axis=0)


def autocorrelation(x: np.ndarray, lag: int) -> float:
    """Sample autocorrelation at ``lag`` of the columns of ``x`` (pooled)."""
    x = x - x.mean(axis=0)
    return float(np.sum(x[:-lag] * x[lag:]) / np.sum(x * x))


def hover(z=1.0, vx=0.0, vy=0.0, phi=0.0, theta=0.0):
    x = np.zeros(12)
    x[2], x[3], x[4], x[6], x[7] = z, phi, theta, vx, vy
    return x


# --- IMU ---------------------------------------------------------------


def test_imu_bias_random_walk_variance_grows_as_sigma2_t():
    p = imu.ImuParams(gyro_bias_rw_std=2e-4, accel_bias_rw_std=1e-3, seed=8)
    model = imu.ImuModel(p)
    n = 200 * 300  # 300 s at 200 Hz
    d = np.zeros(6)
    drift = np.empty((n + 1, 6))
    drift[0] = d
    for k in range(n):
        d = model.drift_step(d, k)
        drift[k + 1] = d
    sigma = np.repeat([p.gyro_bias_rw_std, p.accel_bias_rw_std], 3)
    # Var of an increment over L ticks = sigma^2 L dt, for every L.
    # L = 20 (0.1 s): 3000 windows x 6 axes, rel. std sqrt(2/18000) = 1.1 %
    # L = 2000 (10 s): 30 x 6 = 180, rel. std sqrt(2/180) = 10.5 %
    for lag, tol in ((20, 0.05), (2000, 0.42)):
        unit = sigma * math.sqrt(lag * p.period)
        inc = window_increments(drift, lag) / unit
        assert abs(np.mean(inc**2) - 1.0) < tol, (lag, np.mean(inc**2))
    # starts at 0 (calibrated at start-up) and wanders: var b(t) = sigma^2 t
    # is what the declared std says
    assert p.gyro_bias_total_std(300.0) == pytest.approx(
        math.hypot(p.gyro_bias_std, 2e-4 * math.sqrt(300.0)))


def test_imu_scale_factor_error_is_constant_per_run_with_its_std():
    draws = np.array([np.concatenate([m.gyro_scale, m.accel_scale]) for m in
                      (imu.ImuModel(imu.ImuParams(gyro_scale_std=0.01,
                                                  accel_scale_std=0.02,
                                                  seed=s))
                       for s in range(300))])
    # 900 draws per sensor: rel. std of the sample std 1/sqrt(1800) = 2.4 %
    assert draws[:, :3].std() == pytest.approx(0.01, rel=0.1)
    assert draws[:, 3:].std() == pytest.approx(0.02, rel=0.1)
    assert abs(draws.mean(axis=0)).max() < 4 * 0.02 / math.sqrt(300)


def test_imu_system_applies_scale_and_random_walk():
    p = imu.ImuParams(rpy_noise_std=0, rpy_bias_std=0, gyro_noise_std=0,
                      gyro_bias_std=0, accel_noise_std=0, accel_bias_std=0,
                      gyro_bias_rw_std=1e-3, gyro_scale_std=0.05,
                      accel_scale_std=0.05, seed=3)
    s = imu.Imu(p)
    c = s.CreateDefaultContext()
    x = hover(z=2.0)
    x[9:12] = [0.5, -0.3, 0.2]  # Euler rates at level = body rates
    s.GetInputPort("state").FixValue(c, x)
    sim = Simulator(s, c)
    sim.AdvanceTo(1.0 - 1e-9)  # 200 ticks
    drift = c.get_discrete_state(s._drift).value()
    gyro = s.GetOutputPort("angular_velocity").Eval(c)
    expect = (1 + s.model.gyro_scale) * x[9:12] + drift[0:3]
    assert np.allclose(gyro, expect, atol=1e-12)
    assert np.all(drift[0:3] != 0) and np.all(drift[3:6] == 0)
    acc = s.GetOutputPort("acceleration").Eval(c)
    assert acc[2] == pytest.approx((1 + s.model.accel_scale[2]) * 9.81)


# --- optic flow --------------------------------------------------------


def test_optic_flow_bias_is_gauss_markov():
    tau = 0.5
    p = optic_flow.OpticFlowParams(noise_std=0.0, bias_std=0.05,
                                   bias_tau_s=tau, seed=7)
    model = optic_flow.OpticFlowModel(p)
    x = hover(z=1.0)
    n = 60 * 600  # 600 s at 60 Hz, 2 axes
    b = model.initial_bias()
    out = np.empty((n, 2))
    for k in range(n):
        vx, vy, ok, b = model.step(x, b, k)
        out[k] = vx, vy
    lag = round(tau * p.rate_hz)  # 30 ticks = tau
    # Bartlett, AR(1) phi = exp(-dt/tau): var r_lag ~ 17.8 / N, N = 72000
    # -> std 0.016; stationary variance rel. std sqrt(2 * 31 / 72000) = 3 %
    assert autocorrelation(out, lag) == pytest.approx(math.exp(-1), abs=0.065)
    assert autocorrelation(out, 3 * lag) == pytest.approx(math.exp(-3),
                                                          abs=0.07)
    assert out.var() == pytest.approx(p.bias_std**2, rel=0.13)


def test_optic_flow_scale_error_per_run_and_tied_to_height():
    p = optic_flow.OpticFlowParams(noise_std=0.0, scale_error_std=0.03,
                                   height_offset_std=0.05, seed=11)
    model = optic_flow.OpticFlowModel(p)
    for z in (0.5, 1.0, 4.0):
        vx, vy, ok, _ = model.step(hover(z=z, vx=1.0, vy=-2.0), (0, 0), 0)
        g = 1 + model.scale_error + model.height_offset / z
        assert ok and vx == pytest.approx(g) and vy == pytest.approx(-2 * g)
    assert model.scale(0.05) == model.scale(p.min_scale_height)
    s = np.array([optic_flow.OpticFlowModel(
        optic_flow.OpticFlowParams(scale_error_std=0.03,
                                   height_offset_std=0.05, seed=k))
        .scale_error for k in range(400)])
    # rel. std of the sample std 1/sqrt(800) = 3.5 %
    assert s.std() == pytest.approx(0.03, rel=0.15)
    assert p.scale_std_at(1.0) == pytest.approx(math.hypot(0.03, 0.05))


def test_optic_flow_low_texture_dropout_fraction():
    p = optic_flow.OpticFlowParams(low_texture_fraction=0.05, seed=9)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-2000, 2000, size=(20000, 2))  # ~all distinct cells
    lost = np.mean([optic_flow.low_texture(a, b, p) for a, b in xy])
    # binomial: std sqrt(0.05 * 0.95 / 20000) = 0.0015
    assert lost == pytest.approx(0.05, abs=0.0065)
    # quenched: the same cell is always the same
    assert all(optic_flow.low_texture(a, b, p)
               == optic_flow.low_texture(a + 0.1, b + 0.1, p)
               for a, b in np.floor(xy[:200] / 2) * 2 + 0.5)


def test_optic_flow_dropout_is_nan_and_invalid_never_fake():
    p = optic_flow.OpticFlowParams(max_height=5.0, seed=1)
    s = optic_flow.OpticFlow(p)
    assert s.GetOutputPort("valid").size() == 1
    c = s.CreateDefaultContext()
    port = s.GetInputPort("state")
    sim = Simulator(s, c)
    port.FixValue(c, hover(z=6.0, vx=1.0))
    sim.AdvanceTo(0.5)
    assert s.GetOutputPort("valid").Eval(c)[0] == 0
    assert np.all(np.isnan(s.GetOutputPort("velocity_body").Eval(c)))
    port.FixValue(c, hover(z=3.0, vx=1.0))
    sim.AdvanceTo(1.0)
    assert s.GetOutputPort("valid").Eval(c)[0] == 1
    assert np.all(np.isfinite(s.GetOutputPort("velocity_body").Eval(c)))


def test_optic_flow_default_is_valid_and_unchanged_by_inactive_models():
    x = hover(z=3.0, vx=0.7, vy=-0.2)
    outs = []
    for params in (optic_flow.OpticFlowParams(seed=5),
                   optic_flow.OpticFlowParams(seed=5, max_height=100.0)):
        s = optic_flow.OpticFlow(params)
        c = s.CreateDefaultContext()
        s.GetInputPort("state").FixValue(c, x)
        Simulator(s, c).AdvanceTo(0.5)
        outs.append(s.GetOutputPort("velocity_body").Eval(c).copy())
        assert s.GetOutputPort("valid").Eval(c)[0] == 1
    # the realistic path (taken for the 2nd) draws the thesis's white noise
    assert np.array_equal(outs[0], outs[1])


# --- ultrasonic, barometer --------------------------------------------


def ultrasonic_sequence(p, n, z=3.0, phi=0.0):
    normals = CounterNoise(p.seed, 501, 1)
    uniforms = CounterNoise(p.seed, 502, 3, kind="uniform")
    lost = False
    out = np.empty((n, 2))
    for k in range(n):
        r, ok, lost = altimeter.ultrasonic_reading(
            z, phi, 0.0, float(normals.row(k)[0]), uniforms.row(k), lost, p)
        out[k] = r, ok
    return out


def test_ultrasonic_spike_rate():
    p = altimeter.UltrasonicParams(spike_prob=0.02, seed=4)
    out = ultrasonic_sequence(p, 20000)
    assert np.all(out[:, 1] == 1)  # spikes are flagged valid
    far = np.abs(out[:, 0] - 3.0) > 0.2  # 10 sigma of the range noise
    # a spike lands within 0.2 m of the truth with prob 0.4 / (6.45-0.15)
    expect = p.spike_prob * (1 - 0.4 / (p.max_range - p.min_range))
    # count ~ Binomial(20000, 0.0187): std 19 of 375 -> 4 sigma = 20.6 %
    assert far.mean() == pytest.approx(expect, rel=0.21)


def test_ultrasonic_dropout_fraction_bursts_and_slant():
    p = altimeter.UltrasonicParams(dropout_fraction=0.1,
                                   dropout_mean_length=4.0,
                                   slant_dropout_gain=0.5, seed=6)
    out = ultrasonic_sequence(p, 20000)
    lost = out[:, 1] == 0
    assert np.all(np.isnan(out[lost, 0]))
    # Gilbert chain, eigenvalue rho = 1 - p_enter - p_exit = 0.72: the
    # fraction's std sqrt(f (1-f) / N (1+rho)/(1-rho)) = 0.0052, N = 20000
    assert lost.mean() == pytest.approx(0.1, abs=0.021)
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    lengths = np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]
    # geometric lengths, mean 4, std 3.5, ~500 bursts -> std 0.155
    assert lengths.mean() == pytest.approx(4.0, abs=0.62)
    # tilted: u^2 = 1/2 -> f = 1 - 0.9 (1 - 0.25) = 0.325; std 0.007
    tilt = p.max_tilt / math.sqrt(2)
    tilted = ultrasonic_sequence(p, 20000, phi=tilt)
    assert p.dropout_fraction_at(tilt) == pytest.approx(0.325)
    assert np.mean(tilted[:, 1] == 0) == pytest.approx(0.325, abs=0.03)


def test_markov_dropout_probabilities_closed_form():
    pe, px = markov_dropout_probabilities(0.2, 5.0)
    assert px == pytest.approx(0.2) and pe / (pe + px) == pytest.approx(0.2)
    assert markov_dropout_probabilities(0.0, 3.0) == (0.0, 1.0)


def test_barometer_drift_random_walk_variance_grows_as_sigma2_t():
    p = altimeter.BarometerParams(noise_std=0.0, bias_std=0.0,
                                  drift_rw_std=0.05, seed=12)
    s = altimeter.Barometer(p)
    extra = np.array([0.0, 0.0])
    x = hover(z=10.0)
    n = 50 * 1200
    z = np.empty((n + 1, 1))
    z[0] = 0.0
    for k in range(n):
        value, ok, extra = s._measure(x, extra, k)
        z[k + 1] = value - 10.0
    # L = 5 (0.1 s): 12000 windows, rel. std 1.3 %; L = 100 (2 s): 600,
    # rel. std 5.8 %
    for lag, tol in ((5, 0.06), (100, 0.24)):
        inc = window_increments(z, lag)
        ratio = np.mean(inc**2) / (p.drift_rw_std**2 * lag * p.period)
        assert abs(ratio - 1.0) < tol, (lag, ratio)
    assert p.total_std(300.0) == pytest.approx(0.05 * math.sqrt(300.0))


# --- GPS fix quality ---------------------------------------------------


def test_gps_satellites_gauss_markov_and_hdop_law():
    p = gps.GpsParams(satellites_mean=9.0, satellites_std=2.0,
                      satellites_tau_s=5.0, seed=21)
    model = gps.GpsErrorModel(p)
    n = 50000  # 10000 s at 5 Hz
    latent = float(model.initial_quality()[0])
    lat = np.empty((n, 1))
    sats = np.empty(n)
    hdop = np.empty(n)
    for k in range(n):
        lat[k] = latent
        sats[k], hdop[k], _ = model.quality(latent, k * p.period)
        latent = model.quality_step(latent, k)
    lag = round(p.satellites_tau_s * p.rate_hz)  # 25 ticks
    # Bartlett: var r_25 ~ 17.4 / 50000 -> std 0.019; variance rel. std 3 %
    assert autocorrelation(lat, lag) == pytest.approx(math.exp(-1), abs=0.075)
    assert lat.std() == pytest.approx(2.0, rel=0.07)
    assert sats.min() >= 4 and sats.max() <= p.satellites_max
    assert np.array_equal(sats, np.round(sats))
    assert np.allclose(hdop, 2.2 / np.sqrt(sats - 3))
    assert p.hdop_at(8) == pytest.approx(0.984, abs=1e-3)


def run_gps(params, duration):
    s = gps.Gps(params)
    c = s.CreateDefaultContext()
    s.GetInputPort("state").FixValue(c, hover(z=3.0))
    sim = Simulator(s, c)
    out = {k: [] for k in ("error", "hdop", "satellites",
                           "reported_accuracy")}
    for k in range(int(round(duration * params.rate_hz))):
        sim.AdvanceTo((k + 0.5) * params.period)
        for name in out:
            out[name].append(s.GetOutputPort(name).Eval(c).copy())
    return {k: np.array(v) for k, v in out.items()}


def test_gps_error_scales_with_hdop_exactly_and_reports_uere_dop():
    base = gps.GpsParams(seed=5)
    real = gps.GpsParams(seed=5, satellites_mean=7.0, satellites_std=2.0,
                         satellites_tau_s=5.0, hdop_scales_error=True,
                         reported_uere=2.5)
    a, b = run_gps(base, 60.0), run_gps(real, 60.0)
    scale = b["hdop"][:, 0] / real.reference_hdop
    assert np.std(scale) > 0.1  # the geometry did change
    assert np.allclose(b["error"], a["error"] * scale[:, None], atol=1e-12)
    h = 2.5 * b["hdop"][:, 0] / math.sqrt(2)
    assert np.allclose(b["reported_accuracy"][:, 0], h)
    assert np.allclose(b["reported_accuracy"][:, 2],
                       2.5 * 1.6 * b["hdop"][:, 0])
    # defaults: constant quality, the declared std reported
    assert np.all(a["satellites"] == 8) and np.ptp(a["hdop"]) == 0
    noise = gps.GpsErrorModel(base).declared_noise()
    assert np.allclose(a["reported_accuracy"], noise.total_std)


def test_gps_declared_noise_counts_the_hdop_scaling():
    p = gps.GpsParams(satellites_mean=7.0, satellites_std=2.0,
                      hdop_scales_error=True)
    model = gps.GpsErrorModel(p)
    latent = 2.0 * np.random.default_rng(1).standard_normal(400000)
    n = np.clip(np.round(7.0 + latent), 4, p.satellites_max)
    m2 = np.mean((p.hdop_geometry / np.sqrt(n - 3) / p.reference_hdop)**2)
    assert model.hdop_error_rms_factor() == pytest.approx(math.sqrt(m2),
                                                          rel=0.005)
    base = gps.GpsErrorModel(gps.GpsParams()).declared_noise()
    ratio = np.array(model.declared_noise().total_std) / base.total_std
    assert np.allclose(ratio, model.hdop_error_rms_factor())


def test_gps_white_error_std_proportional_to_hdop():
    p = gps.GpsParams(drift_std=0.0, multipath_rate_hz=0.0, white_std=1.0,
                      satellites_mean=7.0, satellites_std=2.5,
                      satellites_tau_s=2.0, hdop_scales_error=True, seed=3)
    model = gps.GpsErrorModel(p)
    s, latent = model.initial_state(), 0.0
    e, hd = [], []
    for k in range(8000):
        err, s = model.step(s, k, k * p.period)
        n, h, _ = model.quality(latent, k * p.period)
        e.append(err[:2] * model.error_scale(h))
        hd.append(h)
        latent = model.quality_step(latent, k)
    e, hd = np.array(e), np.array(hd)
    checked = 0
    for value in np.unique(hd):
        sel = hd == value
        if sel.sum() < 1000:
            continue
        checked += 1
        # per bin >= 2000 white samples: rel. std of the std <= 1.6 %
        ratio = e[sel].std() / (value / p.reference_hdop)
        assert ratio == pytest.approx(1.0, rel=0.065), (value, ratio)
    assert checked >= 3


def test_nmea_quality_replay_and_docstring_numbers():
    p = gps.GpsParams(error_source="nmea", path="ublox-neo-m9n-nmea.log")
    text = gps.resolve_data_path(p.path).read_text(errors="replace")
    t, sats, hdop = gps.parse_nmea_quality(text)
    tg, gst = gps.parse_nmea_gst(text)
    assert len(t) == 61 and np.all(sats == 12)
    assert 0.54 <= hdop.min() and hdop.max() <= 0.61
    # reported (GST) vs real error std, the docstring's table
    _, err = gps.load_recorded_error(p)
    assert np.allclose(err.std(axis=0), [0.99, 0.36, 0.50], atol=0.01)
    assert np.allclose(gst.mean(axis=0), [0.97, 0.98, 2.98], atol=0.01)
    uere = np.hypot(gst[:, 0], gst[:, 1]).mean() / hdop.mean()
    assert uere == pytest.approx(2.4, abs=0.1)
    out = run_gps(p, 5.0)
    assert np.all(out["satellites"] == 12)
    assert np.allclose(out["reported_accuracy"][0], gst[0])
    for name, real in (("quectel-l76k-nmea.log", [0.04, 0.12, 0.00]),
                       ("sirfstarv-nmea.log", [0.08, 0.30, 0.25])):
        q = gps.GpsParams(error_source="nmea", path=name)
        _, err = gps.load_recorded_error(q)
        assert np.allclose(err.std(axis=0), real, atol=0.01)
        text = gps.resolve_data_path(name).read_text(errors="replace")
        assert len(gps.parse_nmea_gst(text)[0]) == 0
    # the SiRF's HDOP by satellite count follows k / sqrt(n - 3), k ~ 1.73
    text = gps.resolve_data_path("sirfstarv-nmea.log").read_text()
    _, sats, hdop = gps.parse_nmea_quality(text)
    k = hdop * np.sqrt(sats - 3)
    assert k.mean() == pytest.approx(1.73, abs=0.02)
    by_count = [k[sats == n].mean() for n in np.unique(sats)]
    assert min(by_count) > 1.65 and max(by_count) < 1.95
