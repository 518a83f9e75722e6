"""GPS: 5 Hz, urban-canyon error character (Fig. 3-1), NMEA/CSV replay."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uavlab.config import ConfigError
from uavlab.systems.sensors import gps as dut


def synthetic_error(params, n):
    model = dut.GpsErrorModel(params)
    s = model.initial_state()
    out = []
    for k in range(n):
        e, s = model.step(s, k, k * params.period)
        out.append(e)
    return np.array(out)


def test_ports_and_rate():
    s = dut.Gps()
    assert s.GetInputPort("state").size() == 12
    assert s.GetOutputPort("position").size() == 3
    context = s.CreateDefaultContext()
    x = np.zeros(12)
    x[0:3] = [10.0, -4.0, 3.0]
    s.GetInputPort("state").FixValue(context, x)
    sim = Simulator(s, context)
    values = []
    for k in range(25):  # probe every 0.04 s for 1 s
        sim.AdvanceTo(0.02 + 0.04 * k)
        values.append(s.GetOutputPort("position").Eval(context)[0])
    assert len(np.unique(values)) == 5  # 5 fixes in 1 s
    pos = s.GetOutputPort("position").Eval(context)
    err = s.GetOutputPort("error").Eval(context)
    assert np.allclose(pos, x[0:3] + err)


@pytest.mark.parametrize("seed", [2, 9])
def test_synthetic_error_is_slow_large_and_heavy_tailed(seed):
    p = dut.GpsParams(seed=seed)
    e = synthetic_error(p, 1500)  # 300 s
    horizontal = np.hypot(e[:, 0], e[:, 1])
    rms = np.sqrt(np.mean(horizontal**2))
    assert 2.5 < rms < 15.0  # several metres
    assert 6.0 < np.abs(e).max() < 40.0  # drift reaching ~10-20 m
    # slow: the error 5 s later is still strongly correlated (not white)
    lag = 25
    corr = np.corrcoef(e[:-lag, :2].ravel(), e[lag:, :2].ravel())[0, 1]
    assert corr > 0.6
    # multipath jumps make the increments heavy tailed (kurtosis > 3)
    d = np.diff(e[:, :2], axis=0).ravel()
    kurt = np.mean((d - d.mean()) ** 4) / np.var(d) ** 2
    assert kurt > 4.0


def test_declared_noise_matches_synthetic_statistics():
    p = dut.GpsParams(seed=4, drift_tau_s=20.0)
    noise = dut.GpsErrorModel(p).declared_noise()
    e = synthetic_error(p, 20000)
    assert np.allclose(e.std(axis=0), noise.total_std, rtol=0.3)


# 300 s at 5 Hz over seeds 0..9 (docstring of gps.py: 13.6-21.2 m maxima)
MAX_3D_BAND = (10.0, 25.0)  # each seed's max 3D error [m]
RMS_3D_BAND = (4.0, 15.0)  # each seed's 3D RMS [m]


def test_synthetic_error_stays_near_thesis_worst_case_across_seeds():
    maxima = []
    for seed in range(10):
        p = dut.GpsParams(seed=seed)
        e = synthetic_error(p, 1500)
        norm = np.linalg.norm(e, axis=1)
        maxima.append(norm.max())
        assert MAX_3D_BAND[0] < norm.max() < MAX_3D_BAND[1], seed
        rms = np.sqrt(np.mean(norm**2))
        assert RMS_3D_BAND[0] < rms < RMS_3D_BAND[1], seed
        # soft bound per axis: |error| <= B (scaled) plus the white noise
        scale = np.array([1.0, 1.0, p.vertical_scale])
        limit = (p.error_bound + 5.0 * p.white_std) * scale
        assert np.all(np.abs(e) <= limit), seed
    # the worst seed is about the thesis's "errors of until 20 meters"
    assert 15.0 < max(maxima) < 25.0


@pytest.fixture(scope="module")
def long_error():
    """4000 s of default synthetic error on two seeds."""
    return [synthetic_error(dut.GpsParams(seed=s), 20000) for s in (4, 11)]


def test_vertical_error_is_1p5_to_2_times_horizontal(long_error):
    for e in long_error:
        horizontal_rms = np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))
        ratio = e[:, 2].std() / horizontal_rms
        assert 1.3 < ratio < 2.0


def test_correlation_time_and_std_match_declared(long_error):
    model = dut.GpsErrorModel(dut.GpsParams())
    noise = model.declared_noise()
    for e in long_error:
        tau = dut.correlation_time(e, model.dt)
        assert abs(tau - noise.bias_tau_s) < 0.3 * noise.bias_tau_s
        assert np.allclose(e.std(axis=0), noise.total_std, rtol=0.2)


def test_squashed_std_against_monte_carlo():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(400000)
    for std, bound in ((1.0, 10.0), (4.0, 8.5), (20.0, 5.0)):
        mc = (bound * np.tanh(std * x / bound)).std()
        assert abs(dut.squashed_std(std, bound) - mc) < 0.01 * mc
    assert dut.squashed_std(0.0, 3.0) == 0.0
    assert dut.squashed_std(1e6, 3.0) <= 3.0  # never past the bound


def test_nmea_parser_reads_real_ublox_log():
    text = (dut.DATA_DIR / "ublox-neo-m9n-nmea.log").read_text()
    t, lat, lon, h = dut.parse_nmea_gga(text)
    assert len(t) == 61
    assert np.all(np.diff(t) > 0)
    assert abs(lat[0] - (38 + 6.62964 / 60)) < 1e-9
    assert abs(lon[0] + (122 + 37.61382 / 60)) < 1e-9
    assert abs(h[0] - (83.1 - 29.5)) < 1e-9


def test_nmea_checksum_and_no_fix_are_skipped():
    good = ("$GNGGA,223745.00,3806.62964,N,12237.61382,W,2,12,0.54,83.1,"
            "M,-29.5,M,,0000*44")
    bad = good[:-2] + "00"
    nofix = "$GPGGA,223746.00,,,,,0,00,99.99,,,,,,*60"
    t, *_ = dut.parse_nmea_gga("\n".join([good, bad, nofix]))
    assert len(t) == 1
    with pytest.raises(ConfigError, match="path"):
        dut.parse_nmea_gga(nofix)


def test_enu_conversion_small_offsets():
    origin = dut.GeoOrigin(45.0, 7.0, 100.0)
    enu = dut.geodetic_to_enu(
        np.array([45.0 + 1e-4, 45.0]), np.array([7.0, 7.0 + 1e-4]),
        np.array([100.0, 102.0]), origin
    )
    assert abs(enu[0, 1] - 11.11) < 0.05 and abs(enu[0, 0]) < 1e-6
    assert abs(enu[1, 0] - 7.87) < 0.05 and abs(enu[1, 2] - 2.0) < 1e-3


def test_nmea_replay_error_about_capture_mean_and_origin():
    p = dut.GpsParams(error_source="nmea", path="sirfstarv-nmea.log")
    model = dut.GpsErrorModel(p)
    t, err = model.recorded
    assert np.allclose(err.mean(axis=0), 0.0, atol=1e-6)
    e0, _ = model.step(np.zeros(9), 0, 0.0)
    assert np.allclose(e0, err[0])
    # looping: the error repeats after the capture length
    e1, _ = model.step(np.zeros(9), 0, model.loop_s + 0.0)
    assert np.allclose(e0, e1)
    text = (dut.DATA_DIR / "sirfstarv-nmea.log").read_text()
    _, lat, lon, h = dut.parse_nmea_gga(text)
    p2 = dut.GpsParams(error_source="nmea", path="sirfstarv-nmea.log",
                       nmea_origin=(float(lat[0]), float(lon[0]), float(h[0])))
    _, err2 = dut.load_recorded_error(p2)
    assert np.allclose(err2[0], 0.0, atol=1e-6)


def test_csv_replay(tmp_path):
    f = tmp_path / "err.csv"
    f.write_text("t,east,north,up\n" + "".join(  # >= MIN_REPLAY_FIXES rows
        f"{t},{2 * t},{4 * t},{6 * t}\n" for t in range(12)))
    p = dut.GpsParams(error_source="csv", path=str(f))
    model = dut.GpsErrorModel(p)
    e, _ = model.step(np.zeros(9), 0, 0.5)
    assert np.allclose(e, [1, 2, 3])


def test_bad_config():
    with pytest.raises(ConfigError, match="path"):
        dut.GpsParams(error_source="nmea")
    with pytest.raises(ConfigError, match="path"):
        dut.Gps(dut.GpsParams(error_source="csv", path="/no/such.csv"))
    with pytest.raises(ConfigError, match="nmea_origin"):
        dut.GpsParams(nmea_origin=(1.0, 2.0))
    with pytest.raises(ConfigError, match="error_bound"):
        dut.GpsParams(error_bound=0.0)


def test_same_seed_same_error():
    p = dut.GpsParams(seed=8)
    assert np.array_equal(synthetic_error(p, 50), synthetic_error(p, 50))


@pytest.mark.parametrize("text, words", [
    ("t,e,n,u\n" + "".join(f"{t},{t},0,0\n" for t in range(5)), "5 fixes"),
    ("t,e,n,u\n" + "".join(f"{t},1,2,3\n" for t in range(20)),
     "zero variance"),
    ("t,e,n,u\n0,1,2,3\n1,2,3\n", "row 3: 3 values"),
    ("t,e,n,u\n0,1,2,3\n1,x,3,4\n", "row 3: not a number"),
    ("0,1,2,3\n1,2,3,4\n1,3,4,5\n", "row 3: time 1 does not increase"),
    ("0,1,2,3\n1,nan,3,4\n", "row 2: a value is not finite"),
])
def test_csv_replay_is_validated_when_loaded(tmp_path, text, words):
    f = tmp_path / "err.csv"
    f.write_text(text)
    with pytest.raises(ConfigError, match=words):
        dut.GpsParams(error_source="csv", path=str(f))


def test_replay_path_that_is_a_folder(tmp_path):
    with pytest.raises(ConfigError, match="is a folder"):
        dut.GpsParams(error_source="csv", path=str(tmp_path))
