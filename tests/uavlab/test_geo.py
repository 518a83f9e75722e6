"""uavlab.geo: WGS-84 conversions and the GPS map files (Fig. 2-5)."""

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pytest

from uavlab import geo as dut
from uavlab.config import ConfigError, load_config


def test_ecef_of_reference_points():
    np.testing.assert_allclose(dut.geodetic_to_ecef(0.0, 0.0, 0.0),
                               [dut.WGS84_A, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(dut.geodetic_to_ecef(90.0, 0.0, 0.0),
                               [0.0, 0.0, dut.WGS84_B], atol=1e-6)
    np.testing.assert_allclose(dut.geodetic_to_ecef(0.0, 90.0, 100.0),
                               [0.0, dut.WGS84_A + 100.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("lat, lon, h", [(49.40033, 2.80049, 41.0),
                                         (-33.9, 151.2, 0.0),
                                         (89.9, -120.0, 2000.0),
                                         (0.0, 179.99, -50.0)])
def test_enu_round_trip(lat, lon, h):
    origin = dut.GeoOrigin(lat, lon, h)
    rng = np.random.default_rng(1)
    enu = rng.uniform(-5000, 5000, size=(50, 3))
    lat_p, lon_p, h_p = dut.enu_to_geodetic(enu, origin)
    back = dut.geodetic_to_enu(lat_p, lon_p, h_p, origin)
    np.testing.assert_allclose(back, enu, atol=1e-5)
    lat0, lon0, h0 = dut.enu_to_geodetic([0.0, 0.0, 0.0], origin)
    assert lat0[0] == pytest.approx(lat, abs=1e-10)
    assert h0[0] == pytest.approx(h, abs=1e-6)


def test_local_steps_match_the_ellipsoid_radii():
    """1 m north / east moves latitude / longitude by 1/M and 1/(N cos)."""
    origin = dut.GeoOrigin(45.0, 10.0, 0.0)
    lat0 = math.radians(45.0)
    e2, a = dut.WGS84_E2, dut.WGS84_A
    w = 1.0 - e2 * math.sin(lat0) ** 2
    meridian = a * (1.0 - e2) / w ** 1.5
    normal = a / math.sqrt(w)
    lat, lon, h = dut.enu_to_geodetic([[0.0, 10.0, 0.0], [10.0, 0.0, 0.0]],
                                      origin)
    assert math.radians(lat[0] - 45.0) == pytest.approx(10.0 / meridian,
                                                        rel=1e-5)
    assert math.radians(lon[1] - 10.0) == pytest.approx(
        10.0 / (normal * math.cos(lat0)), rel=1e-5)
    assert h[1] == pytest.approx(10.0 ** 2 / (2 * normal), rel=0.02)


@pytest.mark.parametrize("field_name, value", [("latitude", 91.0),
                                               ("longitude", -181.0),
                                               ("height", float("inf"))])
def test_bad_origin_names_the_field(field_name, value):
    with pytest.raises(ConfigError, match=field_name):
        dut.GeoOrigin(**{field_name: value})


def _square_log(n=200):
    t = np.linspace(0.0, 20.0, n)
    truth = np.stack([30 * np.cos(0.3 * t), 30 * np.sin(0.3 * t),
                      5 + 0 * t], axis=1)
    rng = np.random.default_rng(0)
    gps = truth + rng.normal(0, 2.0, truth.shape)
    valid = np.ones(n)
    valid[50:80] = 0.0  # a dropout
    gps[60] = np.nan
    ekf = truth + rng.normal(0, 0.5, truth.shape)
    return {"truth/t": t, "truth/position": truth,
            "gps/t": t, "gps/position": gps, "gps/valid": valid,
            "ekf/t": t, "ekf/position": ekf,
            "truth/velocity": np.zeros((n, 3))}


def test_tracks_from_log_kinds_and_dropout():
    tracks = dut.tracks_from_log(_square_log())
    kinds = [tr.kind for tr in tracks]
    assert kinds == ["true", "measured", "estimated"]
    measured = tracks[1]
    t, p = measured.finite()
    assert len(p) == 200 - 30  # the dropout's samples are gone
    assert np.all(np.isfinite(p))


def test_validity_from_a_separate_group_at_other_times():
    log = _square_log()
    valid = log.pop("gps/valid")
    log["gps_valid/t"] = log["gps/t"][::2]  # sampled half as often
    log["gps_valid/valid"] = valid[::2]
    measured = dut.tracks_from_log(log)[1]
    _, p = measured.finite()
    assert len(p) == 200 - 30  # 50..79 invalid either way


def test_geojson_validates(tmp_path):
    origin = dut.GeoOrigin(49.40033, 2.80049, 41.0)
    tracks = dut.tracks_from_log(_square_log())
    path = dut.write_geojson(tmp_path / "map.geojson", tracks, origin)
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection"
    assert len(doc["features"]) == len(tracks) == 3
    names = [f["properties"]["name"] for f in doc["features"]]
    assert len(set(names)) == 3
    for feature in doc["features"]:
        assert feature["type"] == "Feature"
        assert feature["geometry"]["type"] == "LineString"
        coords = np.array(feature["geometry"]["coordinates"])
        assert coords.shape[1] == 3 and len(coords) >= 2
        assert np.all(np.abs(coords[:, 0]) <= 180)
        assert np.all(np.abs(coords[:, 1]) <= 90)
        # RFC 7946 order is [lon, lat]: a 30 m circle stays within ~0.0006
        # deg of the origin, in the right order.
        assert np.all(np.abs(coords[:, 0] - origin.longitude) < 1e-3)
        assert np.all(np.abs(coords[:, 1] - origin.latitude) < 1e-3)
    true_coords = np.array(doc["features"][0]["geometry"]["coordinates"])
    enu = dut.geodetic_to_enu(true_coords[:, 1], true_coords[:, 0],
                              true_coords[:, 2], origin)
    np.testing.assert_allclose(enu, _square_log()["truth/position"],
                               atol=1e-3)


def test_kml_parses_with_one_placemark_per_track(tmp_path):
    tracks = dut.tracks_from_log(_square_log())
    path = dut.write_kml(tmp_path / "map.kml", tracks)
    root = ET.fromstring(path.read_text())
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    placemarks = root.findall(".//k:Placemark", ns)
    assert len(placemarks) == 3
    coords = placemarks[0].find(".//k:coordinates", ns).text.split()
    lon, lat, alt = (float(v) for v in coords[0].split(","))
    assert abs(lat - dut.GeoOrigin().latitude) < 1e-3
    assert alt == pytest.approx(5.0, abs=0.01)  # relative to the ground


@dataclass(frozen=True)
class _GpsConfig:
    origin: dut.GeoOrigin = field(default_factory=dut.GeoOrigin)


@dataclass(frozen=True)
class _RunConfig:
    duration: float = 1.0
    gps: _GpsConfig = field(default_factory=_GpsConfig)


def test_write_gps_map_uses_the_configured_origin(tmp_path):
    config = load_config(_RunConfig, overrides=["gps.origin.latitude=-20.5",
                                                "gps.origin.longitude=30"])
    paths = dut.write_gps_map(config, _square_log(), tmp_path)
    assert [p.name for p in paths] == ["gps_map.geojson", "gps_map.kml",
                                      "gps_map.png"]
    assert all(p.is_file() and p.stat().st_size > 0 for p in paths)
    doc = json.loads(paths[0].read_text())
    assert doc["properties"]["origin"]["latitude"] == -20.5
    lon, lat, _ = doc["features"][0]["geometry"]["coordinates"][0]
    assert lat == pytest.approx(-20.5, abs=1e-3)
    assert lon == pytest.approx(30.0, abs=1e-3)


def test_map_files_without_the_png(tmp_path):
    paths = dut.write_gps_map(None, _square_log(), tmp_path, png=False)
    assert [p.name for p in paths] == ["gps_map.geojson", "gps_map.kml"]
    assert not (tmp_path / "plots").exists()


def test_no_gps_no_map(tmp_path):
    log = _square_log()
    del log["gps/position"]
    assert dut.write_gps_map(None, log, tmp_path) == []
    assert not (tmp_path / "gps_map.geojson").exists()
